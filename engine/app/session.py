"""The application layer under the CLI: load, check, start, resume and simulate a procedure.

    proc, station = session.load("procedures/paper-triaxial-8step.yaml")
    result = session.check(proc, station)           # tiltlab check
    run = session.start("…yaml", proc=proc, station=station, out="runs")   # tiltlab run (RunResult)
    session.resume(run.run_dir)                     # tiltlab resume
    session.simulate(proc, station, first=4, last=5)   # steps on the simulation (tiltlab.testing)

The click commands (engine/cli/) are thin wrappers around these functions, and so are
tiltlab.testing and the tests. This is the one engine module that builds drivers (their factory and
the simulator's models) and has the reports written (engine/app/reports.py): the checker and the
runtime only see what is passed to them. Nothing here prints but a signal's acknowledgement: what
goes wrong is raised (DiagnosticError) or returned (ReportsNotWritten) for the CLI to say.
"""

from __future__ import annotations

import math
import signal
import sys
import tempfile
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from tiltlab.drivers.calibrated_imu import apply_calibration, calibration_path
from tiltlab.drivers.clock import RealClock, VirtualClock
from tiltlab.drivers.factory import make_drivers, make_table, make_unit_imus
from tiltlab.engine import __version__
from tiltlab.engine.app.check import check, motion_model  # noqa: F401  (session.check, as documented)
from tiltlab.engine.base import gcpause
from tiltlab.engine.core.check import checker
from tiltlab.engine.core.run.executor import Executor, decode_vars, encode_vars
from tiltlab.engine.core.run.other_units import OtherUnits, Unit
from tiltlab.engine.lang import param_override
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc
from tiltlab.engine.lang.parser import load_procedure
from tiltlab.engine.record.run_folder import (
    JOURNAL,
    SAMPLES,
    STATION_INPUTS,
    UNITS_DIR,
    Journal,
    ResumePoint,
    RunFolderBusy,
    SampleWriter,
    copy_sources,
    describe_kept,
    last_sample_time,
    load_run_station,
    new_run_dir,
    not_a_run_folder,
    open_sample_writer,
    read_journal,
    read_journal_or_diagnostic,
    repair,
    resume_point,
    sample_count,
    samples_path,
    sha256_file,
    source_changes,
    stale_outputs,
)


def load(file: str, station: str | None = None, params=None):
    """The procedure, its parameters replaced by `params` (--param: NAME -> text), and its station (the
    procedure's `station:`, or the file `station`); a DiagnosticError with file:line:col for a bad file."""
    proc = param_override.apply(load_procedure(file), params or {})
    return proc, checker.resolve_station(proc, station)


def check_range(proc, station, first: int, last: int | None, *, pose=None, variables=None,
                imu_on: bool = False) -> checker.CheckResult:
    """The checker's prediction for steps first..last from a given commanded pose (rad), variables and
    IMU state, with the same timing of moves as `check` (tiltlab.testing)."""
    motion = motion_model(station)
    if pose is not None and station.table_driver == "sim":
        # start-up: the simulator only where one is used
        from tiltlab.drivers.sim.table import SimMotion

        motion = SimMotion(station, pose)
    return checker.check(proc, station, motion=motion, start=first, stop=last, pose=pose, variables=variables,
                         imu_on=imu_on)


def resume_estimate(plan: "ResumePlan") -> float | None:
    """The check's station time for the steps a resume has left, from the pose, IMU state and
    variables of the last completed step (its progress runs on this segment's clock); None where
    the check cannot say (a procedure it no longer accepts runs all the same: the run decides)."""
    point = plan.point
    try:
        result = check_range(plan.proc, plan.station, point.step + 1, None, pose=point.pose,
                             variables=decode_vars(point.variables or {}), imu_on=point.imu_on)
    except DiagnosticError:
        return None
    return result.duration_s if result.ok and math.isfinite(result.duration_s) else None


