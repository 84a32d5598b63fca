"""`tiltlab run`, `tiltlab resume` and `tiltlab test`: a procedure on its station, through the scan engine.

    tiltlab run FILE [--station S] [--out DIR] [--realtime [--sched-fifo PRIO]] [--seed N] [--operator NAME]
                [--unit SN] [--serve [HOST:]PORT] [--param NAME=VALUE …]
    tiltlab resume RUN_DIR [--realtime] [--sched-fifo PRIO]
    tiltlab test FILE [--station S] [--seed N] [--out DIR] [--param NAME=VALUE …]

`run` checks the file first and sends nothing to any driver when it has errors. On a simulated
station the run goes in virtual time (an hour of procedure in seconds) unless `--realtime`; hardware
stations always run in real time. Ctrl-C (SIGINT) and SIGTERM abort the run through the station's
safe state; SIGUSR1 pauses at the end of the current step, SIGUSR2 continues.

A hidden option `--pace F` (virtual time only) lets station time run F times faster than wall time
instead of as fast as possible: tests use it to signal a run in the middle of a measurement.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import tempfile
from pathlib import Path

import click

# numpy before tiltlab's chain of packages that needs it: loaded at its bottom, numpy's nested imports
# crossed an edge of CPython 3.11's 16 kB frame-stack chunks ~850 times, each crossing an mmap and
# a munmap (docs/performance.md)
import numpy  # noqa: F401

from tiltlab.engine.app.progress import BarDisplay, Fanout, LineProgress
from tiltlab.engine.app.sched_fifo import Fifo, FifoRefused
from tiltlab.engine.app.session import (
    AlreadyCompleted,
    check,
    load,
    prepare_resume,
    resume_estimate,
    run_resume,
    start,
)
from tiltlab.engine.base import gcpause
from tiltlab.engine.cli.main import print_diagnostics, report_errors
from tiltlab.engine.cli.summary import (
    EXIT_BAD,
    EXIT_OK,
    at_word,
    coverage_text,
    exit_code,
    print_summary,
)
from tiltlab.engine.core.run.executor import measurement_has_data
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.record import events as journal_events
from tiltlab.engine.record.run_folder import load_run_station

# ---------------------------------------------------------------- loading and checking


def _check(proc, station):
    """Run the checker; print its diagnostics; return (ok, duration estimate in s or None)."""
    result = check(proc, station)
    if result.diagnostics:
        print_diagnostics(result.diagnostics)
    return result.ok, getattr(result, "duration_s", None)


# ---------------------------------------------------------------- display


class PlainObserver:
    """Lines for logs and pipes: one per step boundary, state change and fault."""

    def __init__(self, proc, echo=click.echo):
        self.n = len(proc.steps)
        self.echo = echo
        self.proc = proc

    def state(self, old, new, reason):
        if new in ("paused", "completed", "aborted", "faulted") or old == "paused":
            self.echo(f"state: {old} -> {new}" + (f" ({reason})" if reason else ""))

    def step_start(self, step):
        from tiltlab.engine.app.step_text import step_text

        self.echo(f"step {step.index}/{self.n}: {step_text(step.text, self.proc)}")

    def step_end(self, step):
        pass

    def tick(self, ex):
        pass

    def event(self, rec):
        ev = rec.get("event")
        if ev == journal_events.FAULT:
            self.echo(f"FAULT ({rec['source']}): {rec['reason']}")
            if rec.get("traceback"):
                self.echo("  an error inside tiltlab or a driver: its traceback is in journal.jsonl (fault event)")
        elif ev == journal_events.SAFE_STATE:
            self.echo(f"safe state: {', '.join(rec['actions'])} ({'ok' if rec['ok'] else 'FAILED'})")
        elif ev == journal_events.MEASUREMENT:
            if measurement_has_data(rec):
                axes = ", ".join(f"{a}: difference {rec['observed_g'][a] * 1e6:+.3f} ug "
                                 f"(expected {rec['expected_g'][a] * 1e6:+.3f})" for a in rec["axes"])
            else:
                axes = f"no data ({coverage_text(rec)})"
            self.echo(f"  measurement {rec['id']} (repeat {rec['repeat']}): {axes}")
        elif ev == journal_events.LOG:
            self.echo(f"  log: {rec['message']}")
        elif ev == journal_events.CHECK and not rec["passed"]:
            self.echo(f"  {'assert' if rec['hard'] else 'expect'} failed (line {rec['line']}): {rec['text']}")


def RichObserver(proc, duration_s, console, first_step: int = 1):
    """The terminal's display (engine/app/progress.py: a bar and live lines cut to the width) with the
    event lines of PlainObserver above it."""
    return BarDisplay(proc, duration_s, console,
                      PlainObserver(proc, echo=lambda s: console.print(s, markup=False, highlight=False)),
                      first_step)


def _escape(text: str) -> str:
    # start-up: rich only where a terminal's table is printed (not in pipes)
    from rich.markup import escape

    return escape(text)


def _hms(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}"


def _console(**options):
    """The terminal's console (`options` go to rich's Console: tests give a file and a width). Text is
    printed as written: no highlighting, and no emoji codes (rich would print ":warning:" in a
    procedure's message as a sign; it also saves loading rich's emoji table and matching every line
    against it)."""
    # start-up: rich only where it prints (_EarlySummary.console)
    from rich.console import Console

    if "width" not in options and "file" not in options and not sys.stdout.isatty() and not os.environ.get("COLUMNS"):
        # a pipe or a log has no width: rich's 80 columns cut the tables' cells ("inconclusi…"), so
        # the rows are printed whole (a table is as wide as its content, never padded to this)
        options["width"] = 400
    return Console(highlight=False, emoji=False, **options)


class _EarlySummary:
    """The closing summary, printed as soon as result.json is written and before report.html's figures
    are drawn (reports.write_all's on_result): the operator reads the verdict while the figures are
    made; `run folder:` follows once every report is on disk. The bar's display stops first."""

    def __init__(self, proc, console=None, then=None):
        self.proc, self.display, self.printed, self.announced = proc, None, False, False
        self._console = console
        self.then = then  # then(result) once the summary is out: the history's row (run_command)

    @property
    def console(self):
        """rich's Console, made when first used. Output that is not a terminal has no bar, so nothing
        uses it before the summary, which is printed while the figures are drawn: rich's import
        is then spent beside the drawing, not before the run (docs/decisions.md, "Figures")."""
        if self._console is None:
            self._console = _console()
        return self._console

    def reports_start(self) -> None:
        """The run is over: its bar stops (rich's Live stops once; the `with` ends it again harmlessly),
        and with it the display's refresh thread, so the report's figures may use a second process."""
        if self.display is not None:
            self.display.__exit__(None, None, None)
        if not self.announced:  # the figures take a while: the operator knows what is going on
            self.announced = True
            _say(lambda: click.echo("writing reports…"))

    def __call__(self, result, report) -> None:
        result.report = report
        self.reports_start()
        self.printed = True
        _say(lambda: (print_summary(result, self.console, self.proc), self.console.file.flush()))
        if self.then is not None:
            self.then(result)


def _say(fn) -> None:
    try:
        fn()
    except (BrokenPipeError, SystemExit):
        # `tiltlab run … | head`: the reader left (rich turns that into SystemExit(1) itself); the
        # run and its record are fine, and the exit status still says how the run ended
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except OSError:
            pass


def _run_display(proc, duration, fn, extra=(), then=None, first_step: int = 1):
    """Run `fn(observer, early_summary)` with the terminal's display (engine/app/progress.py) and the
    `extra` observers; returns (the summary's printer, the result). The printer's console is made only
    where it is used; `then(result)` follows the early summary, where there is one."""
    if sys.stdout.isatty():
        early = _EarlySummary(proc, _console(), then)
        with RichObserver(proc, duration, early.console, first_step) as obs:
            early.display = obs
            result = fn(Fanout(obs, *extra), early)
    else:
        early = _EarlySummary(proc, then=then)
        result = fn(Fanout(PlainObserver(proc), LineProgress(proc, duration, first_step=first_step), *extra), early)
    result.summary_printed = early.printed
    return early, result


def _say_reports_not_written(failed) -> None:
    """Why the reports were not written (engine/app/reports.py ReportsNotWritten), on stderr."""
    if failed is None:
        return
    if failed.diagnostics:
        print_diagnostics(failed.diagnostics)
    if failed.warning:
        click.echo(failed.warning, err=True)


def _finish(summary: _EarlySummary, result, proc) -> None:
    _say_reports_not_written(result.reports_not_written)
    code, _ = exit_code(result)  # 1 also when an expect or assert failed; the summary says why

    def say():
        if not getattr(result, "summary_printed", False):  # no report (or none written): said here
            print_summary(result, summary.console, proc)
            summary.console.file.flush()
        if result.status != "completed":  # the exact command, to be copied (a folder name may need quotes)
            import shlex

            click.echo(f"to continue it: tiltlab resume {shlex.quote(str(result.run_dir))}")
        click.echo(f"run folder: {result.run_dir}")  # never wrapped, and last: it is there to be copied
        sys.stdout.flush()

    _say(say)
    sys.exit(code)


# ---------------------------------------------------------------- commands


def _user_errors(func):
    """Outside the scan (checking, making the folder, writing the reports) a Ctrl-C or an OS error
    is still a message and exit code 1, never a traceback; inside the scan the executor's own
    handlers turn them into the safe state and an aborted/faulted run."""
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



def _params(texts) -> dict[str, str]:
    from tiltlab.engine.lang.param_override import split

    return split(texts)


def _serve_spec(value):
    """--serve checked before anything runs: a usage error (exit code 2), not a traceback."""
    if value is None:
        return None
    # start-up: the live page's modules (aiohttp) only where --serve asks for it
    from tiltlab.engine.app.console_server import ServeSpecError, parse_spec

    try:
        parse_spec(value)
    except ServeSpecError as e:
        raise click.BadParameter(str(e)) from None
    return value


_SCHED_FIFO_HELP = ("Scan under SCHED_FIFO at priority PRIO (1-99; 10 is plenty: above every normal task), "
                    "real time only; refused with exit status 1 if the system does not allow it (docs/runtime.md).")


def _enter_fifo(priority, real_time: bool, what: str):
    """--sched-fifo before anything is sent to the station (engine/app/sched_fifo.py): a usage error in
    virtual time (a loop that never sleeps must not run under SCHED_FIFO), exit status 1 with one
    line when the system refuses."""
    if priority is not None and not real_time:
        raise click.UsageError("--sched-fifo needs real time (--realtime, or a hardware station): "
                               "a virtual-time run never sleeps")
    try:
        return Fifo(priority)
    except FifoRefused as e:
        click.echo(f"{what}: not run: --sched-fifo {priority}: {e}; nothing was sent to the station", err=True)
        sys.exit(EXIT_BAD)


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
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="Replace a procedure parameter, the value as in params: (e.g. 'step=40 arcsec'); repeatable; journalled.")
@click.option("--sched-fifo", type=click.IntRange(1, 99), metavar="PRIO", help=_SCHED_FIFO_HELP)
@click.option("--pace", type=float, hidden=True, help="Virtual time at F times wall time (tests).")
@report_errors
@_user_errors
def run_command(file, station_opt, out, realtime, seed, operator, unit, serve, params, sched_fifo, pace):
    """Run a procedure on its station; the record goes to a new folder under --out.

    The file is checked first and refused if it has errors. Ctrl-C or SIGTERM stops the run through
    the station's safe state (all data kept; `tiltlab resume` continues it); SIGUSR1 pauses at the
    end of the current step, SIGUSR2 continues. Exit status 0 when the run completed and every
    expect and assert held; 1 when it did not complete or any expect or assert failed (the closing
    summary's "exit status" row says which).
    """
    # start-up: the figures' modules for `run` only; plots is loaded before the pool forks, so that
    # its workers inherit it (frozen with the command's modules: engine/base/gcpause.py)
    with gcpause.loading():
        from tiltlab.reports.render import figure_pool, plots  # noqa: F401

    # virtual time only: there matplotlib's import is a large part of the run's wall time, and the
    # pool's workers import it during the check and the scan (reports/render/figure_pool.py); a
    # real-time run is long, and its scan shares the machine with nothing it did not ask for
    pool = None if realtime else figure_pool.start()
    try:
        proc, station = load(file, station_opt, _params(params))
        if unit is not None and station.multi_unit:
            raise click.UsageError("--unit names the one unit of a station; a station with several units (imus:) "
                                   "gives each unit's serial as its `unit:` (docs/stations.md)")
        if pool is not None and station.simulated:
            figure_pool.install(pool)
        elif pool is not None:
            pool.close(kill=True)
        _run_checked(file, proc, station, out, realtime, seed, operator, unit, serve, sched_fifo, pace)
    finally:
        figure_pool.install(None)  # not used (no report drawn): ended below, never left behind
        if pool is not None:
            pool.close(kill=True)


