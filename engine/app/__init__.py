"""tiltlab.engine.app: the library under the CLI: load, check, start, resume and simulate a procedure; the live page (no click)."""
