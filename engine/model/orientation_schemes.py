"""Orientation schemes of a calibration: from `calibrate: tumble 24` to the table poses to visit.

A position is asked for either as the body direction that points up (`+x up`, `-z up`, the edge
`+x+y up` of the shipped schemes) or as frame angles (`middle to 90 deg, inner to 45 deg`, frames
not named at 0). A direction is turned into a pose on the station's own chain and mounting
(`solve_up`), so a scheme is written once and runs on any station. "Up" is away from the Earth:
with the IMU's +x up a triad with `output: specific-force` reads +1 g on x, one with
`output: gravity-vector` −1 g.

The shipped schemes (docs/calibration.md):

- `tumble 6`: each axis up and down (the Ferraris six positions);
- `tumble 12`: the twelve cube edges: two axes at 45° from the vertical, each sign;
- `tumble 24`: three 8-point circles, 45° apart, about the body x, y and z axes (each axis up and
  down twice, and the twelve edges);
- `dividing FRAME N`: N equally spaced angles of one frame over a full turn from where it stands,
  the other frames held (a dividing head).

Pure functions of numpy arrays and the station's geometry (engine/model/gimbal.py).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from tiltlab.engine.lang.calibrate_block import TUMBLES  # `tumble N`, built here
from tiltlab.engine.model.gimbal import AXES, FRAMES, Geometry, dcm, reading

UP_TOL = 1e-9  # |up(pose) − asked| accepted as the asked direction
_GRID = np.radians(np.arange(-135.0, 181.0, 45.0))  # first try multiples of 45°: exact, short, readable


@dataclass(frozen=True)
class Position:
    label: str
    pose: np.ndarray  # (outer, middle, inner), rad
    up: np.ndarray | None = None  # the body direction asked to point up, when given so


def direction_label(up) -> str:
    """`+x up`, `-z up`, `+x-y up` (an edge: the named axes equally inclined)."""
    parts = []
    for i, v in enumerate(np.asarray(up, dtype=float)):
        if abs(v) > 1e-9:
            parts.append(("+" if v > 0 else "-") + AXES[i])
    return "".join(parts) + " up"


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _circle(axis: int, points: int = 8) -> list[np.ndarray]:
    """Directions 360/points apart in the plane normal to body `axis`, starting at the next axis."""
    j, k = (axis + 1) % 3, (axis + 2) % 3
    out = []
    for n in range(points):
        t = 2.0 * math.pi * n / points
        v = np.zeros(3)
        v[j], v[k] = math.cos(t), math.sin(t)
        v[np.abs(v) < 1e-15] = 0.0
        out.append(_unit(v))
    return out


def tumble_directions(count: int) -> list[np.ndarray]:
    """The up directions of `tumble 6|12|24`, in visiting order (neighbours 45° or 90° apart)."""
    if count == 6:
        return [s * np.eye(3)[i] for i in range(3) for s in (1.0, -1.0)]
    if count == 12:
        out = []
        for i, j in ((0, 1), (1, 2), (2, 0)):
            for si, sj in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
                v = np.zeros(3)
                v[i], v[j] = si, sj
                out.append(_unit(v))
        return out
    if count == 24:
        return [d for axis in range(3) for d in _circle(axis, 8)]
    raise ValueError(f"tumble {count}: the shipped tumbles are {', '.join(map(str, TUMBLES))}")


def up_vector(geom: Geometry, pose) -> np.ndarray:
    """The body direction pointing up (away from the Earth) at each pose: C_n^b · ẑ, shape (..., 3)."""
    return dcm(geom, pose) @ np.array([0.0, 0.0, 1.0])


def _fits(angle: float, travel, near: float) -> float | None:
    """The angle, or an equivalent whole turns away, inside `travel` (None = continuous) and nearest to
    `near`: the table turns a frame literally from where it stands, so 180° after −135° is commanded as
    −180° (45° of travel), not as 180° (315°). A continuous frame stays within one turn of zero, so that
    a scheme never winds it up further."""
    best = None
    for k in range(-2, 3):
        a = angle + 2 * math.pi * k
        if travel is None and abs(a) >= 2 * math.pi - 1e-12:
            continue
        if travel is not None and not travel[0] - 1e-12 <= a <= travel[1] + 1e-12:
            continue
        d, d_best = abs(a - near), (abs(best - near) if best is not None else math.inf)
        if d < d_best - 1e-12 or (d <= d_best + 1e-12 and abs(a) < abs(best)):  # ties: the smaller angle
            best = a
    return best


def solve_up(geom: Geometry, up, travels=(None, None, None), near=None) -> np.ndarray | None:
    """A pose at which body direction `up` points up, inside each frame's travel; None if there is none.

    Multiples of 45° are tried first (the shipped schemes need no others on an axis-aligned chain);
    among those that fit, the one nearest to `near` (the previous position; default the zero pose)
    wins (the frames turn literally, so "nearest" counts whole turns), ties going to the smaller angles.
    Otherwise a least-squares solve from the best grid point.
    """
    target = _unit(up)
    near = np.zeros(3) if near is None else np.asarray(near, dtype=float)
    grid = np.array(list(itertools.product(_GRID, _GRID, _GRID)))
    err = np.linalg.norm(up_vector(geom, grid) - target, axis=1)
    best, best_cost = None, math.inf
    for idx in np.flatnonzero(err < UP_TOL):
        pose = []
        for k in range(3):
            a = _fits(float(grid[idx, k]), travels[k], float(near[k]))
            if a is None:
                break
            pose.append(a)
        else:
            p = np.array(pose)
            cost = float(np.abs(p - near).sum()) + 1e-3 * float(np.abs(p).sum())
            if cost < best_cost - 1e-12:
                best, best_cost = p, cost
    if best is not None:
        return best
    from scipy.optimize import least_squares  # start-up: only off the 45° grid

    for idx in np.argsort(err)[:8]:
        start = grid[idx]
        sol = least_squares(lambda p: up_vector(geom, p) - target, start, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if np.linalg.norm(up_vector(geom, sol.x) - target) < UP_TOL:
            pose = [_fits(float(a), travels[k], float(near[k])) for k, a in enumerate(sol.x)]
            if all(a is not None for a in pose):
                return np.array(pose)
    return None


def dividing(frame: int, count: int, start) -> list[Position]:
    """N positions of one frame, 360°/N apart from its angle in `start`, the other frames held."""
    out = []
    for n in range(count):
        p = np.array(start, dtype=float)
        p[frame] = start[frame] + 2.0 * math.pi * n / count
        out.append(Position(f"{FRAMES[frame]} {math.degrees(p[frame]):g}°", p))
    return out


def pose_label(pose) -> str:
    return ", ".join(f"{f} {math.degrees(a):g}°" for f, a in zip(FRAMES, pose))


def inputs(geom: Geometry, positions) -> np.ndarray:
    """The model's input a (n, 3) at each position: what a perfect triad reads there, g."""
    if not positions:
        return np.zeros((0, 3))
    return reading(geom, np.array([p.pose for p in positions]))
