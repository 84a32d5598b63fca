"""A figure worker forked at the start of `tiltlab run`: it imports matplotlib while the check and the
scan run on the other core, then draws the report's figures (the jobs figure_jobs.py would draw) and
sends their PNGs back — half of them on a child of its own, as figure_jobs.start_jobs does.

Importing matplotlib was a large share of a virtual-time run's wall time, spent after the run;
here it is spent during it, on a core the scan does not use. The worker is forked before any driver
is opened or the run folder is made, so it holds no hardware connection, no lock and no journal; it
dies with its parent (PR_SET_PDEATHSIG, and an end of file on its pipe), and its drawing child with
it (figure_jobs.die_with_parent: a SIGKILL of `tiltlab run` leaves no orphan), ignores the run's signals
(the parent's handlers speak for the run: a Ctrl-C aborts the run, whose report is still drawn here),
and draws exactly what the parent would draw itself: anything it does not send back (a worker that
died, a job that does not pickle) the parent draws as before (docs/decisions.md, "Figures").
"""

from __future__ import annotations

import os
import pickle
import signal
import struct

_HEAD = struct.Struct("<Q")  # every message: its length, then a pickle
_installed: "Worker | None" = None  # the worker the next report's figures go to (figure_jobs.start_jobs)
_early: "Worker | None" = None  # forked by `prestart()` before the command's modules loaded, not yet taken


def _send(fd: int, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEAD.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view):]


def _recv(fd: int):
    """The next message, or None at an end of file (the other side left)."""
    head = _read(fd, _HEAD.size)
    if head is None:
        return None
    body = _read(fd, _HEAD.unpack(head)[0])
    return None if body is None else pickle.loads(body)


def _read(fd: int, n: int) -> bytes | None:
    parts, got = [], 0
    while got < n:
        b = os.read(fd, min(n - got, 1 << 20))
        if not b:
            return None
        parts.append(b)
        got += len(b)
    return b"".join(parts)


class Worker:
    """The parent's handle: `submit(jobs)` once, then `collect()`; `stop()` ends it whatever its state."""

    def __init__(self, pid: int, to_worker: int, from_worker: int):
        self.pid, self.to_worker, self.from_worker = pid, to_worker, from_worker
        self.answered = False  # it sent its figures: it only waits for its child and exits

    def submit(self, jobs) -> bool:
        """Send the jobs; False (the worker stopped) when they could not be sent."""
        try:
            _send(self.to_worker, list(jobs))
            return True
        except Exception:  # noqa: BLE001 — a job that does not pickle, a worker that died: drawn here
            self.stop()
            return False

    def collect(self) -> dict:
        """{job name: (value, smallest text px, note)} as plots.draw returns it; {} if the worker failed.
        A worker that answered is left to exit on its own (its teardown, a few ms, overlaps the writing
        of report.html) and is waited for by `stop()`, which `tiltlab run` calls before it ends."""
        try:
            out = _recv(self.from_worker) if self.pid else None
        except Exception:  # noqa: BLE001 — a torn message from a dying worker: drawn here instead
            out = None
        if isinstance(out, dict):
            self.answered = True
            self._close_pipes()
            return out
        self.stop()
        return {}

    def _close_pipes(self) -> None:
        """Close both pipes once: a second close could close a descriptor the number was given to since."""
        fds, self.to_worker, self.from_worker = (self.to_worker, self.from_worker), -1, -1
        for fd in fds:
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass

    def stop(self) -> None:
        """Close the pipes and wait for the worker, killed first unless it has answered (then it is
        reaping its own child, which a kill would leave to init); idempotent."""
        if not self.pid:
            return
        pid, self.pid = self.pid, 0
        self._close_pipes()
        if not self.answered:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass


def prestart() -> None:
    """Fork the worker now: as main.py looks `run` up (the `tiltlab` script, `python -m
    tiltlab.engine.cli.main`, click's CliRunner); after numpy (which both need) and before `run`'s own
    modules (lark, the checker, the runtime) load. A second call while this worker is not yet taken
    forks none. On a 2-core machine the second core is idle then, and the worker's imports are done
    before the run's analysis is (docs/decisions.md, "Figures"). `start()` hands this worker on; one
    not taken (a usage error, --help: click reads the arguments after the lookup) is stopped and
    waited for as this process exits."""
    global _early
    if _early is None:
        import numpy  # noqa: F401 — `run` imports it anyway: imported once, here, and the worker inherits it
        _early = _fork_worker()
        if _early is not None:
            import atexit

            atexit.register(drop_early)  # never an orphan, not even for a moment


def start() -> Worker | None:
    """The worker `prestart()` forked if it is still alive, else a new one where figure_jobs would
    fork (Linux, one thread, not switched off), else None."""
    global _early
    w, _early = _early, None
    if w is not None:
        try:
            done, _ = os.waitpid(w.pid, os.WNOHANG)
        except ChildProcessError:
            done = w.pid
        if not done:
            return w
        w.pid = 0  # it died (and is reaped now): its pipes closed, a new one forked
        w._close_pipes()
    return _fork_worker()


