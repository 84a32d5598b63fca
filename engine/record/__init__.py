"""tiltlab.engine.record: what a run leaves on disk: the journal's events, the run folder, the sample file, the run history."""
