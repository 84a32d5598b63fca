"""`tiltlab check` of a parsed procedure: the station's driver findings, the timing of moves, the checker.

Apart from engine/app/session.py (which re-exports these, `session.check`) so that `tiltlab check` does not
import the application layer of `run`/`resume` (signals, run folders, reports) at start-up.
"""

from __future__ import annotations

from tiltlab.drivers.factory import validate_station
from tiltlab.engine.core.check import checker, units_check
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

    def motion_of(st):  # a station whose driver sections are wrong cannot build the simulator's model either
        return motion_model(st) if errors is None else checker.TrapezoidMotion(st)

    if station.multi_unit:  # several units on the table: each checked through its own view
        return units_check.check_units(proc, station, motion_of, errors, **kw)
    return checker.check(proc, station, motion=motion_of(station), station_errors=errors, **kw)


def load_source(file: str, text: str | None = None):
    """The procedure in `file`, read from disk, or from `text` given as its content (an editor's
    buffer, engine/app/lsp): one parser, the same name rule, size limit and diagnostics."""
    from tiltlab.engine.lang.parser import load_procedure, load_procedure_text

    return load_procedure(file) if text is None else load_procedure_text(file, text)


def check_procedure(proc, station_path: str | None = None, **kw) -> checker.CheckResult:
    """resolve the station (`--station`, else the procedure's `station:`) → check."""
    return check(proc, checker.resolve_station(proc, station_path), **kw)


def check_file(file: str, station_path: str | None = None, params=None, **kw) -> checker.CheckResult:
    """`tiltlab check FILE`: load → `--param` values (`params`, NAME -> text) → resolve the station →
    check; DiagnosticError for a file that cannot be checked at all."""
    from tiltlab.engine.lang import param_override

    return check_procedure(param_override.apply(load_source(file), params or {}), station_path, **kw)
