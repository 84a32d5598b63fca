"""`tiltlab run`, `tiltlab resume` and `tiltlab test`: a procedure on its station, through the scan engine.

    tiltlab run FILE [--station S] [--out DIR] [--realtime] [--seed N] [--operator NAME]
    tiltlab resume RUN_DIR [--realtime]
    tiltlab test FILE [--station S] [--seed N]

`run` checks the file first and sends nothing to any driver when it has errors. On a simulated
station the run goes in virtual time (an hour of procedure in seconds) unless `--realtime`; hardware
stations always run in real time. Ctrl-C (SIGINT) and SIGTERM abort the run through the station's
safe state; SIGUSR1 pauses at the end of the current step, SIGUSR2 continues.

A hidden option `--pace F` (virtual time only) lets station time run F times faster than wall time
instead of as fast as possible: tests use it to signal a run in the middle of a measurement.
"""

from __future__ import annotations

import hashlib
import math
import os
import signal
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import click

from . import __version__
from .cli import print_diagnostics, report_errors
from .diagnostics import Diagnostic, DiagnosticError, Loc

EXIT_OK, EXIT_BAD = 0, 1


# ---------------------------------------------------------------- loading and checking


def _load(file: str, station_opt: str | None):
    from .dsl import load_procedure

    proc = load_procedure(file)
    try:
        from .checker import resolve_station
    except ImportError:  # the checker not built yet: resolve the path the same way
        resolve_station = _resolve_station
    return proc, resolve_station(proc, station_opt)


def _resolve_station(proc, override):
    from .station import load_station

    if override:
        return load_station(override)
    if not proc.station:
        raise DiagnosticError(Diagnostic.at(Loc(proc.file, 1, 1), "error", "E200",
                                            "the procedure names no station; give one with --station"))
    return load_station(Path(proc.file).parent / proc.station)


def _check(proc, station):
    """Run the checker; print its diagnostics; return (ok, duration estimate in s or None)."""
    from .session import check

    result = check(proc, station)
    if result.diagnostics:
        print_diagnostics(result.diagnostics)
    return result.ok, getattr(result, "duration_s", None)


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _make_clock(station, realtime: bool):
    from tiltlab.drivers.clock import RealClock, VirtualClock

    if realtime or not station.simulated:
        return RealClock(), True
    return VirtualClock(0.0), False


def _make_drivers(station, clock, seed: int, force_sim: bool = False):
    if force_sim:
        from tiltlab.drivers.sim_imu import SimImu
        from tiltlab.drivers.sim_table import SimTurntable

        table = SimTurntable(station, clock, seed=seed)
        return table, SimImu(station, table, clock, seed=seed)
    from tiltlab.drivers.factory import make_drivers

    return make_drivers(station, clock, seed=seed)


