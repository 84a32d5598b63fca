"""The table's own errors (`table.errors`, `table.sim.errors`; docs/model.md): the error model
composed with the gimbal chain, its station section, and the uncertainty budget of an expected
increment."""
