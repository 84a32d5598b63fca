"""tiltlab.engine.model: the station and its physics, as pure functions: gimbal geometry, effective angles, noise, dead band, limits, calibration."""