def _run_checked(file, proc, station, out, realtime, seed, operator, unit, serve, sched_fifo, pace):
    ok, duration = _check(proc, station)
    if not ok:
        click.echo(f"{file}: not run: the file has errors (nothing was sent to the station)", err=True)
        sys.exit(EXIT_BAD)
    timing = "virtual time" if station.simulated and not realtime else "real time"
    fifo = _enter_fifo(sched_fifo, timing == "real time", file)
    about = f", about {_hms(duration)} of station time" if duration else ""
    click.echo(f"{proc.name} on station {station.name}: {len(proc.steps)} steps{about}, in {timing}"
               + (f" under SCHED_FIFO {sched_fifo}" if sched_fifo else ""))
    if serve:
        # start-up: as in _serve_spec
        from tiltlab.engine.app.console_server import serving

        live = serving(serve, proc, station, duration, echo=click.echo, warn=_warn)
    else:  # no page: asyncio and the server's modules are not imported (a virtual-time run is short)
        live = contextlib.nullcontext(None)
    with fifo:  # back to the normal policy at the run's end state, before the reports (sched_fifo.py)
        indexer = _indexer(out, station)
        try:
            with live as page:  # docs/console.md
                summary, result = _run_display(proc, duration, lambda obs, early: start(
                    file, out=out, realtime=realtime, seed=seed, operator=operator, pace=pace, observer=obs,
                    proc=proc, station=station, unit=unit, on_result=early), extra=(indexer, page, fifo),
                    then=lambda r: indexer.finish(r.run_dir))  # the row while the figures are drawn
                indexer.finish(result.run_dir)  # (done already when the summary came early)
        finally:
            indexer.close()  # a bounded wait for the rows (engine/record/history.py)
    _finish(summary, result, proc)