def simulate(proc, station, *, first: int = 1, last: int | None = None, pose=None, variables=None,
             imu_on: bool = False, seed: int = 0, observer=None):
    """Run steps first..last on the station's simulation (virtual time, whatever its drivers), the
    table first brought to `pose` (rad) with the IMU started if `imu_on` and `variables` set; the
    record goes to a temporary folder. Returns (RunResult, the journal's events)."""
    # start-up: the simulator only where one is used
    from tiltlab.drivers.sim.imu import SimImu
    from tiltlab.drivers.sim.table import SimTurntable  # start-up: as SimImu

    resume = None
    if first > 1 or pose is not None or imu_on or variables:
        resume = ResumePoint(step=first - 1, pose=tuple(pose) if pose is not None else None, imu_on=imu_on,
                             variables=encode_vars(variables or {}))
    clock = VirtualClock(0.0)
    table = SimTurntable(station, clock, seed=seed)
    imu = SimImu(station, table, clock, seed=seed)
    with tempfile.TemporaryDirectory(prefix="tiltlab-simulate-") as tmp:
        journal, samples = Journal(Path(tmp) / JOURNAL), SampleWriter(Path(tmp) / SAMPLES, gyro=station.gyro is not None)
        ex = Executor(proc, station, table, imu, clock, journal=journal, samples=samples, observer=observer,
                      resume=resume, stop_after=last, run_start={"procedure": proc.name, "seed": seed})
        try:
            result = ex.run()
        finally:
            for closer in (samples.close, journal.close, table.close, imu.close):
                closer()
        events = read_journal(Path(tmp) / JOURNAL)
    return result, events


# ---------------------------------------------------------------- running


def station_inputs(station) -> dict:
    """{role: path} of the files `station` names and reads, those it has: what a new run folder
    copies beside station.yaml (run_folder.STATION_INPUTS). The calibration's file is the IMU
    driver's setting (drivers/calibrated_imu.py)."""
    out = {}
    if station.noise_from is not None:
        out["noise_from"] = station.noise_from
    calibration = calibration_path(station)
    if calibration is not None:
        out["imu_calibration"] = str(calibration)
    return out


def _input_records(run_dir: Path, station) -> dict:
    """run_start's record of the folder's copies of the station's files: per copy its hash
    (`<role>_sha256`, which resume compares) and the file this segment read it from (`<role>_file`:
    the station's own at the start, the folder's copy on a resume)."""
    named = station_inputs(station)
    out = {}
    for role, name in STATION_INPUTS.items():
        if (run_dir / name).is_file():
            out[f"{role}_file"] = str(station.copies.get(role) or named.get(role))
            out[f"{role}_sha256"] = sha256_file(run_dir / name)
    return out


def _make_clock(station, realtime: bool):
    if realtime or not station.simulated:
        return RealClock(), True
    return VirtualClock(0.0), False


def _make_drivers(station, clock, seed: int, force_sim: bool = False):
    """(table, the station's IMU, {unit name: IMU} of an `imus:` station's other units, else {})."""
    if force_sim:
        # start-up: the simulator only where one is used
        from tiltlab.drivers.sim.imu import SimImu
        from tiltlab.drivers.sim.table import SimTurntable  # start-up: as SimImu

        table = SimTurntable(station, clock, seed=seed)
        if not station.multi_unit:
            return table, apply_calibration(station, SimImu(station, table, clock, seed=seed)), {}
        imus = {v.unit_name: apply_calibration(v, SimImu(v, table, clock, seed=seed, unit_stream=k))
                for k, v in enumerate(station.units)}
    else:
        with gcpause.loading():  # the drivers' modules load here (the simulator's, numpy.random)
            if not station.multi_unit:
                return (*make_drivers(station, clock, seed=seed), {})
            table = make_table(station, clock, seed)
            imus = make_unit_imus(station, table, clock, seed)
    first = station.units[0].unit_name
    return table, imus.pop(first), imus


def _driver_info(obj) -> dict:
    inner = getattr(obj, "calibrated_from", None)  # drivers/calibrated_imu.py: the wrapped driver, and the file
    if inner is not None:
        return {**_driver_info(inner), "calibration": obj.calibration_file, "calibration_sha256": obj.calibration_sha256}
    # the journal's driver names keep the form they had before drivers/sim/ (sim_table.SimTable):
    # readers tell simulated runs by them (reports/analysis/run.py)
    module = type(obj).__module__.removeprefix("tiltlab.drivers.").replace(".", "_")
    return {"name": module.rsplit(".", 1)[-1] + "." + type(obj).__name__,
            "version": str(getattr(obj, "version", __version__))}


class _SignalState:
    """What the handlers know: whether the run itself is over (then only its reports are left)."""

    run_over = False