def _driver_info(obj) -> dict:
    return {"name": type(obj).__module__.rsplit(".", 1)[-1] + "." + type(obj).__name__,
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
    import threading

    state = _SignalState()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    names = {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)"}
    old = {}

    def abort(signum, frame):
        if state.run_over:
            click.echo(f"{names.get(signum, f'signal {signum}')}: the run has ended; "
                       "writing its reports first", err=True)
            return
        executor.request_abort(names.get(signum, f"signal {signum}"), "signal")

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
            force_sim=False, reports=True, drivers=None, journal=None, forced=None, unit=None):
    """Run `proc` on `station` into the existing `run_dir` (sources already copied there, or an earlier
    segment's folder on resume); returns the RunResult.

    This is what `tiltlab run` and `tiltlab resume` do after checking; tests call it directly, and
    may pass `drivers=(table, imu, clock)` built by themselves to look at the simulator afterwards.
    `journal` is the folder's Journal when the caller already holds it (resume takes its lock before
    it looks at the folder); `forced` lists the source changes `resume --force` overrode.
    """
    from .runfolder import JOURNAL, SAMPLES, Journal, SampleWriter
    from .runtime import Executor

    try:
        if drivers is not None:
            table, imu, clock = drivers
            realtime = realtime or not hasattr(clock, "advance")
        else:
            if force_sim:  # `tiltlab test`: the station's simulation, in virtual time, whatever its drivers
                from tiltlab.drivers.clock import VirtualClock

                clock, realtime = VirtualClock(0.0), False
            else:
                clock, realtime = _make_clock(station, realtime)
            table, imu = _make_drivers(station, clock, seed, force_sim)
    except BaseException:
        if journal is not None:
            journal.close()
        raise
    if journal is None:
        journal = Journal(run_dir / JOURNAL)
    samples = SampleWriter(run_dir / SAMPLES)
    run_start = {
        "procedure": proc.name, "procedure_file": str(proc.file),
        "procedure_sha256": _sha256(run_dir / "procedure.yaml"),
        "station": station.name, "station_file": str(station.file),
        "station_sha256": _sha256(run_dir / "station.yaml"),
        "seed": seed, "realtime": realtime, "tiltlab_version": __version__,
        "drivers": {"table": _driver_info(table), "imu": _driver_info(imu)},
        "operator": operator, "unit": unit or station.unit, "resumed_from": resumed_from,
        "scan_period_s": station.scan_period,
        "_samples_before": samples_before,
    }
    if resume is not None:
        run_start["resume_after_step"] = resume.step
        run_start["superseded_measurements"] = list(resume.superseded)
    if forced:
        run_start["forced"] = [{"file": c.file, "recorded_sha256": c.recorded, "sha256": c.now}
                               for c in forced]
    if hasattr(observer, "open_run"):  # the run history and the live page (engine/history.py, console_server.py)
        observer.open_run(run_dir)
    ex = Executor(proc, station, table, imu, clock, journal=journal, samples=samples, run_dir=run_dir,
                  realtime=realtime, t_offset=t_offset, pace=pace if not realtime else None,
                  observer=observer, resume=resume, run_start=run_start)
    with _signals(ex) as signals:
        try:
            result = ex.run()
        finally:
            signals.run_over = True
            for closer in (samples.close, journal.close, table.close, imu.close):
                try:
                    closer()
                except Exception:  # closing a lost link must not hide the run's own outcome
                    pass
        if reports:
            result.report = write_reports(run_dir, operator, result.record_errors)
    return result


def write_reports(run_dir: Path, operator=None, record_errors=()):
    """result.json, report.md and report.html; None (and a message saying what is on disk) when they
    cannot be written. `record_errors` are the run's writes that failed (RunResult.record_errors)."""
    try:
        from tiltlab.reports import write_all
    except ImportError:
        click.echo("warning: tiltlab.reports is not available in this build; no result.json/report written",
                   err=True)
        return None
    try:
        return write_all(run_dir, operator=operator)
    except DiagnosticError as e:
        print_diagnostics(e.diagnostics)
    except Exception as e:  # the raw record is on disk; `tiltlab report RUN_DIR` can retry
        from .runfolder import REPORTS

        kept = [n for n in REPORTS if (Path(run_dir) / n).is_file()]
        record = ("the run's record (journal.jsonl, samples.csv) is complete" if not record_errors else
                  "the run's record is NOT complete (see NOT RECORDED)")
        click.echo(f"warning: the reports could not be written ({type(e).__name__}: {e}); {record}; "
                   + (f"left from before: {', '.join(kept)}; " if kept else "no report files; ")
                   + f"retry with `tiltlab report {run_dir}`", err=True)
    return None


def start_run(file, *, station_opt=None, out="runs", realtime=False, seed=0, operator=None, pace=None,
              observer=None, force_sim=False, reports=True, proc=None, station=None, drivers=None, unit=None):
    """A new run: a folder under `out` with copies of the procedure and station files, then `execute`.
    `proc`/`station` may be given already loaded (and checked); `file` is then only for the record."""
    from .runfolder import copy_sources, new_run_dir

    if proc is None:
        proc, station = _load(file, station_opt)
    run_dir = new_run_dir(out, proc.name)
    copy_sources(run_dir, proc.file, station.file)
    op = proc.param("operator")
    if operator is None and op is not None and isinstance(op.value, str):  # --operator wins over params
        operator = op.value
    return execute(proc, station, run_dir, realtime=realtime, seed=seed, operator=operator, pace=pace,
                   observer=observer, force_sim=force_sim, reports=reports, drivers=drivers, unit=unit)


