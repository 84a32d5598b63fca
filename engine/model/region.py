"""Effective-angle ranges: where a small move keeps every observed axis's increment within a bound.

The paper's constraint (eq. (13)) is |Δf_a| <= bound for each observed axis a. This module solves it
on the exact increment (gimbal.increment), never on the linearised one: over a full turn of one frame
(the others held) the feasible set is a union of intervals whose endpoints are the zeros of
Δf_a − bound and Δf_a + bound, found with gimbal.periodic_roots to 1e-12 rad. The paper's closed forms
(|cos(α+β)|, |cos α|, |sin(α+β)| <= bound/(g·Δθ)) are what the tests check this against.

Intervals are (lo, hi) in radians with both ends in [-π, π). An interval with lo > hi crosses the ±π
seam: it is [lo, π) ∪ [-π, hi]. The whole turn is (-π, π). Intervals are sorted by lo and merged, so
no two touch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.table_errors.budget import budget
from tiltlab.engine.model.gimbal import Geometry

TWO_PI = 2.0 * math.pi
FULL_TURN = (-math.pi, math.pi)


def wrap(angle):
    """An angle (or array) in [-π, π)."""
    return (np.asarray(angle, dtype=float) + math.pi) % TWO_PI - math.pi


def _axes(axes) -> list[int]:
    if isinstance(axes, str):
        axes = [a for a in axes.replace(",", " ").split()] if (" " in axes or "," in axes) else list(axes)
    elif isinstance(axes, int):
        axes = [axes]
    out = sorted({model.axis_index(a) for a in axes})
    if not out:
        raise ValueError("no axes given")
    return out


def effective_intervals(geom: Geometry, pose, move, axes, bound_g: float, frame) -> list[tuple[float, float]]:
    """The intervals of `frame` (others as in `pose`) where every |Δf_a| <= bound_g, a in `axes`.

    `pose` and `move` are (outer, middle, inner) in rad or {frame: rad}; `axes` "x"/"y"/"z" or a list;
    `bound_g` in g. Solved on the exact increment over the full turn; endpoints satisfy
    |Δf_a| = bound_g for some observed a, to 1e-12 rad. See the module docstring for the seam.
    """
    if not bound_g > 0:
        raise ValueError("the bound must be positive")
    k = model.frame_index(frame)
    ax = _axes(axes)
    p, mv = model.as_pose(pose), model.as_move(move)
    f = model.sweep(geom, p, mv, k)
    bound = float(bound_g)

    def h(t):
        inc = f(t)[:, ax]
        return np.concatenate([inc - bound, inc + bound], axis=1)

    columns = model.periodic_roots(h, -math.pi, model.constant_tolerance(geom, mv))
    edges = np.sort(np.concatenate(columns)) if columns else np.empty(0)
    if edges.size > 1:
        keep = np.concatenate([[True], np.diff(edges) > 1e-11])
        edges = edges[keep]

    def feasible(t):
        return np.all(np.abs(f(np.atleast_1d(t))[:, ax]) <= bound, axis=1)

    return assemble(edges, feasible)


def confident_intervals(geom: Geometry, pose, move, axes, bound_g: float, frame,
                        k: float = 3.0) -> list[tuple[float, float]]:
    """`effective_intervals` with the table's declared errors (geom.errors): where every
    |Δf_a| + k·u_a <= bound_g, u_a the expected increment's standard uncertainty at that angle
    (engine/model/table_errors/budget.py), so that the increment stays under the bound with the confidence of k
    (one-sided). Without declared errors it is `effective_intervals` itself."""
    if geom.errors is None or not geom.errors.declared:
        return effective_intervals(geom, pose, move, axes, bound_g, frame)
    if not bound_g > 0:
        raise ValueError("the bound must be positive")
    kf = model.frame_index(frame)
    ax = _axes(axes)
    p, mv = model.as_pose(pose), model.as_move(move)
    bound = float(bound_g)

    def worst(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        poses = np.empty(t.shape + (3,))
        poses[...] = p
        poses[..., kf] = t
        b = budget(geom, poses, np.broadcast_to(mv, poses.shape))
        return np.abs(b.expected_g[:, ax]) + k * b.combined_g[:, ax]

    def h(t):
        return worst(t) - bound

    columns = model.periodic_roots(h, -math.pi, model.constant_tolerance(geom, mv))
    edges = np.sort(np.concatenate(columns)) if columns else np.empty(0)
    if edges.size > 1:
        edges = edges[np.concatenate([[True], np.diff(edges) > 1e-11])]
    return assemble(edges, lambda t: np.all(worst(t) <= bound, axis=1))


def assemble(edges: np.ndarray, feasible) -> list[tuple[float, float]]:
    """Merged intervals from sorted candidate edges in [-π, π) and a vectorised test of inner points.

    Between consecutive edges the status cannot change, so each arc is tested at its middle (the last
    arc runs across the seam back to the first edge); runs of feasible arcs become one interval.
    """
    if edges.size == 0:
        return [FULL_TURN] if feasible(np.array([0.0]))[0] else []
    nxt = np.append(edges[1:], edges[0] + TWO_PI)
    ok = np.asarray(feasible(wrap(0.5 * (edges + nxt))), dtype=bool)
    if ok.all():
        return [FULL_TURN]
    arcs: list[list] = []
    n = edges.size
    start = int(np.argmin(ok))  # begin on an infeasible arc so that every run of feasible arcs is whole
    for step in range(1, n + 1):
        j = (start + step) % n
        if ok[j]:
            if arcs and arcs[-1][2] == (j - 1) % n:
                arcs[-1][1] = nxt[j]
                arcs[-1][2] = j
            else:
                arcs.append([edges[j], nxt[j], j])
    return sorted((float(wrap(lo)), float(wrap(hi))) for lo, hi, _ in arcs)


def contains(intervals: list[tuple[float, float]], angle, tol: float = 0.0):
    """Whether `angle` (rad, any turn; scalar or array) lies in one of the intervals (seam-aware)."""
    a = wrap(angle)
    inside = np.zeros(np.shape(a), dtype=bool)
    for lo, hi in intervals:
        if (lo, hi) == FULL_TURN:
            return np.ones(np.shape(a), dtype=bool) if np.ndim(a) else True
        width = (hi - lo) % TWO_PI
        inside |= ((a - lo + tol) % TWO_PI) <= width + 2 * tol
    return inside if np.ndim(a) else bool(inside)


def clip_to_travel(intervals: list[tuple[float, float]], travel: tuple[float, float] | None) -> list[tuple[float, float]]:
    """The part of `intervals` a frame with travel limits [lo, hi] (rad, any turn) can reach."""
    if travel is None or travel[1] - travel[0] >= TWO_PI:
        return list(intervals)
    lo, hi = travel

    def reachable(t):
        t = np.asarray(t, dtype=float)
        return ((t - lo) % TWO_PI) <= (hi - lo)

    edges = [e for iv in intervals if iv != FULL_TURN for e in iv] + [float(wrap(lo)), float(wrap(hi))]
    return assemble(np.unique(np.asarray(edges, dtype=float)),
                    lambda t: np.asarray(contains(intervals, t), dtype=bool) & reachable(t))


def width(interval: tuple[float, float]) -> float:
    lo, hi = interval
    if (lo, hi) == FULL_TURN:
        return TWO_PI
    return (hi - lo) % TWO_PI


@dataclass(frozen=True)
class RegionMap:
    """Increments and feasibility on an n×n grid over two frames (others as in the pose).

    `first`/`second` are the frame names, `a`/`b` their angles (n,) in [-π, π); `increments` is
    (n, n, 3) in g with [i, j] at a[i], b[j]; `within` (n, n, 3) says |Δf| <= bound per axis x, y, z;
    `ok` (n, n) is the conjunction over the observed `axes`.
    """

    first: str
    second: str
    a: np.ndarray
    b: np.ndarray
    increments: np.ndarray
    within: np.ndarray
    ok: np.ndarray
    axes: tuple[str, ...]
    bound_g: float


MAP_BLOCK_ROWS = 32  # grid rows per block of region_map's arithmetic


def region_map(geom: Geometry, pose, move, axes, bound_g: float, frames, n: int = 361,
               rows: int = MAP_BLOCK_ROWS) -> RegionMap:
    """The 2-D map of where the move's increments stay within the bound, over two frames.

    Computed `rows` grid rows at a time: the increments are elementwise, so the result is the same
    bit for bit, but the whole 361×361 grid at once made tens of MB of temporaries, and in the fresh
    process that draws a report's map (reports/render/figure_pool.py) each new page costs a fault
    (docs/decisions.md, "Figures"; docs/performance.md has the measurements)."""
    if len(frames) != 2:
        raise ValueError("a region map is over two frames")
    i, j = (model.frame_index(f) for f in frames)
    if i == j:
        raise ValueError("a region map is over two different frames")
    ax = _axes(axes)
    p, mv = model.as_pose(pose), model.as_move(move)
    grid = -math.pi + TWO_PI * np.arange(n) / n
    inc = np.empty((n, n, 3))
    within = np.empty((n, n, 3), dtype=bool)
    rows = max(1, int(rows))
    for r0 in range(0, n, rows):
        r1 = min(n, r0 + rows)
        poses = np.empty((r1 - r0, n, 3))
        poses[...] = p
        poses[:, :, i] = grid[r0:r1, None]
        poses[:, :, j] = grid[None, :]
        block = inc[r0:r1]
        block[...] = model.increment(geom, poses, mv)
        np.less_equal(np.abs(block), bound_g, out=within[r0:r1])
    return RegionMap(model.FRAMES[i], model.FRAMES[j], grid, grid.copy(), inc, within,
                     np.all(within[..., ax], axis=-1), tuple(model.AXES[a] for a in ax), float(bound_g))


# --- The paper's closed forms and printed ranges, for comparison beside the solver's --------------
#
# In the paper's symbols on eq. (1)'s chain (α = middle, β = inner, dα = dβ = Δθ) the linearised
# constraints (13) are x: |cos(α+β)| <= k, y: |cos α| <= k, z: |sin(α+β)| <= k with k = bound/(g·Δθ);
# each is a band of α, or of α+β, modulo π. The paper prints (17) and (18) from k = 0.1 rather than
# the exact 0.10313. A condition is (quantity, lo, hi): quantity ∈ [lo, hi] modulo π.

PRINTED_EQ17 = (("alpha", 1.4706, 1.6710), ("beta", -0.002, 0.002), ("alpha+beta", 1.4706, 1.6710))
PRINTED_EQ18 = (("alpha+beta", -0.102, 0.102),)
PAPER_K = 0.1  # what the paper uses for 1e-6 g / (g · 2 arcsec)


def exact_k(bound_g: float, step_rad: float, local_g: float = 1.0) -> float:
    """bound/(g·Δθ): the right-hand side of the closed forms (0.10313 for 1 µg and 2 arcsec)."""
    return bound_g / (local_g * step_rad)


def closed_form_conditions(axes, k: float) -> list[tuple[str, float, float]]:
    """Eq. (14)–(16) as they should read (erratum 3): bands of |cos|/|sin| <= k, for the given k."""
    c, s = math.acos(min(k, 1.0)), math.asin(min(k, 1.0))
    table = {0: ("alpha+beta", c, math.pi - c), 1: ("alpha", c, math.pi - c), 2: ("alpha+beta", -s, s)}
    return [table[a] for a in _axes(axes)]


def printed_conditions(axes) -> tuple[str, tuple] | None:
    """The printed range that covers exactly these axes: (17) for x and y, (18) for z; else None."""
    ax = tuple(_axes(axes))
    if ax == (0, 1):
        return "(17)", PRINTED_EQ17
    if ax == (2,):
        return "(18)", PRINTED_EQ18
    return None


def paper_intervals(conditions, over, pose) -> list[tuple[float, float]] | None:
    """The intervals of `over` (middle = α or inner = β, the other as in `pose`) meeting `conditions`.

    None for the outer frame (γ does not enter the paper's constraints).
    """
    k = model.frame_index(over)
    if k == 0:
        return None
    p = model.as_pose(pose)
    alpha, beta = p[1], p[2]
    edges, checks = [], []
    for quantity, lo, hi in conditions:
        offset = {"alpha": (1.0 if k == 1 else 0.0, 0.0 if k == 1 else alpha),
                  "beta": (1.0 if k == 2 else 0.0, 0.0 if k == 2 else beta),
                  "alpha+beta": (1.0, beta if k == 1 else alpha)}[quantity]
        slope, const = offset
        checks.append((slope, const, lo, hi))
        if slope:
            for bound in (lo, hi):
                edges.extend(wrap(bound - const + np.array([0.0, math.pi])))

    def feasible(t):
        t = np.asarray(t, dtype=float)
        ok = np.ones(t.shape, dtype=bool)
        for slope, const, lo, hi in checks:
            q = slope * t + const
            ok &= ((q - lo) % math.pi) <= (hi - lo) + 1e-15
        return ok

    return assemble(np.unique(np.asarray(edges, dtype=float)), feasible)


def target_angles(geom: Geometry, pose, move, axis, target_g: float, frame) -> list[float]:
    """The angles of `frame` (rad, in [-π, π), sorted) at which the move's exact increment on `axis`
    is `target_g`: gimbal.angle_for_increment's roots on the turn the ranges are given on."""
    return sorted(float(a) for a in wrap(model.angle_for_increment(geom, pose, move, axis, target_g, frame)))
