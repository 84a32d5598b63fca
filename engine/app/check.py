"""`tiltlab check` of a parsed procedure: the station's driver findings, the timing of moves, the checker.

Apart from engine/app/session.py (which re-exports these, `session.check`) so that `tiltlab check` does not
import the application layer of `run`/`resume` (signals, run folders, reports) at start-up.
"""

from __future__ import annotations

from tiltlab.drivers.factory import validate_station
from tiltlab.engine.core.check import checker
from tiltlab.engine.lang.diagnostics import DiagnosticError


def motion_model(station):
    """How the checker times the moves on `station`: the simulator's own physics for a simulated
    table, else the trapezoid of the station's limits."""
    if station.table_driver == "sim":
        # start-up: the simulator only for a simulated table
        from tiltlab.drivers.sim.table import SimMotion

        return SimMotion(station)
    return checker.TrapezoidMotion(station)


def station_errors(station):
    """The drivers' findings on the station file's driver sections, as one DiagnosticError or None."""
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