@contextmanager
def _signals(executor):
    """SIGINT/SIGTERM abort through the safe state; SIGUSR1/2 pause and continue. Restored after.

    The handlers stay installed while the reports are written: a second Ctrl-C right after the
    first (or one that lands after `run_end`) must not kill the process before result.json exists.
    Such a signal is acknowledged on stderr and the reports are finished first.
    """
    state = _SignalState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    names = {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)"}
    old = {}

    def abort(signum, frame):
        name = names.get(signum, f"signal {signum}")
        if state.run_over or executor.abort_requested:  # heard, and nothing changes (docs/runtime.md)
            print(f"{name}: already stopping; the safe state and the reports run to their end", file=sys.stderr,
                  flush=True)
            return
        executor.request_abort(name, "signal")

    for s in names:
        old[s] = signal.signal(s, abort)
    for s, fn in ((getattr(signal, "SIGUSR1", None), lambda *_: executor.request_pause()),
                  (getattr(signal, "SIGUSR2", None), lambda *_: executor.request_resume())):
        if s is not None:
            old[s] = signal.signal(s, fn)
    try:
        yield state
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# ---------------------------------------------------------------- running


def execute(proc, station, run_dir: Path, *, realtime=False, seed=0, operator=None, pace=None,
            observer=None, resume=None, resumed_from=None, t_offset=0.0, samples_before=0,
            force_sim=False, reports=True, drivers=None, journal=None, forced=None, unit=None, on_result=None):
    """Run `proc` on `station` into the existing `run_dir` (sources already copied there, or an earlier
    segment's folder on resume); returns the RunResult.

    This is what `tiltlab run` and `tiltlab resume` do after checking; tests call it directly, and
    may pass `drivers=(table, imu, clock)` built by themselves to look at the simulator afterwards.
    `journal` is the folder's Journal when the caller already holds it (resume takes its lock before
    it looks at the folder); `forced` lists the source changes `resume --force` overrode.
    """
    others = {}
    try:
        if drivers is not None:
            table, imu, clock, *rest = drivers  # (table, imu, clock[, {unit name: IMU}])
            others = rest[0] if rest else {}
            realtime = realtime or not clock.virtual
        else:
            if force_sim:  # `tiltlab test`: the station's simulation, in virtual time, whatever its drivers
                clock, realtime = VirtualClock(0.0), False
            else:
                clock, realtime = _make_clock(station, realtime)
            table, imu, others = _make_drivers(station, clock, seed, force_sim)
    except BaseException:
        if journal is not None:
            journal.close()
        raise
    if journal is None:
        journal = Journal(run_dir / JOURNAL)
    other_units = None
    if station.multi_unit:
        # the first unit's samples are the folder's samples.rec; every other unit's its own file
        # (docs/run-folder.md)
        units = []
        for view in station.units[1:]:
            folder = run_dir / UNITS_DIR / view.unit_name
            folder.mkdir(parents=True, exist_ok=True)
            units.append(Unit(view.unit_name, view.unit, others[view.unit_name],
                              open_sample_writer(folder, gyro=view.gyro is not None)))
        other_units = OtherUnits(units, proc.on_unit_fault)
    try:
        # samples.rec (with gyro fields for a unit with a gyro); an older folder resumed: its samples.csv
        samples = open_sample_writer(run_dir, gyro=station.gyro is not None)
    except BaseException:  # (a full disk before the first sample): the lock is not kept
        journal.close()
        raise
    run_start = {
        "procedure": proc.name, "procedure_file": str(proc.file),
        "procedure_sha256": sha256_file(run_dir / "procedure.yaml"),
        "station": station.name, "station_file": str(station.file),
        "station_sha256": sha256_file(run_dir / "station.yaml"),
        **_input_records(run_dir, station),
        "seed": seed, "realtime": realtime, "tiltlab_version": __version__,
        "drivers": {"table": _driver_info(table), "imu": _driver_info(imu)},
        **({"units": {v.unit_name: {"unit": v.unit, "imu": _driver_info(imu if k == 0 else others[v.unit_name])}
                      for k, v in enumerate(station.units)}} if station.multi_unit else {}),
        "operator": operator, "unit": unit or station.unit, "resumed_from": resumed_from,
        "scan_period_s": station.scan_period,
        **({"params_given": dict(proc.params_given)} if proc.params_given else {}),
        "_samples_before": samples_before,
    }
    if resume is not None:
        run_start["resume_after_step"] = resume.step
        run_start["superseded_measurements"] = list(resume.superseded)
    if forced:
        run_start["forced"] = [{"file": c.file, "recorded_sha256": c.recorded, "sha256": c.now}
                               for c in forced]
    if hasattr(observer, "open_run"):  # the run history and the live page (engine/record/history.py, console_server.py)
        observer.open_run(run_dir)
    ex = Executor(proc, station, table, imu, clock, journal=journal, samples=samples, run_dir=run_dir,
                  realtime=realtime, t_offset=t_offset, pace=pace if not realtime else None,
                  observer=observer, resume=resume, run_start=run_start, other_units=other_units)
    with _signals(ex) as signals:
        try:
            result = ex.run()
        finally:
            signals.run_over = True
            closers = (samples.close, journal.close, table.close, imu.close,
                       *((other_units.close,) if other_units is not None else ()))
            for closer in closers:
                try:
                    closer()
                except Exception:  # closing a lost link must not hide the run's own outcome
                    pass
        _account_for_the_record(result, run_dir, journal, samples)
        if reports:
            # `on_result(run_result, report)`: `tiltlab run`'s summary, printed before the figures are drawn
            if hasattr(on_result, "reports_start"):
                on_result.reports_start()  # the terminal's live display stops: the figures may fork
            early = None if on_result is None else (lambda rep: on_result(result, rep))
            # start-up: `tiltlab test` writes no reports
            with gcpause.loading():  # engine/base/gcpause.py
                from tiltlab.engine.app.reports import write_reports

            result.report, result.reports_not_written = write_reports(run_dir, operator, result.record_errors,
                                                                      on_result=early)
    return result


