"""SFC primitives of the scan engine: TON timers and the transitions a step waits on.

A running statement (engine/core/run/executor.py) is a generator that yields one of the transitions below each
time it has to wait; the scan loop tests the transition on every scan's process image and resumes the
generator on the first scan where it fires. Nothing here sleeps or reads a clock of its own: time is
the image's `t`, latched at the start of the scan, so a step means the same in virtual and real time.

The transitions are small mutable objects with `__slots__`, made once per wait (not per scan), and
`fire()` does a comparison or two: at 10 ms scans an hour of procedure is 360 000 scans.
"""

from __future__ import annotations

import math


class Ton:
    """IEC 61131-3 on-delay timer: Q turns true once IN has been true for PT without interruption.

    `update(IN, t)` is called once per scan with the scan's time. A false IN resets the elapsed time,
    so `settle 5 s` (TON on in-position) restarts when the table leaves its window during settling.
    """

    __slots__ = ("pt", "start", "q")

    def __init__(self, pt: float):
        if not pt >= 0.0:
            raise ValueError(f"a timer's preset must be >= 0 s, got {pt!r}")
        self.pt = pt
        self.start: float | None = None
        self.q = False

    def update(self, in_: bool, t: float) -> bool:
        if not in_:
            self.start = None
            self.q = False
            return False
        if self.start is None:
            self.start = t
        # The tolerance absorbs the float error of t0 + k*period grids (a 5 s timer on a 10 ms scan
        # fires on the 500th scan, not the 501st).
        self.q = t - self.start >= self.pt - 1e-9
        return self.q

    def elapsed(self, t: float) -> float:
        return 0.0 if self.start is None else min(self.pt, t - self.start)

    def reset(self) -> None:
        self.start = None
        self.q = False


class Transition:
    """What a waiting step waits for. `fire(img)` is tested once per scan; `timed_out` says why it fired."""

    __slots__ = ("deadline", "timed_out", "what")

    def __init__(self, timeout_at: float = math.inf, what: str = ""):
        self.deadline = timeout_at
        self.timed_out = False
        self.what = what

    def fire(self, img) -> bool:  # pragma: no cover - overridden
        raise NotImplementedError

    def _timeout(self, img) -> bool:
        if img.t >= self.deadline - 1e-9:
            self.timed_out = True
            return True
        return False


class At(Transition):
    """Fires on the first scan at or after time `t_end` (a TON with IN constantly true)."""

    __slots__ = ("t_end",)

    def __init__(self, t_end: float, what: str = "time"):
        super().__init__(math.inf, what)
        self.t_end = t_end - 1e-9

    def fire(self, img) -> bool:
        return img.t >= self.t_end


class Until(Transition):
    """Fires when `cond(img)` is true, or at the timeout (then `timed_out`)."""

    __slots__ = ("cond",)

    def __init__(self, cond, timeout_at: float = math.inf, what: str = "condition"):
        super().__init__(timeout_at, what)
        self.cond = cond

    def fire(self, img) -> bool:
        if self.cond(img):
            return True
        return self._timeout(img)


class Held(Transition):
    """Fires when `cond(img)` has held for `pt` seconds without interruption (TON on the condition)."""

    __slots__ = ("cond", "ton")

    def __init__(self, cond, pt: float, timeout_at: float = math.inf, what: str = "held"):
        super().__init__(timeout_at, what)
        self.cond = cond
        self.ton = Ton(pt)

    def fire(self, img) -> bool:
        if self.ton.update(self.cond(img), img.t):
            return True
        return self._timeout(img)


class NextScan(Transition):
    """Fires on the next scan: a statement that only wrote outputs lets them go out first."""

    __slots__ = ()

    def fire(self, img) -> bool:
        return True
