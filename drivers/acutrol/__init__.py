"""The ACUTROL3000 / ACT2000 motion controllers: command language, reply framing, status words, driver."""
