"""tiltlab.engine.core: the one interpreter of the procedure IR and its two back ends: check/ (a symbolic station) and run/ (the scan engine)."""
