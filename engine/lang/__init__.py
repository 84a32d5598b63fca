"""tiltlab.engine.lang: the procedure language: positioned YAML, the grammar and parser, the IR, expressions, units, diagnostics."""
