"""tiltlab.engine: procedure DSL, gravity-subdivision model, checker, runtime and CLI."""

__version__ = "0.1.0"