def resume_point(run_dir: Path, events: list[dict] | None = None):
    """What the journal says about an interrupted run: (ResumePoint, run_starts, last run_end, last t).
    Reads the journal unless its `events` are given (a damaged journal is a diagnostic, E504)."""
    from .runfolder import JOURNAL
    from .runtime import ResumePoint

    path = run_dir / JOURNAL
    if events is None:
        if not path.exists():
            raise _not_a_run_folder(run_dir)
        events = _read_journal_or_diagnostic(path)
    starts = [e for e in events if e.get("event") == "run_start"]
    if not starts:
        raise DiagnosticError(Diagnostic.at(Loc(str(path), 1, 1), "error", "E502",
                                            "the journal has no run_start event"))
    last_start_index = max(i for i, e in enumerate(events) if e.get("event") == "run_start")
    ends = [e for e in events[last_start_index:] if e.get("event") == "run_end"]
    step_ends = [e for e in events if e.get("event") == "step_end"]
    measurements = [e for e in events if e.get("event") == "measurement"]
    last = step_ends[-1] if step_ends else None
    step = int(last["step"]) if last else 0
    pose = None
    if last is not None:
        from .model import FRAMES

        pose = tuple(math.radians(last["pose_deg"][f]) for f in FRAMES)
    imu_on = bool(last.get("imu_on", True)) if last else False
    superseded = tuple(int(m["id"]) for m in measurements if int(m["step"]) > step)
    next_id = max((int(m["id"]) for m in measurements), default=0) + 1
    point = ResumePoint(step=step, pose=pose, imu_on=imu_on, next_measurement=next_id,
                        resumed_from=str(run_dir), superseded=superseded,
                        variables=last.get("vars") if last else None)
    t_last = max((float(e.get("t", 0.0)) for e in events), default=0.0)
    return point, starts, ends[-1] if ends else None, t_last


def _not_a_run_folder(run_dir) -> DiagnosticError:
    return DiagnosticError(Diagnostic.at(Loc(str(run_dir), 1, 1), "error", "E501",
                                         "not a run folder (no journal.jsonl)"))


def _read_journal_or_diagnostic(path: Path) -> list[dict]:
    from .runfolder import JournalDamaged, read_journal

    try:
        return read_journal(path)
    except JournalDamaged as e:
        raise DiagnosticError(Diagnostic.at(
            Loc(str(path), e.line, 1), "error", "E504",
            f"the journal is damaged at line {e.line} ({e.why}) and has events after it; "
            "the point to resume from cannot be trusted",
            "a kill only ever cuts the last line: this file was damaged otherwise; start a new run "
            "(`tiltlab report` still reads the folder up to the damage)")) from None


@dataclass
class AlreadyCompleted:
    """`tiltlab resume` of a completed run: nothing to run; the reports that were missing or stale
    (file -> why) were written again (`report` is the result dict, None when that failed)."""

    run_dir: Path
    rewritten: dict[str, str]
    report: dict | None = None
    status: str = "completed"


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

    def close(self) -> None:
        self.journal.close()


def prepare_resume(run_dir, *, force=False, reports=True):
    """Everything `tiltlab resume` does before the table moves, under the folder's lock, in this
    order: take the journal's lock (E503 if another process holds it: nothing is read or changed
    before), read the journal (E504 if it is damaged anywhere but its tail), then either (a completed
    run) rewrite the reports that are missing or stale and return AlreadyCompleted, or compare the
    procedure and station copies with the hashes of the last `run_start` (E505 unless `force`),
    cut the torn tails (repair) and load the sources: a ResumePlan."""
    from .dsl import load_procedure
    from .runfolder import (JOURNAL, SAMPLES, Journal, RunFolderBusy, last_sample_time, repair,
                            source_changes, stale_outputs)
    from .station import load_station

    run_dir = Path(run_dir)
    path = run_dir / JOURNAL
    if not path.is_file():
        raise _not_a_run_folder(run_dir)
    try:
        journal = Journal(path)
    except RunFolderBusy:
        raise DiagnosticError(Diagnostic.at(Loc(str(path), 1, 1), "error", "E503",
                                            "the run is still going: another tiltlab process writes its journal",
                                            "wait for it to end, or stop it (Ctrl-C / SIGTERM) first")) from None
    try:
        events = _read_journal_or_diagnostic(path)
        point, starts, end, t_last = resume_point(run_dir, events)
        if end is not None and end.get("status") == "completed":
            stale = stale_outputs(run_dir, events)
            done = AlreadyCompleted(run_dir, stale)
            if stale and reports:
                done.report = write_reports(run_dir, starts[-1].get("operator"))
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
        proc = load_procedure(run_dir / "procedure.yaml")
        station = load_station(run_dir / "station.yaml")
        t_samples = last_sample_time(run_dir / SAMPLES) or 0.0
        # the resumed segment's clock starts after everything already recorded, on a whole second
        t_offset = float(math.ceil(max(t_last, t_samples)) + 1)
        seed = int(starts[0].get("seed", 0)) + len(starts)  # fresh noise, still reproducible
        with open(run_dir / SAMPLES, "rb") as f:
            samples_before = max(0, sum(1 for _ in f) - 1)
        return ResumePlan(run_dir, journal, proc, station, point, seed, t_offset, samples_before,
                          starts[-1].get("operator"), changes, repaired)
    except BaseException:
        journal.close()
        raise


