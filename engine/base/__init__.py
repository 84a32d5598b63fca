"""tiltlab.engine.base: the foundation every layer of tiltlab.engine uses: frozen records, GC pauses, strict JSON."""
