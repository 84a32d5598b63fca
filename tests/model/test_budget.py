"""The uncertainty budget of an expected increment (engine/model/table_errors/budget.py): the GUM's first order with
the second order added, against a Monte Carlo of the exact kinematics."""

import math
from dataclasses import replace

import numpy as np
import pytest

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.table_errors.budget import TERMS, budget
from tiltlab.engine.model.table_errors.model import Harmonic, TableErrors

AS = math.pi / 180 / 3600
GEOM = model.Geometry.from_names({"outer": "+z", "middle": "+x", "inner": "+y"}, "gravity-vector")
DECLARED = TableErrors(step_repeatability_rad=(0.1 * AS, 0.2 * AS, 0.1 * AS), tilt_rad=(20 * AS, -10 * AS),
                       tilt_u_rad=5 * AS, non_orthogonality_rad=(15 * AS, -8 * AS), non_orthogonality_u_rad=5 * AS,
                       angle_error=((), (Harmonic(1, 2 * AS, 1 * AS, 0.5 * AS),), (Harmonic(2, 0.5 * AS, 0.0, 0.2 * AS),)),
                       local_g_u=1e-6)
POSES = np.radians([[0, 30, 0], [0, 0, 0], [10, 60, 10], [0, 88, 0], [0, 0, 45]])
MOVES = np.array([[0, 2, 0], [0, 0, 2], [0, 2, 0], [0, 2, 0], [1, 0, 2]]) * AS


def monte_carlo(e: TableErrors, poses, moves, n: int, seed: int = 0) -> np.ndarray:
    """The increments of a table drawn from the declared errors n times: every input normal about its
    value with its σ; the repeatability a draw where the move starts, and one where it lands for a
    frame the move turns."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        hs = tuple(tuple(replace(h, sin_rad=h.sin_rad + rng.normal(0, h.u_rad), cos_rad=h.cos_rad + rng.normal(0, h.u_rad))
                         for h in frame) for frame in e.angle_error)
        drawn = TableErrors(tilt_rad=tuple(np.add(e.tilt_rad, rng.normal(0, e.tilt_u_rad, 2))),
                            non_orthogonality_rad=tuple(np.add(e.non_orthogonality_rad,
                                                               rng.normal(0, e.non_orthogonality_u_rad, 2))),
                            angle_error=hs)
        g = model.Geometry(GEOM.axes, GEOM.signs, GEOM.mounting, GEOM.f_n * (1 + rng.normal(0, e.local_g_u)), drawn)
        sig = np.array(e.step_repeatability_rad)
        eb = rng.normal(0, 1, poses.shape) * sig
        ea = np.where(moves != 0, rng.normal(0, 1, poses.shape) * sig, eb)
        out.append(model.increment_true(g, poses, moves, eb, ea))
    return np.std(out, axis=0)


def test_the_budget_is_the_monte_carlo_spread_of_the_exact_kinematics():
    b = budget(model.Geometry(GEOM.axes, GEOM.signs, GEOM.mounting, GEOM.f_n, DECLARED), POSES, MOVES)
    mc = monte_carlo(DECLARED, POSES, MOVES, 3000)
    big = mc > 1e-9  # the axes the moves reach at first order (the others are second-order, ~1e-10 g)
    assert big.sum() >= 6
    assert np.abs(b.combined_g[big] / mc[big] - 1).max() < 0.08  # 3000 draws: ~1.3 % of sampling scatter
    assert b.expected_g == pytest.approx(model.increment(model.Geometry(GEOM.axes, GEOM.signs, GEOM.mounting, GEOM.f_n,
                                                                        DECLARED), POSES, MOVES))
    total = np.sqrt(sum(v ** 2 for v in b.terms_g.values()))
    assert np.allclose(total, b.combined_g, rtol=1e-12, atol=0)
    assert set(b.terms_g) == set(TERMS) and b.dominant(1, 0) == "step_repeatability"


def test_the_second_order_is_counted_where_the_first_vanishes():
    # A step of the inner frame read on x at inner = 0 on a level table: the tilt about y changes the
    # increment only at second order (cos ty), which the first order alone would call zero.
    e = TableErrors(tilt_u_rad=0.5 * math.pi / 180)
    g = model.Geometry(GEOM.axes, GEOM.signs, GEOM.mounting, GEOM.f_n, e)
    pose, move = np.zeros((1, 3)), np.array([[0, 0, 2 * AS]])
    b = budget(g, pose, move)
    mc = monte_carlo(e, pose, move, 20000, seed=1)
    assert b.combined_g[0, 0] == pytest.approx(mc[0, 0], rel=0.05)
    assert b.second_order_g[0, 0] == pytest.approx(b.combined_g[0, 0], rel=1e-6)


def test_local_g_enters_in_proportion_and_nothing_declared_is_nothing():
    e = TableErrors(local_g_u=2e-6)
    g = model.Geometry(GEOM.axes, GEOM.signs, GEOM.mounting, GEOM.f_n, e)
    b = budget(g, POSES, MOVES)
    assert np.allclose(b.terms_g["local_g"], np.abs(b.expected_g) * 2e-6, rtol=1e-15, atol=0)
    none = budget(GEOM, POSES, MOVES)
    assert not none.combined_g.any() and none.dominant(0, 1) is None


def test_the_reference_of_a_before_after_back_estimate_holds_two_draws():
    e = TableErrors(step_repeatability_rad=(0.0, 0.0, 0.3 * AS))
    g = model.Geometry(GEOM.axes, GEOM.signs, GEOM.mounting, GEOM.f_n, e)
    pose, move = np.zeros((1, 3)), np.array([[0, 0, 2 * AS]])
    one = budget(g, pose, move).combined_g[0, 0]
    both = budget(g, pose, move, reference_scale=[math.hypot(0.5, 0.5)]).combined_g[0, 0]
    assert one == pytest.approx(math.sqrt(2) * 0.3 * AS, rel=1e-6)  # g·Δθ per rad on x: two draws
    assert both == pytest.approx(math.sqrt(1.5) * 0.3 * AS, rel=1e-6)  # the landing's and half of two


def test_the_range_with_the_tables_errors_keeps_the_bound_at_three_sigma():
    from tiltlab.engine.model import region

    g = model.Geometry(GEOM.axes, GEOM.signs, GEOM.mounting, GEOM.f_n, DECLARED)
    move, bound = np.array([0.0, 0.0, 2 * AS]), 5e-6
    plain = region.effective_intervals(g, np.zeros(3), move, "x", bound, "inner")
    sure = region.confident_intervals(g, np.zeros(3), move, "x", bound, "inner")
    assert len(sure) == len(plain) == 2
    for (lo, hi), (plo, phi) in zip(sure, plain):
        assert plo < lo < hi < phi  # narrower, inside
        for edge in (lo, hi):
            b = budget(g, [0.0, 0.0, edge], move)
            assert abs(b.expected_g[0, 0]) + 3 * b.combined_g[0, 0] == pytest.approx(bound, rel=1e-9)
    # nothing declared: the exact range itself
    assert region.confident_intervals(GEOM, np.zeros(3), move, "x", bound, "inner") == \
        region.effective_intervals(GEOM, np.zeros(3), move, "x", bound, "inner")
