"""The dead band's history: what a measure's step really tests, and the excursion that re-centres it.

An accelerometer with a resolution r behaves like a play (backlash) of width r on its input
(docs/stations.md, "Simulated drivers"): its output follows the input only once the input has left a
band of ±r/2 around it. A slew (a frame turning faster than the sensor's breakaway rate) breaks the
stiction and re-centres the play. So what a step Δ changes at the output depends on the input's path
since the last slew:

| history | the play before the step | output change | the 50 % criterion falls at |
|---|---|---|---|
| `first-step` | centred (nothing moved since the slew) | max(0, \\|Δ\\| − r/2) | Δ = r (what IEEE 1293 means) |
| `continuation` | taken up in the step's direction | \\|Δ\\| | never: a step below r passes |
| `reversal` | taken up against the step | max(0, \\|Δ\\| − r) | Δ = 2 r |

`PlayHistory` tracks, per output axis, the play's offset (output − input, in [−r/2, +r/2]) on the
exact model increments of every move that is not a slew, and classifies a step by it. The checker
and the runtime both feed it, so the dry run and the journal say the same thing.

`excursion` is the `approach` option's move: a turn of each stepped frame by E in the step's direction
and back, at the frame's max rate, with E = max(4·b²/a, 10·|step|) for the breakaway rate b and the
frame's acceleration a (a triangular profile of length 4b²/a peaks at 2b), so that it is a slew with
margin and its input change dwarfs the play. On a sensor whose play is not reset by a slew the
return leg makes the step a reversal, which errs towards "not resolved", never towards "resolved".
"""

from __future__ import annotations

import functools
import math
from dataclasses import field

import numpy as np

from tiltlab.engine.base.frozen import record
from tiltlab.engine.lang import units as u

DEFAULT_BREAKAWAY = math.radians(1.0)  # rad/s: the simulator's default imu.sim.breakaway_rate
KINDS = ("first-step", "continuation", "reversal")


def breakaway_rate(station) -> float:
    """The rate (rad/s) above which the table's motion re-centres the play: `imu.sim.breakaway_rate`
    when the station gives one, else the simulator's default (1 deg/s)."""
    sim = station.imu.data.get("sim") if hasattr(station.imu, "data") else None
    value = sim.get("breakaway_rate") if isinstance(sim, dict) else None
    if value is None:
        return DEFAULT_BREAKAWAY
    try:
        return _parsed_rate(value)  # asked for at every move and measure of a check: parsed once per text
    except TypeError:  # a list or a mapping (unhashable): not a rate
        return DEFAULT_BREAKAWAY


@functools.lru_cache(maxsize=64)
def _parsed_rate(value) -> float:
    try:
        return u.parse_quantity(value, u.ANGULAR_RATE).value
    except (u.UnitError, TypeError, ValueError):
        return DEFAULT_BREAKAWAY


def peak_rate(gimbal, distance: float, rate: float | None = None) -> float:
    """Peak angular rate (rad/s) of a rest-to-rest move (trapezoid or triangle, as Gimbal.move_time)."""
    v_max = min(rate, gimbal.max_rate) if rate else gimbal.max_rate
    return min(v_max, math.sqrt(abs(distance) * gimbal.max_accel))


def is_slew(station, delta, rate: float | None = None) -> bool:
    """True when some frame of the move turns faster than the breakaway rate."""
    b = breakaway_rate(station)
    return any(d and peak_rate(g, d, rate) > b for g, d in zip(station.gimbals, delta))


def excursion(station, delta, size: float | None = None, pose=None) -> list[float]:
    """Per frame (rad, signed like the step): the approach excursion for a measure's step `delta`;
    `size` overrides the station's; against the step where the frame's travel ends on its side."""
    b = breakaway_rate(station)
    out = []
    for k, (g, d) in enumerate(zip(station.gimbals, delta)):
        if not d:
            out.append(0.0)
            continue
        e = math.copysign(size if size is not None else max(4.0 * b * b / g.max_accel, 10.0 * abs(d)), d)
        if pose is not None and g.travel is not None and not (g.travel[0] <= pose[k] + e + d <= g.travel[1]):
            e = -e
        out.append(e)
    return out


def back_time(station, delta, sizes) -> float:
    """The before-after-back design's return: from the after pose out by the excursion and back to the
    start pose, at the frames' limits (s), settling not included."""
    return max((g.move_time(e) + g.move_time(e + d) for g, e, d in zip(station.gimbals, sizes, delta) if e),
               default=0.0)


@record
class PlayHistory:
    """The play's offset per axis (g) and what moved since the last slew."""

    half: float  # r/2 (g); a station without a resolution uses half its bound
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    moved: bool = False  # any non-slew motion since the last slew

    def slew(self) -> None:
        self.offset = np.zeros(3)
        self.moved = False

    def move(self, increment) -> None:
        """A move that is not a slew changes the input by `increment` (g, per axis)."""
        inc = np.asarray(increment, dtype=float)
        self.offset = np.clip(self.offset - inc, -self.half, self.half)
        self.moved = self.moved or bool(np.any(inc != 0))

    def kind(self, axis: int, increment: float) -> str:
        """first-step | continuation | reversal of a step of `increment` on one axis, before it is made."""
        if increment == 0 or self.half <= 0:
            return "first-step"
        u = math.copysign(1.0, increment) * float(self.offset[axis]) / self.half
        if u <= -0.5:
            return "continuation"
        if u >= 0.5:
            return "reversal"
        return "first-step"