def _warn(message: str) -> None:
    click.echo(message, err=True)


def _indexer(runs_dir: Path, station):
    """The run history's indexer of the runs under `runs_dir` (engine/record/history.py)."""
    # start-up: sqlite3 and the history only where a run is indexed (`tiltlab test` indexes none)
    with gcpause.loading():  # engine/base/gcpause.py
        from tiltlab.engine.record.history import Indexer, database_url

    return Indexer(database_url(runs_dir, station), warn=_warn)


def _index_as_found(run_dir: Path) -> None:
    """A resume that runs nothing still indexes the folder as it is on disk: a run killed after its
    `run_end` (or in its scan) was left `running` in the index. The database is found as for the run
    (the folder's station copy may name one)."""
    try:
        station = load_run_station(run_dir)
    except Exception:  # a folder whose station copy cannot be read: TILTLAB_DB or the runs folder's file
        station = None
    indexer = _indexer(run_dir.parent, station)
    try:
        indexer.finish(run_dir)
    except Exception as e:  # the folder as found cannot be read back: the resume's own message says why
        _warn(f"warning: {run_dir} not indexed ({type(e).__name__}: {e})")
    indexer.close()


@click.command("resume")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True))
@click.option("--realtime", is_flag=True,
              help="Accepted for a run that ran in real time (a resume keeps the run's time; refused otherwise).")
