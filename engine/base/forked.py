"""Independent pure work spread over forked processes (concurrent.futures' ProcessPoolExecutor, fork
context), where forking is safe, else done here; the results are the same either way, in order.

The fork is used only on Linux, with no other thread running (a fork copies one thread: a live display
or a server thread could hold a lock forever in the child), and not where TILTLAB_REPORT_PARALLEL=0
switches it off. Each worker dies with the process that forked it (`die_with_parent`), ignores the
command's signals (the parent's handlers speak for the command) and moves what it inherited out of
the collector's sight, so that its collections do not copy the parent's pages.
"""

from __future__ import annotations

import ctypes
import gc
import importlib
import os
import signal
import sys
import threading
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

PR_SET_PDEATHSIG = 1  # prctl(2)


def switched_off(name: str) -> bool:
    return os.environ.get(name, "1").strip().lower() in ("0", "no", "false", "off")


def can_fork() -> bool:
    """Linux, this process's only thread, and not switched off (TILTLAB_REPORT_PARALLEL=0)."""
    if switched_off("TILTLAB_REPORT_PARALLEL"):
        return False
    return sys.platform.startswith("linux") and hasattr(os, "fork") and threading.active_count() == 1


def die_with_parent(parent: int) -> bool:
    """Ask the kernel to SIGKILL this forked process when the thread that forked it ends (Linux's
    PR_SET_PDEATHSIG; nothing where there is no prctl), so that a SIGKILL of the command leaves no
    orphan working on; the pool is forked by the main thread, whose end is the process's. False when
    `parent` (its pid, taken before the fork) has already gone: it died before the setting took, and
    nothing will ever read this process's work."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except Exception:  # noqa: BLE001 — no prctl (not Linux): the pool's broken pipe still ends the worker
        pass
    return os.getppid() == parent


def become_worker(parent: int) -> None:
    """A forked worker's first act (a pool's initializer calls it): die with `parent`, and exit now if
    it is gone already; ignore the command's signals (the parent's handlers speak for the command: a
    Ctrl-C aborts a run, whose report is still finished there)."""
    if not die_with_parent(parent):
        os._exit(0)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(sig, signal.SIG_IGN)


def _start(parent: int, modules: tuple[str, ...] = ()) -> None:
    """A pool's initializer: a worker (`become_worker`) that imports `modules` (a Prepared process's), then
    moves all it has out of the collector's sight, in itself and in the processes it forks."""
    become_worker(parent)
    collecting = gc.isenabled()
    gc.disable()  # what the imports build is no garbage
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 — a broken install: the work's own import says so, where it runs
            pass
    gc.freeze()
    if collecting:
        gc.enable()


def map_forked(fn, items: list[tuple]) -> list:
    """[fn(*item) for item in items], one forked process per item where `can_fork()` (more processes
    than cores: the last to finish shares a core, instead of waiting for one); here where it cannot
    fork, or for whatever a worker that died did not send back. `fn` and its results must pickle."""
    items = list(items)
    if len(items) < 2 or not can_fork():
        return [fn(*item) for item in items]
    try:
        executor = ProcessPoolExecutor(len(items), mp_context=get_context("fork"), initializer=_start,
                                       initargs=(os.getpid(),))
    except OSError:  # no fork or no pipe here
        return [fn(*item) for item in items]
    out: list = []
    with executor:
        futures = [executor.submit(fn, *item) for item in items]
        for future, item in zip(futures, items):
            try:
                out.append(future.result())
            except BrokenProcessPool:
                out.append(fn(*item))
    return out


class Prepared:
    """A forked process that imports `modules` at once, beside whatever this process does next, and later
    runs one `map_forked(fn, items)` there, its items spread over forked processes of its own: a
    library's import taken off the critical path of work that needs it only at its end. Where this
    process may not fork (`can_fork()`), none is started and `map` runs map_forked here; so it does
    when the process died. One batch: the process ends with it (`map`, else `close`)."""

    def __init__(self, modules: tuple[str, ...]):
        self.executor = None
        if not can_fork():
            return
        try:
            self.executor = ProcessPoolExecutor(1, mp_context=get_context("fork"), initializer=_start,
                                                initargs=(os.getpid(), tuple(modules)))
            self.executor.submit(int)  # the fork context forks at the first submit: now
        except OSError:  # no fork or no pipe here
            self.executor = None

    def map(self, fn, items: list[tuple]) -> list:
        """map_forked(fn, items), there if the process is alive, else here; the same list either way."""
        items = list(items)
        executor, self.executor = self.executor, None
        if executor is not None:
            # leaving the block waits for the process and the executor's thread: both gone before
            # anything else here forks (can_fork)
            with executor:
                try:
                    return executor.submit(map_forked, fn, items).result()
                except BrokenProcessPool:
                    pass
        return map_forked(fn, items)

    def close(self) -> None:
        """End the process without a batch (idempotent; `map` ends it too)."""
        executor, self.executor = self.executor, None
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)
