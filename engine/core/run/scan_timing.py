"""Real-time scan timing: the scheduler's wake-up lateness, apart from the scan's own work.

A real-time scan sleeps until its grid point (t_first + k · period), wakes, latches its inputs (the
drivers' round trips), runs its logic and writes its outputs, then sleeps again. Timing each scan
from one wake-up to the next mixes two things: how late the operating system woke the process
(what SCHED_FIFO and a quiet machine improve) and how long the drivers took to answer (what the
controller and the link decide). `ScanTiming` keeps them apart:

- wake-up lateness: the time the sleep returned minus the time the scan was due (the scheduler's
  jitter; measured only where the loop slept: a scan whose grid point had already passed when the
  previous scan's work ended was not late because of the scheduler, and is counted as `behind`);
- work: from a wake-up to the next sleep (latch, interlocks, logic, outputs: the round trips);
- period: from one wake-up to the next (what a sample-time user sees).

The figures are kept in fixed histograms (1 µs bins up to 50 ms, 100 µs bins up to 1 s, one bin
beyond; the maximum exact), so memory stays flat however long the run (about 0.5 MB each): a
percentile is the upper edge of its bin, exact to 1 µs below 50 ms. The journal's `run_end`
carries `summary()` as `scan_timing` (docs/run-folder.md).
"""

from __future__ import annotations

import math
import os
from itertools import accumulate

FINE_US, COARSE_US, TOP_US = 50_000, 100, 1_000_000
_BINS = FINE_US + (TOP_US - FINE_US) // COARSE_US + 1  # the last one holds everything from 1 s up


class Histogram:
    """Durations (s) counted in the fixed bins above; `quantile` by nearest rank, in seconds."""

    __slots__ = ("counts", "n", "max")

    def __init__(self) -> None:
        self.counts = [0] * _BINS
        self.n = 0
        self.max = 0.0

    def add(self, seconds: float) -> None:
        us = seconds * 1e6
        if us < FINE_US:
            i = int(us) if us > 0 else 0
        elif us < TOP_US:
            i = FINE_US + int((us - FINE_US) // COARSE_US)
        else:
            i = _BINS - 1
        self.counts[i] += 1
        self.n += 1
        if seconds > self.max:
            self.max = seconds

    def quantile(self, q: float) -> float:
        """The upper edge of the bin that holds the ceil(q·n)-th smallest value, never above the
        maximum (NaN when empty)."""
        if not self.n:
            return math.nan
        rank = max(1, math.ceil(q * self.n))
        for i, c in enumerate(accumulate(self.counts)):
            if c >= rank:
                break
        if i == _BINS - 1:  # beyond 1 s: the bin has no upper edge but the maximum
            return self.max
        upper = (i + 1 if i < FINE_US else FINE_US + (i - FINE_US + 1) * COARSE_US) / 1e6
        return min(upper, self.max)

    def summary_ms(self) -> dict[str, float] | None:
        if not self.n:
            return None
        return {"p50": _ms(self.quantile(0.50)), "p99": _ms(self.quantile(0.99)), "max": _ms(self.max)}


def _ms(seconds: float) -> float:
    return round(seconds * 1e3, 3)  # µs resolution: the bins' own


def scheduling_policy() -> str:
    """The calling thread's scheduling policy as `SCHED_FIFO 10` or `SCHED_OTHER` (`unknown` where
    the system cannot say)."""
    try:
        policy = os.sched_getscheduler(0)
        prio = os.sched_getparam(0).sched_priority
    except (AttributeError, OSError):
        return "unknown"
    names = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
             if hasattr(os, n)}
    name = names.get(policy, f"policy {policy}")
    return f"{name} {prio}" if policy in (getattr(os, "SCHED_FIFO", None), getattr(os, "SCHED_RR", None)) else name


class ScanTiming:
    """Times a real-time loop's sleeps: call `sleep_until(t)` where the loop would call
    `clock.sleep_until(t)` (t in the clock's own time)."""

    def __init__(self, clock) -> None:
        self.clock = clock
        self.late = Histogram()
        self.work = Histogram()
        self.period = Histogram()
        self.behind = 0  # grid points already due when the work before them ended: no sleep
        self.policy = scheduling_policy()  # now, in the scan's thread: the run may drop it at its end
        self._woke: float | None = None

    def sleep_until(self, t: float) -> None:
        clock = self.clock
        start = clock.now()
        if self._woke is not None:
            self.work.add(start - self._woke)
        if start >= t:
            self.behind += 1
            woke = start
        else:
            clock.sleep_until(t)
            woke = clock.now()
            self.late.add(woke - t)
        if self._woke is not None:
            self.period.add(woke - self._woke)
        self._woke = woke

    def summary(self, overruns: int) -> dict:
        """What the journal's `run_end` records as `scan_timing` (times in ms)."""
        return {"policy": self.policy, "wakeups": self.late.n, "behind": self.behind, "overruns": int(overruns),
                "wake_late_ms": self.late.summary_ms(), "work_ms": self.work.summary_ms(),
                "period_ms": self.period.summary_ms()}


def summary_text(timing: dict) -> str:
    """One line for the run's summary, from `ScanTiming.summary()`:
    `wake-up late p50 0.061 / p99 0.412 / max 1.207 ms; work p50 … ms (SCHED_FIFO 10)`."""
    parts = []
    for label, key in (("wake-up late", "wake_late_ms"), ("work", "work_ms")):
        s = timing.get(key)
        if s:
            parts.append(f"{label} p50 {s['p50']:.3f} / p99 {s['p99']:.3f} / max {s['max']:.3f} ms")
    return "; ".join(parts or ["no scans timed"]) + f" ({timing.get('policy', 'unknown')})"
