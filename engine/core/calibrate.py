"""What a `calibrate:` statement means, for both back ends of engine/core/interpreter.py.

The sequence, written once: the IMU must run; the dwell and settle default as a measure's do; the
positions are expanded on the station (engine/model/calibration_positions.py) from the commanded pose; the back end is
told the plan (`calibration`: the checker judges identifiability and predicts σ there, the runtime
journals the start); then for each position an absolute move of the frames that change, the settle,
and the back end's `calibration_window` (the checker's clock advances by the dwell; the runtime
samples it and journals the position).
"""

from __future__ import annotations

from dataclasses import dataclass

from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.model.calibration_positions import plan
from tiltlab.engine.model.orientation_schemes import Position


@dataclass(frozen=True)
class CalibrationSpec:
    stmt: ir.Calibrate
    positions: tuple[Position, ...]
    dwell: float  # s
    settle: float  # s


def calibrate(it, s: ir.Calibrate):
    """The statement on interpreter `it` (engine/core/interpreter.py; a generator, as every statement)."""
    it.need_imu(s, "calibrate")
    dwell, settle = it.dwell_and_settle(s)
    be = it.be

    def angle(node):
        value, live = it.quantity(node, u.ANGLE, "position angle")
        if live and be.symbolic:  # the checker's stand-in value, as for a move target (W453)
            be.add(node.loc, "warning", "W453", "a calibration angle depends on a live signal; the check assumes "
                   f"the stand-in value {value * 180 / 3.141592653589793:g} deg")
        return value

    positions = tuple(plan(s, it.poses_station, it.pose, angle))
    spec = CalibrationSpec(s, positions, dwell, settle)
    be.loop(s, len(positions), ())
    yield from be.calibration(spec)
    for k, p in enumerate(positions):
        yield from it.move_to(p.pose, s.loc, "calibration move")
        yield from be.settle(settle)
        yield from be.calibration_window(spec, k)


def scheme_text(s: ir.Calibrate) -> str:
    """A calibration's scheme as the check's table and the journal name it."""
    if s.scheme == "tumble":
        return f"tumble {s.count}"
    if s.scheme == "dividing":
        return f"dividing {s.frame} {s.count}"
    return f"positions ({len(s.positions)})"
