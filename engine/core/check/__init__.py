"""tiltlab.engine.core.check: the dry run: the interpreter's back end on a symbolic station, and the wording of its findings."""