def run_resume(plan: ResumePlan, *, realtime=False, pace=None, observer=None, operator=None, reports=True,
               drivers=None):
    """Execute a ResumePlan: append to its folder from the step after its last completed one."""
    return execute(plan.proc, plan.station, plan.run_dir, realtime=realtime, seed=plan.seed,
                   operator=operator or plan.operator, pace=pace, observer=observer, resume=plan.point,
                   resumed_from=str(plan.run_dir), t_offset=plan.t_offset, samples_before=plan.samples_before,
                   reports=reports, drivers=drivers, journal=plan.journal, forced=plan.forced)


def continue_run(run_dir, *, realtime=False, pace=None, observer=None, operator=None, reports=True,
                 drivers=None, force=False):
    """`tiltlab resume`: prepare_resume, then run_resume; AlreadyCompleted for a completed run."""
    plan = prepare_resume(run_dir, force=force, reports=reports)
    if isinstance(plan, AlreadyCompleted):
        return plan
    return run_resume(plan, realtime=realtime, pace=pace, observer=observer, operator=operator,
                      reports=reports, drivers=drivers)


# ---------------------------------------------------------------- display


class PlainObserver:
    """Lines for logs and pipes: one per step boundary, state change and fault."""

    def __init__(self, proc, echo=click.echo):
        self.n = len(proc.steps)
        self.echo = echo

    def state(self, old, new, reason):
        if new in ("paused", "completed", "aborted", "faulted") or old == "paused":
            self.echo(f"state: {old} -> {new}" + (f" ({reason})" if reason else ""))

    def step_start(self, step):
        self.echo(f"step {step.index}/{self.n}: {step.text}")

    def step_end(self, step):
        pass

    def tick(self, ex):
        pass

    def event(self, rec):
        ev = rec.get("event")
        if ev == "fault":
            self.echo(f"FAULT ({rec['source']}): {rec['reason']}")
            if rec.get("traceback"):
                self.echo("  an error inside tiltlab or a driver: its traceback is in journal.jsonl (fault event)")
        elif ev == "safe_state":
            self.echo(f"safe state: {', '.join(rec['actions'])} ({'ok' if rec['ok'] else 'FAILED'})")
        elif ev == "measurement":
            from .runtime import measurement_has_data

            if measurement_has_data(rec):
                axes = ", ".join(f"{a}: difference {rec['observed_g'][a] * 1e6:+.3f} ug "
                                 f"(expected {rec['expected_g'][a] * 1e6:+.3f})" for a in rec["axes"])
            else:
                axes = f"no data ({_coverage_text(rec)})"
            self.echo(f"  measurement {rec['id']} (repeat {rec['repeat']}): {axes}")
        elif ev == "log":
            self.echo(f"  log: {rec['message']}")
        elif ev == "check" and not rec["passed"]:
            self.echo(f"  {'assert' if rec['hard'] else 'expect'} failed (line {rec['line']}): {rec['text']}")


def _coverage_text(rec: dict) -> str:
    """`after window has 50 of 101 samples`, for the windows that fail the coverage rule."""
    from .runtime import window_has_data

    wn, wm = rec.get("window_n") or {}, rec.get("window_missing") or {}
    short = [p for p in ("before", "after", "back")
             if p in wn and p in wm and not window_has_data(int(wn[p]), int(wm[p]))]
    return ", ".join(f"{p} window has {wn[p]} of {wn[p] + wm[p]} samples" for p in short)


