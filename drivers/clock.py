"""Clocks for the scan loop: virtual time for simulated stations, monotonic wall time for hardware.

Both implement `tiltlab.engine.core.devices.Clock`. The simulators never read the wall clock; they
integrate their physics up to `clock.now()` whenever they are asked, so a virtual clock that jumps
ahead by a scan period per scan makes an hour of procedure run in seconds.
"""

from __future__ import annotations

import time


class VirtualClock:
    """Time that only moves when the owner says so (`advance`, `sleep_until`)."""

    virtual = True

    def __init__(self, t0: float = 0.0):
        self._t = float(t0)

    def now(self) -> float:
        return self._t

    def advance(self, dt: float) -> float:
        if dt < 0:
            raise ValueError(f"a clock does not run backwards (advance by {dt} s)")
        self._t += dt
        return self._t

    def sleep_until(self, t: float) -> None:
        # Sleeping on a virtual clock is the same as advancing it; a time in the past is a no-op,
        # as time.sleep of a negative remainder would be on a real clock.
        if t > self._t:
            self._t = float(t)

    def __repr__(self) -> str:
        return f"VirtualClock(t={self._t:.6f})"


class RealClock:
    """Seconds on the monotonic clock since the clock was created (immune to wall-clock steps)."""

    virtual = False

    def __init__(self) -> None:
        self._origin = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._origin

    def sleep_until(self, t: float) -> None:
        remaining = t - self.now()
        if remaining > 0:
            time.sleep(remaining)

    def __repr__(self) -> str:
        return f"RealClock(t={self.now():.6f})"
