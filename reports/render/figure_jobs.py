"""The report's figures drawn on two processes: the planned figures (plots.all_figures) split by their
cost between this process and one forked child, which sends its PNGs back through a pipe.

Figures are most of a report's time and each is independent, so on a machine with two cores the
report is ready in about half the time. The fork is used only where it is safe: on Linux, with no
other thread running (a fork copies one thread; a live display or a server thread could hold a lock
forever in the child). Anything else — no fork, a fork or pipe that fails, a child that dies — draws
the figures here, one after the other: the report is the same either way, only later
(docs/decisions.md, "Figures"). The environment variable TILTLAB_REPORT_PARALLEL=0 forces that.
The child dies with the process that forked it (`die_with_parent`): a killed command leaves no
orphan drawing on.
"""

from __future__ import annotations

import ctypes
import os
import pickle
import signal
import sys
import threading
from dataclasses import dataclass, field


@dataclass
class Job:
    name: str
    fn: object
    args: tuple = ()
    cost: float = 1.0  # relative drawing time (a panel of a time series is 1)


@dataclass
class Outcome:
    value: object = None
    font_px: float | None = None
    note: str | None = None


@dataclass
class Split:
    here: list = field(default_factory=list)
    child: list = field(default_factory=list)


def split(jobs) -> Split:
    """Longest first, each to the side with less work so far (this process on a tie)."""
    out, load = Split(), [0.0, 0.0]
    for j in sorted(jobs, key=lambda j: -j.cost):
        side = 0 if load[0] <= load[1] else 1
        (out.here if side == 0 else out.child).append(j)
        load[side] += j.cost
    return out


def can_fork() -> bool:
    if os.environ.get("TILTLAB_REPORT_PARALLEL", "1").strip().lower() in ("0", "no", "false", "off"):
        return False
    return sys.platform.startswith("linux") and hasattr(os, "fork") and threading.active_count() == 1


def run_jobs(jobs, *, parallel: bool = True) -> dict[str, Outcome]:
    return start_jobs(jobs, parallel=parallel).finish()


def start_jobs(jobs, *, parallel: bool = True) -> "Running":
    """Start the child's share now (when it can fork); `finish()` draws this process's share and
    collects the child's. Between the two the caller may do other work (write_all writes result.json
    and report.md and prints the run's summary there)."""
    if parallel and jobs:
        from tiltlab.reports.render import figure_worker

        worker = figure_worker.take()  # forked at the start of `tiltlab run`, matplotlib imported there
        if worker is not None and worker.submit(jobs):
            return FromWorker(list(jobs), worker)
    parts = split(jobs)
    if parallel and parts.child and can_fork():
        try:
            return Running(parts, _fork(parts.child))
        except OSError:
            pass  # no fork or no pipe here: all drawn here by finish()
    return Running(Split(here=list(jobs)), None)


class Running:
    def __init__(self, parts: Split, child):
        self.parts, self.child, self.result = parts, child, None
        self.unreaped = 0  # a child whose answer was read: its exit is waited for by close()

    def finish(self) -> dict[str, Outcome]:
        from tiltlab.reports.render.plots import draw

        if self.result is not None:
            return self.result
        out: dict[str, Outcome] = {}
        try:
            for j in self.parts.here:
                out[j.name] = Outcome(*draw(j))
        finally:
            theirs = self._read()
        for j in self.parts.child:
            out[j.name] = Outcome(*theirs[j.name]) if j.name in theirs else Outcome(*draw(j))
        self.result = out
        return out

    def _read(self) -> dict:
        """What the child sent, read to its end of file ({} if it failed: a child that dies before it
        has written the whole pickle leaves a torn one); its exit is waited for later, by close()."""
        if self.child is None:
            return {}
        pid, r = self.child
        self.child, self.unreaped = None, pid
        with os.fdopen(r, "rb") as f:  # read to the end before waiting: the child blocks on a full pipe
            data = f.read()
        try:
            out = pickle.loads(data)
        except Exception:  # noqa: BLE001 — a short message from a dying child: drawn here instead
            return {}
        return out if isinstance(out, dict) else {}

    def close(self) -> None:
        """Wait for the child (its answer read and dropped if finish() did not read it); idempotent."""
        self._read()
        pid, self.unreaped = self.unreaped, 0
        if pid:
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:
                pass


class FromWorker:
    """The jobs sent to the figure worker (figure_worker.py): what it does not send back is drawn here."""

    def __init__(self, jobs, worker):
        self.jobs, self.worker, self.result = jobs, worker, None

    def finish(self) -> dict[str, Outcome]:
        if self.result is None:
            w, self.worker = self.worker, None
            theirs = w.collect() if w is not None else {}
            from tiltlab.reports.render.plots import draw

            self.result = {j.name: Outcome(*(theirs[j.name] if j.name in theirs else draw(j))) for j in self.jobs}
        return self.result

    def close(self) -> None:
        """Leave without the figures (the report failed elsewhere): the worker is stopped, not waited for."""
        w, self.worker = self.worker, None
        if w is not None:
            w.stop()


PR_SET_PDEATHSIG = 1  # prctl(2)


def die_with_parent(parent: int) -> bool:
    """Ask the kernel to SIGKILL this forked process when the one that forked it dies (Linux's
    PR_SET_PDEATHSIG; nothing where there is no prctl), so that a SIGKILL of `tiltlab run` leaves no
    orphan drawing on. False when `parent` (its pid, taken before the fork) has already gone: it died
    before the setting took, and nothing will ever read this process's work."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except Exception:  # noqa: BLE001 — no prctl (not Linux): the pipe's broken end still ends the child
        pass
    return os.getppid() == parent


def _fork(jobs) -> tuple[int, int]:
    # imported once, before the fork: the child inherits matplotlib instead of importing it again
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401

    from tiltlab.reports.render.plots import draw

    parent = os.getpid()
    r, w = os.pipe()
    try:
        pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        raise
    if pid == 0:  # the child: draw its share, send it, leave without running the parent's exit code
        code = 1
        try:
            os.close(r)
            if die_with_parent(parent):  # else the parent is gone: nobody would read the figures
                for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2):
                    signal.signal(sig, signal.SIG_IGN)  # the parent's handlers speak for the run; it waits for us
                data = pickle.dumps({j.name: draw(j) for j in jobs}, protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(w, "wb") as f:
                    f.write(data)
                code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r
