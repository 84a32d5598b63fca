"""The application layer under the CLI: load, check, start, resume and simulate a procedure.

The click commands (engine/cmd_*.py) are thin wrappers around these functions, and so are the
tests and tiltlab.testing. This is the engine module that knows the drivers (their factory and
the simulator's models): the checker and the runtime only see what is passed to them.
"""

from __future__ import annotations

from . import checker


def motion_model(station):
    """How the checker times the moves on `station`: the simulator's own physics for a simulated
    table, else the trapezoid of the station's limits."""
    if station.table_driver == "sim":
        from tiltlab.drivers.sim_table import SimMotion

        return SimMotion(station)
    return checker.TrapezoidMotion(station)


def station_errors(station):
    """The drivers' findings on the station file's driver sections, as one DiagnosticError or None."""
    from tiltlab.drivers.factory import validate_station

    from .diagnostics import DiagnosticError

    try:
        validate_station(station)
    except DiagnosticError as e:
        return e
    return None


def check(proc, station, **kw) -> checker.CheckResult:
    """`tiltlab check` of a parsed procedure on a loaded station (keywords as checker.check)."""
    errors = station_errors(station)
    # a station whose driver sections are wrong cannot build the simulator's model either
    motion = motion_model(station) if errors is None else checker.TrapezoidMotion(station)
    return checker.check(proc, station, motion=motion, station_errors=errors, **kw)