def _account_for_the_record(result, run_dir: Path, journal, samples) -> None:
    """A record that could not be written whole (a full disk) is summed up exactly: what each writer
    lost (NOT RECORDED, replacing the runtime's bare "No space left on device" lines), and what the
    folder holds, read back from the disk (KEPT)."""
    losses = samples.losses() + journal.losses()
    if not losses and not result.record_errors:
        return
    if losses:
        rest = [e for e in result.record_errors if "No space left on device" not in e]
        result.record_errors = losses + rest
    result.record_kept = describe_kept(run_dir)


def start(file, *, station_opt=None, out="runs", realtime=False, seed=0, operator=None, pace=None,
              observer=None, force_sim=False, reports=True, proc=None, station=None, drivers=None, unit=None,
              on_result=None):
    """A new run: a folder under `out` with copies of the procedure and station files, then `execute`.
    `proc`/`station` may be given already loaded (and checked); `file` is then only for the record."""
    if proc is None:
        proc, station = load(file, station_opt)
    run_dir = new_run_dir(out, proc.name)
    copy_sources(run_dir, proc.file, station.file, station_inputs(station))
    op = proc.param("operator")
    if operator is None and op is not None and isinstance(op.value, str):  # --operator wins over params
        operator = op.value
    return execute(proc, station, run_dir, realtime=realtime, seed=seed, operator=operator, pace=pace,
                   observer=observer, force_sim=force_sim, reports=reports, drivers=drivers, unit=unit,
                   on_result=on_result)


@dataclass
class AlreadyCompleted:
    """`tiltlab resume` of a completed run: nothing to run; the reports that were missing or stale
    (file -> why) were written again (`report` is the result dict, None when that failed, and
    `reports_not_written` then says why)."""

    run_dir: Path
    rewritten: dict[str, str]
    report: dict | None = None
    status: str = "completed"
    reports_not_written: object | None = None  # engine/app/reports.py ReportsNotWritten


@dataclass
class ResumePlan:
    """A checked, repaired run folder ready to continue, its journal open and locked (`close()`
    releases it when the plan is not run)."""

    run_dir: Path
    journal: object
    proc: object
    station: object
    point: object
    seed: int
    t_offset: float
    samples_before: int
    operator: str | None
    forced: list = field(default_factory=list)
    repaired: dict = field(default_factory=dict)
    realtime: bool = False  # how the run's first part ran: a resume keeps it (docs/runtime.md)

    def close(self) -> None:
        self.journal.close()