@click.option("--force", is_flag=True,
              help="Resume although the folder's copies (procedure.yaml, station.yaml, noise-from.json, imu-calibration.json) differ from what ran (journalled).")
@click.option("--sched-fifo", type=click.IntRange(1, 99), metavar="PRIO", help=_SCHED_FIFO_HELP)
@click.option("--pace", type=float, hidden=True)
@report_errors
@_user_errors
def resume_command(run_dir, realtime, force, sched_fifo, pace):
    """Continue an interrupted run from its last completed top-level step, in the same folder.

    A completed run has nothing to resume; its reports are written again if they are missing or
    older than the journal. An edited copy (procedure.yaml, station.yaml, noise-from.json, imu-calibration.json) is refused unless --force.
    Exit status as for `tiltlab run`: 1 when the run does not complete or any expect or assert failed.
    """
    run_dir = Path(run_dir)
    try:
        plan = prepare_resume(run_dir, force=force)
    except DiagnosticError as e:
        # E503: the process that holds the folder indexes it; E504: its journal cannot be read
        if not any(d.code in ("E503", "E504") for d in e.diagnostics):
            _index_as_found(run_dir)
        raise
    if isinstance(plan, AlreadyCompleted):
        _index_as_found(run_dir)  # after its reports are written again: the row has their figures
        if not plan.rewritten:
            click.echo(f"{run_dir}: the run is already completed; nothing to resume")
            sys.exit(EXIT_OK)
        why = ", ".join(f"{n} ({w})" for n, w in plan.rewritten.items())
        _say_reports_not_written(plan.reports_not_written)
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
    if realtime and not plan.realtime and plan.station.simulated:
        plan.close()  # one record, one time base: a part in real time would not compare with the rest
        raise click.UsageError(f"{run_dir} ran in virtual time; a resume keeps the run's time "
                               "(leave out --realtime, or start a new run with --realtime)")
    realtime = realtime or plan.realtime
    fifo = _enter_fifo(sched_fifo, realtime or not plan.station.simulated, str(run_dir))
    left = resume_estimate(plan)  # the progress of this segment, on its own clock
    click.echo(f"resuming {run_dir} after step {plan.point.step} of {len(proc.steps)}"
               + (f", about {_hms(left)} of station time left" if left else ""))
    with fifo:
        indexer = _indexer(run_dir.parent, plan.station)
        try:
            summary, result = _run_display(proc, left, lambda obs, early: run_resume(
                plan, realtime=realtime, pace=pace, observer=obs, on_result=early), extra=(indexer, fifo),
                then=lambda r: indexer.finish(run_dir), first_step=plan.point.step + 1)
            indexer.finish(run_dir)
        finally:
            indexer.close()
    _finish(summary, result, proc)


