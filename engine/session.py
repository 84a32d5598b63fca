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


def load(file: str, station: str | None = None):
    """The procedure and its station (the procedure's `station:`, or the file `station`); a
    DiagnosticError with file:line:col for a bad file."""
    from .dsl import load_procedure

    proc = load_procedure(file)
    return proc, checker.resolve_station(proc, station)


def check_range(proc, station, first: int, last: int | None, *, pose=None, variables=None,
                imu_on: bool = False) -> checker.CheckResult:
    """The checker's prediction for steps first..last from a given commanded pose (rad), variables and
    IMU state, with the same timing of moves as `check` (tiltlab.testing)."""
    motion = motion_model(station)
    if pose is not None and station.table_driver == "sim":
        from tiltlab.drivers.sim_table import SimMotion

        motion = SimMotion(station, pose)
    return checker.check(proc, station, motion=motion, start=first, stop=last, pose=pose, variables=variables,
                         imu_on=imu_on)


def simulate(proc, station, *, first: int = 1, last: int | None = None, pose=None, variables=None,
             imu_on: bool = False, seed: int = 0, observer=None):
    """Run steps first..last on the station's simulation (virtual time, whatever its drivers), the
    table first brought to `pose` (rad) with the IMU started if `imu_on` and `variables` set; the
    record goes to a temporary folder. Returns (RunResult, the journal's events)."""
    import tempfile
    from pathlib import Path

    from tiltlab.drivers.clock import VirtualClock
    from tiltlab.drivers.sim_imu import SimImu
    from tiltlab.drivers.sim_table import SimTurntable

    from .runfolder import JOURNAL, SAMPLES, Journal, SampleWriter, read_journal
    from .runtime import Executor, ResumePoint, encode_vars

    resume = None
    if first > 1 or pose is not None or imu_on or variables:
        resume = ResumePoint(step=first - 1, pose=tuple(pose) if pose is not None else None, imu_on=imu_on,
                             variables=encode_vars(variables or {}))
    clock = VirtualClock(0.0)
    table = SimTurntable(station, clock, seed=seed)
    imu = SimImu(station, table, clock, seed=seed)
    with tempfile.TemporaryDirectory(prefix="tiltlab-simulate-") as tmp:
        journal, samples = Journal(Path(tmp) / JOURNAL), SampleWriter(Path(tmp) / SAMPLES)
        ex = Executor(proc, station, table, imu, clock, journal=journal, samples=samples, observer=observer,
                      resume=resume, stop_after=last, run_start={"procedure": proc.name, "seed": seed})
        try:
            result = ex.run()
        finally:
            for closer in (samples.close, journal.close, table.close, imu.close):
                closer()
        events = read_journal(Path(tmp) / JOURNAL)
    return result, events