def prepare_resume(run_dir, *, force=False, reports=True):
    """Everything `tiltlab resume` does before the table moves, under the folder's lock, in this
    order: take the journal's lock (E503 if another process holds it: nothing is read or changed
    before), read the journal (E504 if it is damaged anywhere but its tail), then either (a completed
    run) rewrite the reports that are missing or stale and return AlreadyCompleted, or compare the
    procedure and station copies with the hashes of the last `run_start` (E505 unless `force`),
    cut the torn tails (repair) and load the sources: a ResumePlan."""
    run_dir = Path(run_dir)
    path = run_dir / JOURNAL
    if not path.is_file():
        raise not_a_run_folder(run_dir)
    try:
        journal = Journal(path)
    except RunFolderBusy:
        raise DiagnosticError(Diagnostic.at(Loc(str(path), 1, 1), "error", "E503",
                                            "the run is still going: another tiltlab process writes its journal",
                                            "wait for it to end, or stop it (Ctrl-C / SIGTERM) first")) from None
    try:
        events = read_journal_or_diagnostic(path)
        point, starts, end, t_last = resume_point(run_dir, events)
        if end is not None and end.get("status") == "completed":
            stale = stale_outputs(run_dir, events)
            done = AlreadyCompleted(run_dir, stale)
            if stale and reports:
                # start-up: as in execute
                from tiltlab.engine.app.reports import write_reports

                done.report, done.reports_not_written = write_reports(run_dir, starts[-1].get("operator"))
            journal.close()
            return done
        changes = source_changes(run_dir, starts[-1])
        if changes and not force:
            raise DiagnosticError([Diagnostic.at(
                Loc(str(run_dir / c.file), 1, 1), "error", "E505",
                f"{c.describe()}; resume runs the copy that the journal's run ran, and this is not it",
                "restore the file, start a new run with the edited file, or resume with --force "
                "(the override is journalled)") for c in changes])
        repaired = repair(run_dir)
        # the run's --param values, applied again to the folder's copy (engine/lang/param_override.py)
        proc = param_override.apply(load_procedure(run_dir / "procedure.yaml"), starts[0].get("params_given") or {})
        station = load_run_station(run_dir)
        turning_at_resume(run_dir, proc, station, point.step)
        t_samples = last_sample_time(samples_path(run_dir)) or 0.0
        # the resumed segment's clock starts after everything already recorded, on a whole second
        t_offset = float(math.ceil(max(t_last, t_samples)) + 1)
        seed = int(starts[0].get("seed", 0)) + len(starts)  # fresh noise, still reproducible
        samples_before = sample_count(samples_path(run_dir))
        return ResumePlan(run_dir, journal, proc, station, point, seed, t_offset, samples_before,
                          starts[-1].get("operator"), changes, repaired, realtime=bool(starts[0].get("realtime")))
    except BaseException:
        journal.close()
        raise


def turning_at_resume(run_dir, proc, station, step: int) -> None:
    """E507: a run that stopped inside a rate segment (a `rotate` without `for` before the resume
    point, its `stop` after it) is not resumed: the safe state brought the frame to rest, and the
    steps after the point would run as if it still turned. Nothing is written or moved."""
    if step < 1:
        return
    c = checker._Checker(proc, station, 0.01, 3.0, stop=step)
    c.run()
    if c.interp.rotating:
        k, (_, s) = next(iter(c.interp.rotating.items()))
        frame = ("outer", "middle", "inner")[k]
        raise DiagnosticError(Diagnostic.at(
            Loc(str(Path(run_dir) / "procedure.yaml"), s.loc.line, s.loc.column), "error", "E507",
            f"the run stopped inside a rate segment: step {step + 1}, where it would resume, begins with the "
            f"{frame} frame turning (this `rotate` has no `for`), but the safe state brought it to rest",
            "start a new run; a procedure whose open segment and its stop are one step (a `repeat: 1` "
            "block) resumes at that step"))


def run_resume(plan: ResumePlan, *, realtime=False, pace=None, observer=None, operator=None, reports=True,
               drivers=None, on_result=None):
    """Execute a ResumePlan: append to its folder from the step after its last completed one, in the
    run's own time (a real-time run resumes in real time without being told)."""
    return execute(plan.proc, plan.station, plan.run_dir, realtime=realtime or plan.realtime, seed=plan.seed,
                   operator=operator or plan.operator, pace=pace, observer=observer, resume=plan.point,
                   resumed_from=str(plan.run_dir), t_offset=plan.t_offset, samples_before=plan.samples_before,
                   reports=reports, drivers=drivers, journal=plan.journal, forced=plan.forced, on_result=on_result)


def resume(run_dir, *, realtime=False, pace=None, observer=None, operator=None, reports=True,
                 drivers=None, force=False):
    """`tiltlab resume`: prepare_resume, then run_resume; AlreadyCompleted for a completed run."""
    plan = prepare_resume(run_dir, force=force, reports=reports)
    if isinstance(plan, AlreadyCompleted):
        return plan
    return run_resume(plan, realtime=realtime, pace=pace, observer=observer, operator=operator,
                      reports=reports, drivers=drivers)