@click.command("test")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--station", "station_opt", metavar="S", help="Station file (default: the procedure's station:).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--out", metavar="DIR", help="Keep the run folder here (default: a temporary folder, removed).")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="Replace a procedure parameter, the value as in params: (e.g. 'step=40 arcsec'); repeatable; journalled.")
@report_errors
@_user_errors
def test_command(file, station_opt, seed, out, params):
    """Run the procedure in simulation and report its expect/assert clauses per step."""
    proc, station = load(file, station_opt, _params(params))
    ok, _ = _check(proc, station)
    if not ok:
        click.echo(f"{file}: not tested: the file has errors", err=True)
        sys.exit(EXIT_BAD)
    with tempfile.TemporaryDirectory(prefix="tiltlab-test-") as tmp:
        result = start(file, out=out or tmp, seed=seed, observer=None, force_sim=True, reports=False,
                           proc=proc, station=station)
        code = _test_report(proc, result)
    sys.exit(code)


def _test_report(proc, result) -> int:
    from rich.table import Table  # start-up: rich only where it prints (as _console)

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
        # the statement is text: "[bold]" in it is not a style, "[/x]" not an error
        t.add_row(str(step.index), _escape(at_word(step.text)), f"{len(checks) - len(bad)}/{len(checks)}", verdict)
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
