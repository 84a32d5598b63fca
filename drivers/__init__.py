"""tiltlab.drivers: the drivers behind engine/core/devices.py: simulators, Modbus, SCPI, serial, emulators."""
