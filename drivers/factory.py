"""Build a station's drivers, and check their settings without building them.

Drivers are registered by name. The simulator ("sim") is built in; the hardware drivers register
themselves when their module is imported ("modbus", "scpi", "acutrol" for the table, "serial" for the IMU), and
the factory imports those modules on first use, so `tiltlab check` on a simulated station never loads
pymodbus or pyserial.

A table factory is `factory(station, clock, seed) -> Turntable`; an IMU factory is
`factory(station, table, clock, seed) -> Imu` (the simulated IMU reads the simulated table's true
pose; a hardware IMU ignores `table`). A validator `validator(station) -> None` reads every key its
driver understands from `station.table` / `station.imu` (Settings getters, which raise positioned
diagnostics); `validate_station` then calls `Settings.done()` so that any key nobody read, a misspelt
one for instance, is an error with file:line:col.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Callable

from tiltlab.drivers.calibrated_imu import apply_calibration, load_station_calibration
from tiltlab.drivers.gather import Gather
from tiltlab.drivers.sim.settings import (
    ImuSimParams,
    TableSimParams,
    validate_sim_section,
)
from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.model.station import Station

if TYPE_CHECKING:  # the check validates settings and builds no driver: it does not import them
    from tiltlab.engine.core.devices import Imu, Turntable


@frozen
class DriverEntry:
    name: str
    factory: Callable
    validator: Callable[[Station], None]


_TABLE: dict[str, DriverEntry] = {}
_IMU: dict[str, DriverEntry] = {}

# Where the drivers that are not built in live; importing the module registers them.
_MODULES = {
    ("table", "modbus"): "tiltlab.drivers.modbus_table",
    ("table", "scpi"): "tiltlab.drivers.scpi_table",
    ("table", "acutrol"): "tiltlab.drivers.acutrol.table",
    ("imu", "serial"): "tiltlab.drivers.serial_imu",
}


def register_table_driver(name: str, factory: Callable, validator: Callable[[Station], None]) -> None:
    _TABLE[name] = DriverEntry(name, factory, validator)


def register_imu_driver(name: str, factory: Callable, validator: Callable[[Station], None]) -> None:
    _IMU[name] = DriverEntry(name, factory, validator)


def register_hardware_driver(kind: str, name: str, driver: Callable, config) -> None:
    """A `kind` ("table" or "imu") driver for real hardware: built as `driver(station, clock)` (a
    hardware IMU ignores the table), its settings read by `config.from_settings(section)`, and the
    section's `sim:`, the physics of its emulator, checked as the simulator reads it."""
    if kind == "table":
        register_table_driver(name, lambda station, clock, seed=0: driver(station, clock),
                              lambda station: _validate_hardware(station, "table", config))
    else:
        register_imu_driver(name, lambda station, table, clock, seed=0: driver(station, clock),
                            lambda station: _validate_hardware(station, "imu", config))


def _validate_hardware(station: Station, kind: str, config) -> None:
    config.from_settings(station.table if kind == "table" else station.imu)
    validate_sim_section(station, kind)


def _entry(station: Station, kind: str) -> DriverEntry:
    registry = _TABLE if kind == "table" else _IMU
    section = station.table if kind == "table" else station.imu
    name = station.table_driver if kind == "table" else station.imu_driver
    if name not in registry and (kind, name) in _MODULES:
        try:
            importlib.import_module(_MODULES[(kind, name)])
        except ImportError as e:
            raise section.error("driver", "E205", f"station.{kind}.driver: the {name!r} driver cannot be loaded ({e})") from None
    if name not in registry:
        raise section.error("driver", "E205", f"station.{kind}.driver: no {kind} driver {name!r} is registered "
                                              f"(known: {', '.join(sorted(registry))})")
    return registry[name]


def validate_station(station: Station) -> None:
    """Check the driver sections of a station (every key read, no key unknown); build nothing.

    The table's and the IMU's sections are checked independently and all their errors are raised
    together. A section's unknown keys are looked for only when its validator passed: one that
    stopped early has not read every key it knows, and those would look unknown.
    """
    g = Gather()
    for kind, section in (("table", station.table), ("imu", station.imu)):
        entry = g(lambda: _entry(station, kind))
        if kind == "imu":  # `imu.calibration: FILE`, for any IMU driver (drivers/calibrated_imu.py)
            g(lambda: load_station_calibration(station))
        if entry is not None and g(lambda: (entry.validator(station), True)[1], False):
            g(section.done)
    for view in station.units[1:]:  # the first unit is the station's own `imu` section, checked above
        entry = g(lambda: _entry(view, "imu"))
        g(lambda: load_station_calibration(view))
        if entry is not None and g(lambda: (entry.validator(view), True)[1], False):
            g(view.imu.done)
    g.done()


def make_drivers(station: Station, clock, seed: int = 0) -> tuple[Turntable, Imu]:
    """The station's turntable and IMU, unconnected and unstarted."""
    validate_station(station)
    table = _entry(station, "table").factory(station, clock, seed)
    imu = _entry(station, "imu").factory(station, table, clock, seed)
    return table, apply_calibration(station, imu)


def make_table(station: Station, clock, seed: int = 0) -> Turntable:
    """The station's turntable alone, unconnected (for a station with several units, whose IMUs
    make_unit_imus builds)."""
    validate_station(station)
    return _entry(station, "table").factory(station, clock, seed)


def make_unit_imus(station: Station, table, clock, seed: int = 0) -> dict[str, Imu]:
    """Every unit's IMU of an `imus:` station, by unit name, unconnected and unstarted: each built by
    its own driver from its unit's view of the station (a simulated unit from its own seed stream,
    drivers/sim/imu.py `unit_stream`)."""
    out = {}
    for k, view in enumerate(station.units):
        validate_station(view)
        factory = _entry(view, "imu").factory
        imu = (factory(view, table, clock, seed, unit_stream=k) if view.imu_driver == "sim"
               else factory(view, table, clock, seed))
        out[view.unit_name] = apply_calibration(view, imu)
    return out


# -- the simulator ------------------------------------------------------------------------------

def _sim_table(station: Station, clock, seed: int = 0):
    from tiltlab.drivers.sim.table import SimTurntable  # start-up: sim stations only

    return SimTurntable(station, clock, seed)


def _sim_table_validate(station: Station) -> None:
    TableSimParams.from_station(station)


def _sim_imu(station: Station, table, clock, seed: int = 0, unit_stream: int | None = None):
    from tiltlab.drivers.sim.imu import SimImu  # start-up: check builds none

    return SimImu(station, table, clock, seed, unit_stream=unit_stream)


def _sim_imu_validate(station: Station) -> None:
    if station.table_driver != "sim":
        # The simulated triad reads the simulated table's true pose; it cannot sit on real hardware.
        raise station.imu.error("driver", "E205", f"station.imu.driver: the sim IMU needs the sim table "
                                                  f"(the table driver is {station.table_driver!r})")
    ImuSimParams.from_station(station)


register_table_driver("sim", _sim_table, _sim_table_validate)
register_imu_driver("sim", _sim_imu, _sim_imu_validate)