def drop_early() -> None:
    """Stop the worker `prestart()` forked, if any (a real-time run draws its figures itself, later)."""
    global _early
    w, _early = _early, None
    if w is not None:
        w.stop()


def _fork_worker() -> Worker | None:
    from tiltlab.reports.render.figure_jobs import can_fork

    if not can_fork() or os.environ.get("TILTLAB_REPORT_PLOTS", "1").strip().lower() in ("0", "no", "false", "off"):
        return None
    parent = os.getpid()
    try:
        jobs_r, jobs_w = os.pipe()
        out_r, out_w = os.pipe()
    except OSError:
        return None
    try:
        pid = os.fork()
    except OSError:
        for fd in (jobs_r, jobs_w, out_r, out_w):
            os.close(fd)
        return None
    if pid == 0:
        code = 1
        try:
            os.close(jobs_w)
            os.close(out_r)
            code = _serve(parent, jobs_r, out_w)
        finally:
            os._exit(code)
    os.close(jobs_r)
    os.close(out_w)
    return Worker(pid, jobs_w, out_r)


def _serve(parent: int, jobs_r: int, out_w: int) -> int:
    """The worker's life: die with the parent, import, wait for one set of jobs, draw, answer."""
    from tiltlab.reports.render.figure_jobs import die_with_parent

    if not die_with_parent(parent):  # without prctl the pipe's end of file still ends us
        return 0
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
    except Exception:  # noqa: BLE001 — no libc handle: malloc as it is
        libc = None
    _keep_freed_memory(libc)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(sig, signal.SIG_IGN)
    import gc

    # no collection while matplotlib loads (a tenth of its import here): what it builds is no garbage
    gc.disable()
    # the point of this process: everything the figures import, imported before they are asked for
    _skip_set_docstrings()
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.contour  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import matplotlib.patches  # noqa: F401

    import tiltlab.engine.model.region  # noqa: F401
    from tiltlab.reports.render import plots  # noqa: F401
    from tiltlab.reports.render.figure_jobs import start_jobs

    # all of it out of the collector's sight for good (the child forked to draw never walks, and so
    # never copies, those pages either), then collections for the figures' own garbage
    gc.freeze()
    gc.enable()
    jobs = _recv(jobs_r)
    if jobs is None:
        return 0  # the parent drew nothing (no report, a check that failed): nothing to do
    running = start_jobs(jobs)
    done = running.finish()  # this process and one child of its own, as the parent would
    _send(out_w, {name: (o.value, o.font_px, o.note) for name, o in done.items()})
    os.close(out_w)  # the parent reads its end of file now, not after this process's teardown
    running.close()  # the child's exit waited for with the answer already on its way
    return 0


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt() parameters (malloc.h)


def _keep_freed_memory(libc) -> None:
    """glibc's malloc gives every block over 128 kB its own mmap() and returns it to the system when it
    is freed, so each figure's canvas, its PNG rows and numpy's temporaries are faulted in page by page
    again. This process lives for one report, so it keeps freed memory for reuse instead: fewer
    faults, the same peak (docs/performance.md, "The worker's freed memory"); its child inherits
    the setting. Nothing changes where mallopt is not glibc's."""
    try:
        libc.mallopt(M_MMAP_THRESHOLD, 1 << 28)
        libc.mallopt(M_TRIM_THRESHOLD, 1 << 30)
    except Exception:  # noqa: BLE001 — no glibc (musl, no libc handle): malloc as it is
        pass


def _skip_set_docstrings() -> None:
    """As matplotlib defines each Artist class it builds the signature and docstring of its `set()`
    for help() and IDEs: a large share of its import, spent before any figure
    can be drawn. This process only draws and exits, so it skips them. `set()` is the same function
    without them, and nothing matplotlib draws reads them. The figures are byte for byte the parent's
    (tests/reports/test_figure_worker.py). A matplotlib without this hook is imported as it is."""
    try:
        from matplotlib.artist import (
            Artist,  # defines no subclass: every one is defined after this
        )
    except Exception:  # noqa: BLE001 — no matplotlib: the figures' own import says so, as before
        return
    if callable(getattr(Artist, "_update_set_signature_and_docstring", None)):
        Artist._update_set_signature_and_docstring = classmethod(lambda cls: None)


def install(worker: Worker | None) -> None:
    """The worker the next report's figures are sent to (None: none)."""
    global _installed
    _installed = worker


def take() -> Worker | None:
    """The installed worker, once: a second report draws its own figures."""
    global _installed
    w, _installed = _installed, None
    return w


def stop_installed() -> None:
    w = take()
    if w is not None:
        w.stop()
