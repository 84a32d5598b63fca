"""The report's figures drawn on a pool of forked processes (concurrent.futures' ProcessPoolExecutor,
fork context), each figure a `Job` whose PNG comes back pickled.

Figures are most of a report's time and each is independent. Two ways to use the pool:
- `tiltlab run` starts one early (`start`, then `install`): its workers import matplotlib while the
  check and the scan run on the other core, and later draw every figure; the command's own process
  never imports matplotlib.
- Anything else (`tiltlab report`, a second report) gets one on demand in `start_jobs`: this process
  draws the larger share and one worker, forked once matplotlib is imported here, the rest.
Either way the figures are assembled in the planned order, byte for byte those drawn on one process.

The fork is used only where it is safe: on Linux, with no other thread running (a fork copies one
thread; a live display or a server thread could hold a lock forever in the child). Anything else, and
any job the pool does not draw (a worker that died, a job that does not pickle), is drawn here: the
report is the same either way, only later (docs/decisions.md, "Figures"). The environment variable
TILTLAB_REPORT_PARALLEL=0 forces that. Every worker dies with the process that forked it
(engine/base/forked.py `die_with_parent`): a SIGKILL of `tiltlab run` leaves no orphan drawing on.
"""

from __future__ import annotations

import ctypes
import gc
import multiprocessing.context
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

from tiltlab.engine.base.forked import become_worker, can_fork, switched_off
from tiltlab.reports.render.canvas import draw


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
    pool: list = field(default_factory=list)


def split(jobs) -> Split:
    """Longest first, each to the side with less work so far (this process on a tie)."""
    out, load = Split(), [0.0, 0.0]
    for j in sorted(jobs, key=lambda j: -j.cost):
        side = 0 if load[0] <= load[1] else 1
        (out.here if side == 0 else out.pool).append(j)
        load[side] += j.cost
    return out


class _Fork(multiprocessing.context.ForkContext):
    """The fork context, keeping the processes it starts: the pool can then be ended by killing them
    when a report that failed leaves figures still drawing (ProcessPoolExecutor only waits)."""

    def __init__(self):
        self.processes = []

    def Process(self, *args, **kwargs):  # noqa: N802 — the context's own name for it
        p = super().Process(*args, **kwargs)
        self.processes.append(p)
        return p


class FigurePool:
    """One forked process (a ProcessPoolExecutor of one worker, forked now) that draws the batches of
    jobs sent by `submit`; `close()` ends it whatever its state."""

    def __init__(self):
        self.context = _Fork()
        self.executor = ProcessPoolExecutor(1, mp_context=self.context, initializer=_start_worker,
                                            initargs=(os.getpid(),))
        self.executor.submit(int)  # the fork context forks the worker at the first submit: now

    def submit(self, fn, jobs):
        """The future of `fn(jobs)` drawn there ({job name: draw's tuple}), or None when the pool
        refuses it (broken: its worker died; or closed): then they are drawn here."""
        try:
            return self.executor.submit(fn, jobs)
        except RuntimeError:
            return None

    def close(self, *, kill: bool = False) -> None:
        """Wait for the worker to exit, killed first with `kill` (its figures no longer wanted);
        idempotent."""
        if self.executor is None:
            return
        executor, self.executor = self.executor, None
        if kill:
            for p in self.context.processes:
                if p.is_alive():
                    p.kill()
        executor.shutdown(wait=True, cancel_futures=True)


def draw_each(jobs) -> dict[str, tuple]:
    """The jobs drawn one after the other in this process."""
    return {j.name: draw(j) for j in jobs}


def draw_shared(jobs) -> dict[str, tuple]:
    """The jobs drawn here and on one more worker where it can fork (`start_jobs` without an installed
    pool): the task `tiltlab run`'s worker is sent, after matplotlib's import."""
    d = _shared(jobs)
    try:
        return {name: (o.value, o.font_px, o.note) for name, o in d.finish().items()}
    finally:
        d.close()


class Drawing:
    """Figures being drawn: `finish()` draws this process's share and collects the pool's (drawing
    here what it did not send back); `close()` leaves without them. Between the two the caller may do
    other work (write_all writes result.json and report.md and prints the run's summary there)."""

    def __init__(self, jobs, here, future=None, pool: FigurePool | None = None):
        self.jobs, self.here, self.future, self.pool = list(jobs), list(here), future, pool
        self.result: dict[str, Outcome] | None = None

    def finish(self) -> dict[str, Outcome]:
        if self.result is None:
            out = {j.name: Outcome(*draw(j)) for j in self.here}
            theirs = self._theirs()
            for j in self.jobs:
                if j.name not in out:
                    out[j.name] = Outcome(*(theirs[j.name] if j.name in theirs else draw(j)))
            self.result = out
        return self.result

    def _theirs(self) -> dict:
        if self.future is None:
            return {}
        try:
            out = self.future.result()
        except Exception:  # noqa: BLE001 — a worker that died, a job that did not pickle: drawn here
            return {}
        return out if isinstance(out, dict) else {}

    def close(self) -> None:
        """The pool's worker ended: waited for once it has answered, else killed; idempotent."""
        pool, self.pool = self.pool, None
        if pool is not None:
            pool.close(kill=self.future is not None and not self.future.done())


