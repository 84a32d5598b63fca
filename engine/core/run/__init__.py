"""tiltlab.engine.core.run: the scan engine: the interpreter's back end on a real or simulated station."""
