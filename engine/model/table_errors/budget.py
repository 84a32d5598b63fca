"""The uncertainty budget of expected increments: how the table's declared errors (table.errors, each with
its stated 1σ) make the model's increment uncertain (JCGM 100:2008, the GUM, first order with a check
of the second).

For each independent input x_j of the table's error model (the repeatability's draw where the move
starts and where it lands, per frame; each tilt angle; each non-orthogonality; each quadrature of each
angle-error harmonic; local g) the exact increment (gimbal.increment_true) is evaluated at x_j ± u_j
with every other input at its declared value:

    c1_j = (f(x_j + u_j) − f(x_j − u_j)) / 2        the first-order contribution u_j·∂f/∂x_j
    c2_j = (f(x_j + u_j) + f(x_j − u_j)) / 2 − f    ½·∂²f/∂x_j²·u_j², the second-order check

and u²(e) = Σ_j c1_j² + 2·c2_j² (GUM 5.1.2, note: the second-order term of a normal input, ½(∂²f/∂x²)²u⁴).
The central difference with a step of u itself is exact for the linear part and leaves only the third
order (u³·f'''/6) in c1, so no step size has to be chosen. Terms are reported per kind (the
inputs of one kind are independent, so a kind's contribution is the root sum of its inputs').
The step repeatability's draws: a frame the move turns lands with a new draw (the one where it
started stays in the pose), a frame it does not turn keeps its draw for both windows.

Vectorised over measurements: (N, 3) poses and moves; every evaluation is one call of the model.
"""

from __future__ import annotations

from dataclasses import field, replace

import numpy as np

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.model.gimbal import Geometry, increment, increment_true

TERMS = ("step_repeatability", "tilt", "non_orthogonality", "angle_error", "local_g")


@frozen
class Budget:
    expected_g: np.ndarray  # (N, 3): the model's exact increment with the declared errors
    terms_g: dict = field(default_factory=dict)  # kind -> (N, 3) 1σ contribution (first and second order)
    second_order_g: np.ndarray | None = None  # (N, 3): the part of the combined σ from the second order
    combined_g: np.ndarray | None = None  # (N, 3): u(e), the combined standard uncertainty

    def dominant(self, i: int, axis: int) -> str | None:
        """The kind of term that contributes most to measurement i's axis (None: nothing does)."""
        best, name = 0.0, None
        for k, v in self.terms_g.items():
            if v[i, axis] > best:
                best, name = float(v[i, axis]), k
        return name


def budget(geom: Geometry, poses, moves, reference_scale=None) -> Budget:
    """The budget of the increments of `moves` at `poses` ((N, 3) rad, or (3,)) on `geom`, whose
    `errors` are the declared ones (None or nothing declared: every contribution is zero).
    `reference_scale` (N,): how much of one draw of the start pose the estimate's reference holds,
    √(w₁² + w₂²) for the before-after-back design (its before and back windows each at a draw of
    their own, weighted w₁ and w₂), 1 (the default) for before-after."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    moves = np.broadcast_to(np.atleast_2d(np.asarray(moves, dtype=float)), poses.shape)
    f0 = increment(geom, poses, moves)
    e = geom.errors
    zero = np.zeros_like(f0)
    if e is None or not e.declared:
        return Budget(f0, {k: zero for k in TERMS}, zero, zero)
    first: dict[str, list] = {k: [] for k in TERMS}
    second: list = []

    def pair(name, plus, minus):
        c1 = 0.5 * (plus - minus)
        c2 = 0.5 * (plus + minus) - f0
        first[name].append(c1 * c1 + 2.0 * c2 * c2)
        second.append(2.0 * c2 * c2)

    def with_errors(**kw) -> Geometry:
        return replace(geom, errors=replace(e, **kw))

    base = replace(geom, errors=e)
    moved = moves != 0.0
    scale = np.ones(len(poses)) if reference_scale is None else np.asarray(reference_scale, dtype=float)
    for k, sigma in enumerate(e.step_repeatability_rad):
        if not sigma:
            continue
        unit = np.zeros_like(poses)
        unit[:, k] = sigma
        # where the move started: a frame it does not turn keeps this draw at the end too
        after_same = np.where(moved[:, k:k + 1], 0.0, unit)
        start = np.where(moved[:, k:k + 1], unit * scale[:, None], unit)
        pair("step_repeatability", increment_true(base, poses, moves, start, after_same),
             increment_true(base, poses, moves, -start, -after_same))
        # where it landed: a new draw for a frame the move turns, none for one it does not
        land = np.where(moved[:, k:k + 1], unit, 0.0)
        pair("step_repeatability", increment_true(base, poses, moves, np.zeros_like(poses), land),
             increment_true(base, poses, moves, np.zeros_like(poses), -land))
    if e.tilt_u_rad:
        for j in range(2):
            d = np.zeros(2)
            d[j] = e.tilt_u_rad
            pair("tilt", increment(with_errors(tilt_rad=tuple(np.add(e.tilt_rad, d))), poses, moves),
                 increment(with_errors(tilt_rad=tuple(np.subtract(e.tilt_rad, d))), poses, moves))
    if e.non_orthogonality_u_rad:
        for j in range(2):
            d = np.zeros(2)
            d[j] = e.non_orthogonality_u_rad
            pair("non_orthogonality",
                 increment(with_errors(non_orthogonality_rad=tuple(np.add(e.non_orthogonality_rad, d))), poses, moves),
                 increment(with_errors(non_orthogonality_rad=tuple(np.subtract(e.non_orthogonality_rad, d))),
                           poses, moves))
    for k, hs in enumerate(e.angle_error):
        for j, h in enumerate(hs):
            if not h.u_rad:
                continue
            for quad in ("sin_rad", "cos_rad"):
                def shifted(sign: float) -> Geometry:
                    moved_h = replace(h, **{quad: getattr(h, quad) + sign * h.u_rad})
                    frame = hs[:j] + (moved_h,) + hs[j + 1:]
                    return with_errors(angle_error=e.angle_error[:k] + (frame,) + e.angle_error[k + 1:])
                pair("angle_error", increment(shifted(1.0), poses, moves), increment(shifted(-1.0), poses, moves))
    if e.local_g_u:
        # the increment is proportional to g: exactly linear, no second order
        first["local_g"].append((f0 * e.local_g_u) ** 2)
    terms = {k: np.sqrt(sum(v)) if v else zero for k, v in first.items()}
    total = sum(v for vs in first.values() for v in vs) if any(first.values()) else zero
    return Budget(f0, terms, np.sqrt(sum(second)) if second else zero, np.sqrt(total))
