"""SCHED_FIFO for the real-time scan (`tiltlab run --sched-fifo PRIO`, `tiltlab emulate --sched-fifo PRIO`).

Under the default policy a loaded machine wakes a sleeping scan late by milliseconds; a SCHED_FIFO
thread preempts every normal task on the CPU it wakes on. Only the calling thread is switched (on
Linux a policy is per thread); threads it starts afterwards inherit it, which is what the emulator
wants (its servers run in threads) and what the runtime does not need (it starts none for the scan).

Why this is safe, and what it does not do (docs/runtime.md, "Real-time scheduling"):
- the real-time scan sleeps every scan (to its next grid point; after an overrun, to the next one
  still ahead) and a virtual-time run, which never sleeps, refuses the option;
- the kernel's real-time throttling (sched_rt_runtime_us, 0.95 s of every 1 s by default) leaves
  normal tasks a share even if a SCHED_FIFO thread spun;
- no CPU affinity is set: a SCHED_FIFO thread preempts normal work on whichever CPU it wakes on, and
  pinning would only narrow its choice (use `taskset` to isolate a CPU deliberately);
- the run returns to its former policy when it reaches its end state, before the reports are drawn.
"""

from __future__ import annotations

import os
import sys

try:
    import resource
except ImportError:  # pragma: no cover - not POSIX: the limit is unknown
    resource = None

FINAL_STATES = ("completed", "aborted", "faulted")


class FifoRefused(Exception):
    """The system would not give the thread SCHED_FIFO; the message is one line for the user."""


def _rtprio_limit() -> str:
    if resource is None:
        return "unknown"
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
        return "unlimited" if soft == resource.RLIM_INFINITY else str(soft)
    except (AttributeError, OSError, ValueError):
        return "unknown"


def enter(priority: int):
    """Switch the calling thread to SCHED_FIFO at `priority`; return its former (policy, param), for
    `leave`. Raises FifoRefused, changing nothing, when the system refuses."""
    if not (sys.platform.startswith("linux") and hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_FIFO")):
        raise FifoRefused(f"SCHED_FIFO is not available on this system ({sys.platform}; Linux only)")
    lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not lo <= priority <= hi:
        raise FifoRefused(f"SCHED_FIFO priority {priority} is outside this system's {lo}…{hi}")
    before = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise FifoRefused(
            f"the system refused SCHED_FIFO priority {priority} (operation not permitted: it needs root, "
            f"CAP_SYS_NICE or an RLIMIT_RTPRIO (`ulimit -r`) of at least {priority}, which is "
            f"{_rtprio_limit()} here; in a container, also real-time runtime for its cgroup)") from None
    except OSError as e:
        raise FifoRefused(f"the system refused SCHED_FIFO priority {priority} ({e.strerror or e})") from None
    return before


def leave(before) -> None:
    """Back to the policy `enter` found (best effort: a thread may always lower its own policy)."""
    if before is None:
        return
    policy, param = before
    try:
        os.sched_setscheduler(0, policy, param)
    except OSError:
        pass


class Fifo:
    """SCHED_FIFO at `priority` for the calling thread from construction (FifoRefused if the system
    refuses; nothing at all when `priority` is None) until `close()` or the end of a `with` block.

    It is also an observer of the run (engine/core/run/executor.py `Observer`): it returns to the former
    policy as soon as the run reaches its end state, so that the reports are not drawn under
    SCHED_FIFO (the safe state and the last reads of the IMU are still real-time scans)."""

    def __init__(self, priority: int | None):
        self.priority = priority
        self.before = enter(priority) if priority is not None else None

    def state(self, old: str, new: str, reason: str) -> None:
        if new in FINAL_STATES:
            self.close()

    def close(self) -> None:
        before, self.before = self.before, None
        leave(before)

    def __enter__(self) -> "Fifo":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
