"""Pose targets solved on a station's chain: each parameter given as an ir.PoseTarget becomes the angle
(rad) of its frame at which its move gives its target, the root `tiltlab region --target` prints
(gimbal.angle_for_increment, as engine/model/region.py's target_angles) nearest its `near`. The check
and the run both start from these values, so the dry run's pose is the run's."""

from __future__ import annotations

import math

from tiltlab.engine.base.frozen import record
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import DiagnosticError, error
from tiltlab.engine.lang.signals import FRAMES
from tiltlab.engine.model import gimbal


@record
class SolvedPose:
    name: str
    target: ir.PoseTarget
    angle_rad: float
    move_rad: dict  # frame -> the move's angle, its parameters looked up

    def to_json(self) -> dict:
        t = self.target
        return {"name": self.name, "frame": t.frame, "axis": t.axis, "target_g": t.target_g,
                "move_deg": {f: math.degrees(v) for f, v in self.move_rad.items()},
                "angle_rad": self.angle_rad, "angle_deg": math.degrees(self.angle_rad)}

    def text(self) -> str:
        """`pose $y5: middle 90.976557° (1.587840463127 rad) gives y +5 µg with inner +60″, middle +60″`."""
        t = self.target
        move = ", ".join(f"{f} {math.degrees(v) * 3600:+.4g}″" for f, v in self.move_rad.items())
        return (f"pose ${self.name}: {t.frame} {math.degrees(self.angle_rad):.6f}° ({self.angle_rad:.12f} rad) "
                f"gives {t.axis} {_g_text(t.target_g)} with {move}")


def _wrap(angle: float) -> float:
    """An angle in [-π, π), as `tiltlab region` gives its angles."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _g_text(v: float) -> str:
    return f"{v * 1e6:+.4g} µg" if abs(v) < 1e-3 else f"{v * 1e3:+.4g} mg"


def solve_params(params: dict, geom) -> tuple[dict, list[SolvedPose]]:
    """(params with every pose target replaced by its angle as a Quantity, the solved poses);
    DiagnosticError E126 at a target no angle reaches or whose move names no angle parameter."""
    out, solved, errors = dict(params), [], []
    for name, value in params.items():
        if not isinstance(value, ir.PoseTarget):
            continue
        try:
            s = _solve(name, value, params, geom)
        except DiagnosticError as e:
            errors.extend(e.diagnostics)
            continue
        out[name] = u.Quantity(s.angle_rad, u.ANGLE, "rad")
        solved.append(s)
    if errors:
        raise DiagnosticError(errors)
    return out, solved


def _solve(name: str, t: ir.PoseTarget, params: dict, geom) -> SolvedPose:
    move = {}
    for frame, v in t.move:
        if isinstance(v, str):
            p = params.get(v[1:])
            if not (isinstance(p, u.Quantity) and p.dim == u.ANGLE):
                raise error(t.loc, "E126", f"params.{name}: move {frame} by {v}: {v} is not an angle parameter",
                            "name a parameter such as `step: 2 arcsec`, or write the angle")
            v = p.value
        move[frame] = float(v)
    at = dict(t.at_rad)
    pose = [at.get(f, 0.0) for f in FRAMES]
    # (region.py is not imported: a check that solves nothing would load it for nothing, test_import_floor.py)
    roots = [_wrap(float(r)) for r in gimbal.angle_for_increment(geom, pose, [move.get(f, 0.0) for f in FRAMES],
                                                                 t.axis, t.target_g, t.frame)]
    if not roots:
        raise error(t.loc, "E126", f"params.{name}: no {t.frame} angle gives {t.axis} {_g_text(t.target_g)} "
                    f"with this move on this station", "a smaller target or a larger move; `tiltlab region` maps "
                    "what the move gives")
    best = min(roots, key=lambda r: abs(_wrap(r - t.near_rad)))
    return SolvedPose(name, t, float(best), move)


__all__ = ["solve_params", "SolvedPose"]