def _summary(result, console, proc) -> None:
    from .run_summary import print_summary  # the closing summary has its own module

    print_summary(result, console, proc)


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _hms(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"


def _console():
    from rich.console import Console

    return Console(highlight=False)


def _run_display(proc, duration, fn, extra=()):
    """Run `fn(observer)` with the terminal's display (engine/progress.py) and the `extra` observers."""
    from .progress import BarDisplay, Fanout, LineProgress

    console = _console()
    if sys.stdout.isatty():
        echo = PlainObserver(proc, echo=lambda s: console.print(s, markup=False, highlight=False))
        with BarDisplay(proc, duration, console, echo) as obs:
            result = fn(Fanout(obs, *extra))
    else:
        result = fn(Fanout(PlainObserver(proc), LineProgress(proc, duration), *extra))
    return console, result


def _finish(console, result, proc) -> None:
    from .run_summary import exit_code

    code, _ = exit_code(result)  # 1 also when an expect or assert failed; the summary says why
    try:
        _summary(result, console, proc)
        console.file.flush()
        click.echo(f"run folder: {result.run_dir}")  # never wrapped: it is there to be copied
        sys.stdout.flush()
    except (BrokenPipeError, SystemExit):
        # `tiltlab run … | head`: the reader left (rich turns that into SystemExit(1) itself); the
        # run and its record are fine, and the exit status still says how the run ended
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass
    sys.exit(code)


# ---------------------------------------------------------------- commands


def _user_errors(func):
    """Outside the scan (checking, making the folder, writing the reports) a Ctrl-C or an OS error
    is still a message and exit code 1, never a traceback; inside the scan the executor's own
    handlers turn them into the safe state and an aborted/faulted run."""
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(EXIT_BAD)
        except OSError as e:
            where = f"{e.filename}: " if e.filename else ""
            click.echo(f"error: {where}{e.strerror or e}", err=True)
            sys.exit(EXIT_BAD)
    return wrapper



def _serve_spec(value):
    """--serve checked before anything runs: a usage error (exit code 2), not a traceback."""
    if value is None:
        return None
    from .console_server import ServeSpecError, parse_spec

    try:
        parse_spec(value)
    except ServeSpecError as e:
        raise click.BadParameter(str(e)) from None
    return value


@click.command("run")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--station", "station_opt", metavar="S", help="Station file (default: the procedure's station:).")
@click.option("--out", default="runs", show_default=True, metavar="DIR", help="Where run folders are made.")
@click.option("--realtime", is_flag=True, help="Real time on a simulated station (hardware always is).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the simulated station.")
@click.option("--operator", metavar="NAME",
              help="Who ran it (recorded in the journal and the report; default: the procedure's params.operator).")
@click.option("--unit", metavar="SN", help="Serial number of the unit under test (default: the station's unit:).")
@click.option("--serve", metavar="[HOST:]PORT", callback=lambda c, p, v: _serve_spec(v),
              help="Serve the live station page on PORT (0: a free one), on 127.0.0.1 unless HOST is given.")
@click.option("--pace", type=float, hidden=True, help="Virtual time at F times wall time (tests).")
@report_errors
@_user_errors
def run_command(file, station_opt, out, realtime, seed, operator, unit, serve, pace):
    """Run a procedure on its station; the record goes to a new folder under --out.

    The file is checked first and refused if it has errors. Ctrl-C or SIGTERM stops the run through
    the station's safe state (all data kept; `tiltlab resume` continues it); SIGUSR1 pauses at the
    end of the current step, SIGUSR2 continues. Exit status 0 when the run completed and every
    expect and assert held; 1 when it did not complete or any expect or assert failed (the closing
    summary's "exit status" row says which).
    """
    proc, station = _load(file, station_opt)
    ok, duration = _check(proc, station)
    if not ok:
        click.echo(f"{file}: not run: the file has errors (nothing was sent to the station)", err=True)
        sys.exit(EXIT_BAD)
    timing = "virtual time" if station.simulated and not realtime else "real time"
    about = f", about {_hms(duration)} of station time" if duration else ""
    click.echo(f"{proc.name} on station {station.name}: {len(proc.steps)} steps{about}, in {timing}")
    from .console_server import serving
    from .history import Indexer, database_url

    indexer = Indexer(database_url(out, station), warn=lambda m: click.echo(m, err=True))
    with serving(serve, proc, station, duration, echo=click.echo) as page:  # docs/console.md
        console, result = _run_display(proc, duration, lambda obs: start_run(
            file, out=out, realtime=realtime, seed=seed, operator=operator, pace=pace, observer=obs,
            proc=proc, station=station, unit=unit), extra=(indexer, page))
        indexer.finish(result.run_dir)
    _finish(console, result, proc)


@click.command("resume")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option("--realtime", is_flag=True, help="Real time on a simulated station (hardware always is).")
@click.option("--force", is_flag=True,
              help="Resume although procedure.yaml or station.yaml differ from what ran (journalled).")
@click.option("--pace", type=float, hidden=True)
@report_errors
@_user_errors
def resume_command(run_dir, realtime, force, pace):
    """Continue an interrupted run from its last completed top-level step, in the same folder.

    A completed run has nothing to resume; its reports are written again if they are missing or
    older than the journal. An edited procedure.yaml or station.yaml is refused unless --force.
    Exit status as for `tiltlab run`: 1 when the run does not complete or any expect or assert failed.
    """
    run_dir = Path(run_dir)
    plan = prepare_resume(run_dir, force=force)
    if isinstance(plan, AlreadyCompleted):
        if not plan.rewritten:
            click.echo(f"{run_dir}: the run is already completed; nothing to resume")
            sys.exit(EXIT_OK)
        why = ", ".join(f"{n} ({w})" for n, w in plan.rewritten.items())
        if plan.report is None:
            click.echo(f"{run_dir}: the run is already completed; its reports are missing or stale ({why}) "
                       "and could not be written again", err=True)
            sys.exit(EXIT_BAD)
        click.echo(f"{run_dir}: the run is already completed; nothing to resume; "
                   f"wrote its missing or stale reports again: {why}")
        sys.exit(EXIT_OK)
    for c in plan.forced:
        click.echo(f"warning: --force: {c.describe()}; resuming with it (journalled in run_start.forced)",
                   err=True)
    proc = plan.proc
    click.echo(f"resuming {run_dir} after step {plan.point.step} of {len(proc.steps)}")
    from .history import Indexer, database_url

    indexer = Indexer(database_url(run_dir.parent, plan.station), warn=lambda m: click.echo(m, err=True))
    console, result = _run_display(proc, None, lambda obs: run_resume(
        plan, realtime=realtime, pace=pace, observer=obs), extra=(indexer,))
    indexer.finish(run_dir)
    _finish(console, result, proc)


@click.command("test")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--station", "station_opt", metavar="S", help="Station file (default: the procedure's station:).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--out", metavar="DIR", help="Keep the run folder here (default: a temporary folder, removed).")
@report_errors
@_user_errors
def test_command(file, station_opt, seed, out):
    """Run the procedure in simulation and report its expect/assert clauses per step."""
    proc, station = _load(file, station_opt)
    ok, _ = _check(proc, station)
    if not ok:
        click.echo(f"{file}: not tested: the file has errors", err=True)
        sys.exit(EXIT_BAD)
    with tempfile.TemporaryDirectory(prefix="tiltlab-test-") as tmp:
        result = start_run(file, out=out or tmp, seed=seed, observer=None, force_sim=True, reports=False,
                           proc=proc, station=station)
        code = _test_report(proc, result)
    sys.exit(code)


def _test_report(proc, result) -> int:
    from rich.table import Table

    from .run_summary import at_word  # wrapped or cut at a word, never mid-word

    console = _console()
    by_step: dict[int, list[dict]] = {}
    for c in result.checks:
        by_step.setdefault(c["step"], []).append(c)
    t = Table(title=f"{proc.name}: expect/assert per step")
    for col in ("step", "statement", "checks", "result"):
        t.add_column(col, overflow="fold")  # a word longer than the column folds; others wrap at words
    failed = 0
    for step in proc.steps:
        checks = by_step.get(step.index, [])
        ran = step.index <= result.last_completed_step or step.index in by_step
        bad = [c for c in checks if not c["passed"]]
        if bad:
            verdict = "[red]FAIL[/]"
            failed += 1
        elif step.index == result.stopped_in_step:  # where the run faulted or was aborted
            verdict = f"[red]{result.status.upper()}[/]"
        elif not ran:
            verdict = "[yellow]not reached[/]"
        elif checks:
            verdict = "[green]pass[/]"
        else:
            verdict = "—"
        t.add_row(str(step.index), at_word(step.text), f"{len(checks) - len(bad)}/{len(checks)}", verdict)
    console.print(t)
    for c in result.checks:
        if not c["passed"]:
            kind = "assert" if c["hard"] else "expect"
            click.echo(f"{proc.file}:{c['line']}: {kind} failed: {c['text']}"
                       + (f" ({c['message']})" if c["message"] else ""))
    n = len(result.checks)
    if result.status != "completed":
        console.print(f"run {result.status}: {result.reason}", markup=False, highlight=False)
    if n == 0:
        console.print("the procedure has no expect/assert clauses")
    ok = failed == 0 and result.status == "completed"
    console.print(f"{n - sum(not c['passed'] for c in result.checks)}/{n} checks passed; "
                  f"{'PASS' if ok else 'FAIL'}", markup=False, highlight=False)
    return EXIT_OK if ok else EXIT_BAD
