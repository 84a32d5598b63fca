"""tiltlab.drivers: driver protocols, simulators, Modbus, serial and emulators."""