def run_jobs(jobs, *, parallel: bool = True) -> dict[str, Outcome]:
    d = start_jobs(jobs, parallel=parallel)
    try:
        return d.finish()
    finally:
        d.close()


def start_jobs(jobs, *, parallel: bool = True) -> Drawing:
    """Send the jobs to the pool `tiltlab run` installed (its worker shares them with one more of its
    own), else share them between this process and one worker (when it can fork); `finish()` collects
    them."""
    jobs = list(jobs)
    if not (parallel and jobs):
        return Drawing(jobs, jobs)
    pool = take()
    if pool is not None:
        return Drawing(jobs, [], pool.submit(draw_shared, jobs), pool)
    return _shared(jobs)


def _shared(jobs) -> Drawing:
    parts = split(jobs)
    if parts.pool and can_fork():
        _import_matplotlib()  # before the fork: the worker inherits it, and this process draws too
        try:
            pool = FigurePool()
        except OSError:  # no fork or no pipe here: all drawn here by finish()
            return Drawing(jobs, jobs)
        return Drawing(jobs, parts.here, pool.submit(draw_each, parts.pool), pool)
    return Drawing(jobs, jobs)


def start() -> FigurePool | None:
    """A pool for `tiltlab run`'s report, forked now, or None where it may not fork or no figure will be
    drawn (TILTLAB_REPORT_PLOTS=0). Its worker inherits this process's modules: the figures' own
    (tiltlab.reports.render.plots) are imported before, so that it imports only matplotlib."""
    if not can_fork() or switched_off("TILTLAB_REPORT_PLOTS"):
        return None
    try:
        return FigurePool()
    except OSError:  # no fork or no pipe here: the figures are drawn in this process
        return None


_installed: FigurePool | None = None  # the pool the next report's figures go to (start_jobs)


def install(pool: FigurePool | None) -> None:
    """The pool the next report's figures are sent to (None: none)."""
    global _installed
    _installed = pool


def take() -> FigurePool | None:
    """The installed pool, once: a second report starts its own."""
    global _installed
    pool, _installed = _installed, None
    return pool


def _start_worker(parent: int) -> None:
    """A worker's start (the pool's initializer): a worker of engine/base/forked.py's kind (it dies
    with the parent and leaves the run's signals to it), that imports matplotlib before any figure is
    asked for."""
    become_worker(parent)
    try:
        _keep_freed_memory(ctypes.CDLL(None, use_errno=True))
    except Exception:  # noqa: BLE001 — no libc handle: malloc as it is
        pass
    # no collection while matplotlib loads (a tenth of its import here): what it builds is no garbage
    gc.disable()
    _skip_set_docstrings()
    try:
        _import_matplotlib()
    except ImportError:  # no matplotlib: each figure's own import says so, in its note
        pass
    # all of it out of the collector's sight for good, then collections for the figures' own garbage
    gc.freeze()
    gc.enable()


def _import_matplotlib() -> None:
    """Everything the figures import from matplotlib (`tiltlab run`'s own process never imports it)."""
    import matplotlib.backends.backend_agg  # noqa: F401 — start-up: in the drawing processes only
    import matplotlib.contour  # noqa: F401 — start-up: as above
    import matplotlib.figure  # noqa: F401 — start-up: as above
    import matplotlib.patches  # noqa: F401 — start-up: as above


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt() parameters (malloc.h)
# Blocks up to this size are kept for reuse when freed; larger ones (a figure's canvas, matplotlib's
# resampled images) are still unmapped: kept, each of the two drawing processes held its largest
# figure's temporaries to the end, when both draw at once and the run's memory peaks.
KEPT_BLOCK_BYTES = 1 << 21


def _keep_freed_memory(libc) -> None:
    """glibc's malloc gives every block over 128 kB its own mmap() and returns it to the system when it
    is freed, so each figure's canvas, its PNG rows and numpy's temporaries are faulted in page by page
    again, about half of a worker's page faults. A worker lives for one report, so it keeps freed blocks
    up to KEPT_BLOCK_BYTES for reuse instead. Nothing changes where mallopt is not glibc's."""
    try:
        libc.mallopt(M_MMAP_THRESHOLD, KEPT_BLOCK_BYTES)
        libc.mallopt(M_TRIM_THRESHOLD, 1 << 30)
    except Exception:  # noqa: BLE001 — no glibc (musl, no libc handle): malloc as it is
        pass


def _skip_set_docstrings() -> None:
    """As matplotlib defines each Artist class it builds the signature and docstring of its `set()`
    for help() and IDEs: about a third of its import, spent before any figure can be drawn. A worker
    only draws and exits, so it skips them. `set()` is the same function without them, and nothing
    matplotlib draws reads them: the figures are byte for byte the parent's
    (tests/reports/test_figure_pool.py). A matplotlib without this hook is imported as it is."""
    try:
        # Artist defines no subclass: every one is defined after it
        from matplotlib.artist import Artist  # start-up: drawing processes only
    except Exception:  # noqa: BLE001 — no matplotlib: the figures' own import says so, as before
        return
    if callable(getattr(Artist, "_update_set_signature_and_docstring", None)):
        Artist._update_set_signature_and_docstring = classmethod(lambda cls: None)
