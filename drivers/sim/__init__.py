"""tiltlab.drivers.sim: the simulated station: a turntable and an IMU with physics, and their settings."""
