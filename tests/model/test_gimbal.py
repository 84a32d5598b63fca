"""The gravity-subdivision model: DCM, readings, exact and linearised increments, and the inverse.

Poses are (outer, middle, inner) in rad; accelerations in g. The paper's chain (eq. (1)) is outer
about z (γ), middle about x (α), inner about y (β), read out as the gravity vector (eq. (2)).
"""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from paper_naming import PAPER_SYMBOLS, PAPER_TEXT_SYMBOLS, paper_text_geometry

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.gimbal import PAPER_GEOMETRY, Geometry

ARCSEC = math.pi / 180 / 3600
STEP = 2 * ARCSEC

FAST = settings(max_examples=40, deadline=None)

angles = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)
poses = st.tuples(angles, angles, angles)
chains = st.tuples(st.tuples(*[st.integers(0, 2)] * 3), st.tuples(*[st.sampled_from([1, -1])] * 3))


def proper_rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


def printed_eq1(alpha, beta, gamma):
    """Eq. (1) exactly as printed, with sin γ where element (1,1) should have sin β."""
    sa, ca, sb, cb, sg, cg = (math.sin(alpha), math.cos(alpha), math.sin(beta), math.cos(beta),
                              math.sin(gamma), math.cos(gamma))
    return np.array([
        [cb * cg - sg * sa * sg, cb * sg + sb * sa * cg, -sb * ca],
        [-ca * sg, ca * cg, sa],
        [sb * cg + cb * sa * sg, sb * sg - cb * sa * cg, cb * ca],
    ])


def corrected_eq1(alpha, beta, gamma):
    m = printed_eq1(alpha, beta, gamma)
    m[0, 0] = math.cos(beta) * math.cos(gamma) - math.sin(beta) * math.sin(alpha) * math.sin(gamma)
    return m


# --- DCM ---------------------------------------------------------------------------------------

@FAST
@given(chains, poses, st.integers(0, 10_000))
def test_dcm_is_a_rotation_for_any_chain_and_pose(chain, pose, seed):
    geom = Geometry(chain[0], chain[1], proper_rotation(seed))
    c = model.dcm(geom, pose)
    assert np.allclose(c @ c.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(c) == pytest.approx(1.0, abs=1e-12)


@FAST
@given(chains, st.lists(poses, min_size=1, max_size=10), st.integers(0, 10_000))
def test_reading_is_the_dcm_applied_to_f_n(chain, pose_list, seed):
    geom = Geometry(chain[0], chain[1], proper_rotation(seed), np.array([0.2, -0.1, 0.97]))
    p = np.array(pose_list)
    assert np.allclose(model.reading(geom, p), model.dcm(geom, p) @ geom.f_n, rtol=0, atol=1e-15)


@FAST
@given(poses)
def test_paper_chain_is_eq1_with_its_typo_corrected(pose):
    gamma, alpha, beta = pose
    assert np.allclose(model.dcm(PAPER_GEOMETRY, pose), corrected_eq1(alpha, beta, gamma), atol=1e-12)


def test_eq1_as_printed_is_not_orthogonal():
    # Erratum 1: element (1,1) prints sin γ sin α sin γ for sin β sin α sin γ.
    m = printed_eq1(alpha=0.7, beta=0.4, gamma=0.9)
    assert not np.allclose(m @ m.T, np.eye(3), atol=1e-3)
    assert abs(np.linalg.det(m) - 1.0) > 1e-3
    fixed = corrected_eq1(alpha=0.7, beta=0.4, gamma=0.9)
    assert np.allclose(fixed @ fixed.T, np.eye(3), atol=1e-12)


def test_paper_reading_is_eq3():
    # Eq. (3): the gravity vector read by the triad at (α, β), any γ.
    alpha, beta = 0.3, -1.1
    f = model.reading(PAPER_GEOMETRY, [2.0, alpha, beta])
    assert np.allclose(f, [math.sin(beta) * math.cos(alpha), -math.sin(alpha), -math.cos(beta) * math.cos(alpha)])


def test_output_convention_flips_the_sign_only():
    sf = Geometry.from_names({"outer": "z", "middle": "x", "inner": "y"}, "specific-force")
    pose, move = [0.1, 1.6, 0.001], [0, STEP, STEP]
    assert np.allclose(model.increment(sf, pose, move), -model.increment(PAPER_GEOMETRY, pose, move), rtol=1e-14, atol=0)
    assert model.reading(sf, [0, 0, 0])[2] == pytest.approx(1.0)  # z up reads +1 g as a real sensor


def test_local_g_scales_increments():
    g = 9.7936 / 9.80665
    local = Geometry.from_names({"outer": "z", "middle": "x", "inner": "y"}, "gravity-vector", g)
    pose, move = [0, 1.6, 0.001], [0, STEP, STEP]
    assert np.allclose(model.increment(local, pose, move), g * model.increment(PAPER_GEOMETRY, pose, move), rtol=1e-14)


def test_signed_axis_turns_the_other_way():
    neg = Geometry((2, 0, 1), (1, -1, 1), f_n=np.array([0, 0, -1.0]))
    assert np.allclose(model.reading(neg, [0, 0.3, 0.2]), model.reading(PAPER_GEOMETRY, [0, -0.3, 0.2]))


def test_mounting_maps_inner_frame_axes_to_imu_axes():
    m = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])  # x: +x, y: -z, z: +y
    geom = Geometry((2, 0, 1), (1, 1, 1), m, np.array([0, 0, -1.0]))
    base = model.reading(PAPER_GEOMETRY, [0, 0.3, 0.2])
    assert np.allclose(model.reading(geom, [0, 0.3, 0.2]), [base[0], -base[2], base[1]])


# --- exact and linearised increments ----------------------------------------------------------

@FAST
@given(chains, st.lists(poses, min_size=1, max_size=20), st.integers(0, 10_000),
       st.tuples(*[st.floats(-1e-2, 1e-2)] * 3))
def test_increment_equals_difference_of_readings(chain, pose_list, seed, move):
    geom = Geometry(chain[0], chain[1], proper_rotation(seed), np.array([0.1, -0.2, 0.97]))
    p = np.array(pose_list)
    assert np.allclose(model.increment(geom, p, move), model.reading_difference(geom, p, move), rtol=0, atol=1e-15)


@FAST
@given(chains, poses, st.integers(0, 10_000), st.tuples(*[st.floats(-1, 1)] * 3))
def test_linearised_increment_agrees_to_second_order(chain, pose, seed, direction):
    # |exact − linear| = O(h²): halving the step quarters the error (bounded by h²·|f|·|d|² / 2).
    geom = Geometry(chain[0], chain[1], proper_rotation(seed))
    d = np.array(direction)
    for h in (1e-3, 1e-4, 1e-5):
        err = np.abs(model.increment(geom, pose, h * d) - model.linear_increment(geom, pose, h * d)).max()
        assert err <= 0.5 * (h * np.abs(d).sum()) ** 2 + 1e-16


def test_linear_error_shrinks_with_the_square_of_the_step():
    pose, d = [0.2, 1.0, -0.4], np.array([0.0, 1.0, 1.0])
    errs = [np.abs(model.increment(PAPER_GEOMETRY, pose, h * d) - model.linear_increment(PAPER_GEOMETRY, pose, h * d)).max()
            for h in (1e-3, 5e-4)]
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.01)


def test_jacobian_matches_finite_differences():
    geom = Geometry((1, 2, 0), (-1, 1, 1), proper_rotation(3))
    pose = np.array([0.3, -0.8, 2.1])
    h = 1e-6
    numeric = np.stack([(model.reading(geom, pose + h * e) - model.reading(geom, pose - h * e)) / (2 * h)
                        for e in np.eye(3)], axis=-1)
    assert np.allclose(model.jacobian(geom, pose), numeric, atol=1e-9)


def test_increment_keeps_full_precision_for_arcsec_moves():
    # The difference of readings loses ~6 digits to cancellation; the product-rule form does not.
    pose = np.array([0.0, 1.669, 0.0])
    move = np.array([0.0, STEP, STEP])
    exact = math.sin(STEP) * math.cos(1.669 + STEP) - 0.0  # g_xA of eq. (7) with β = 0
    assert model.increment(PAPER_GEOMETRY, pose, move)[0] == pytest.approx(exact, rel=1e-13)


def test_increment_broadcasts_over_poses_and_moves():
    poses_ = np.zeros((4, 5, 3))
    moves = np.zeros((5, 3))
    moves[:, 1] = np.linspace(0, STEP, 5)
    out = model.increment(PAPER_GEOMETRY, poses_, moves)
    assert out.shape == (4, 5, 3)
    assert np.all(out[:, 0] == 0.0)


# --- the 8-step process (paper section II-D) ---------------------------------------------------

def eight_step_increments(geom):
    step4 = model.pose_vector(outer=0.0, inner=0.0, middle=math.pi / 2)  # after steps 2–4
    step5 = model.increment(geom, step4, model.pose_vector(inner=STEP, middle=STEP))
    step6 = model.pose_vector(outer=0.0, inner=0.0, middle=0.0)
    step7 = model.increment(geom, step6, model.pose_vector(middle=STEP))
    return step5, step7


def test_eight_step_process_measures_second_order_increments():
    # docs/checking.md (W451): at the centre of the range the measured axes see ~1e-10 g, not ~1e-6 g.
    step5, step7 = eight_step_increments(PAPER_GEOMETRY)
    x5, y5, z5 = step5
    assert x5 == pytest.approx(-math.sin(STEP) ** 2, rel=1e-12)  # −Δθ², second order
    assert y5 == pytest.approx(1 - math.cos(STEP), rel=1e-9)  # Δθ²/2
    assert 1e-11 < abs(x5) < 1e-9 and 1e-11 < abs(y5) < 1e-9
    assert abs(z5) == pytest.approx(STEP, rel=1e-9)  # the unmeasured axis takes the whole first order
    assert step7[2] == pytest.approx(1 - math.cos(STEP), rel=1e-9)  # z, measured: ~4.7e-11 g
    assert abs(step7[0]) < 1e-20 and abs(step7[1]) == pytest.approx(STEP, rel=1e-9)


def test_eight_step_pose_on_text_named_chain_is_outside_eq17():
    # In the text's symbols (α = inner, β = middle) step 4's pose is (α, β) = (0, 90°); eq. (17)
    # wants α ∈ [1.4706, 1.6710] and β ∈ [-0.002, 0.002] (each +π). In eq. (1)'s symbols it is inside.
    step4 = {"outer": 0.0, "inner": 0.0, "middle": math.pi / 2}

    def in_eq17(alpha, beta):
        in_band = lambda q, lo, hi: (q - lo) % math.pi <= hi - lo  # noqa: E731
        return in_band(alpha, 1.4706, 1.6710) and in_band(beta, -0.002, 0.002)

    text = {sym: step4[frame] for sym, frame in PAPER_TEXT_SYMBOLS.items()}
    eq1 = {sym: step4[frame] for sym, frame in PAPER_SYMBOLS.items()}
    assert not in_eq17(text["alpha"], text["beta"])
    assert in_eq17(eq1["alpha"], eq1["beta"])


def test_text_named_chain_is_not_eq1():
    text = paper_text_geometry()
    assert not model.is_paper_chain(text) and model.is_paper_chain(PAPER_GEOMETRY)
    # Its reading at (α, β) is (sin β, −sin α cos β, −cos α cos β), not eq. (3).
    alpha, beta = 0.3, -1.1
    pose = model.pose_vector(inner=alpha, middle=beta)
    assert np.allclose(model.reading(text, pose),
                       [math.sin(beta), -math.sin(alpha) * math.cos(beta), -math.cos(alpha) * math.cos(beta)])


# --- the inverse ---------------------------------------------------------------------------------

def test_angle_for_increment_single_frame_closed_form():
    # y of eq. (8) with only the middle frame moving: −2 cos(α + Δ/2) sin(Δ/2) = target.
    target = 0.5e-6
    found = model.angle_for_increment(PAPER_GEOMETRY, [0, 0, 0], [0, STEP, 0], "y", target, "middle")
    c = math.acos(-target / (2 * math.sin(STEP / 2)))
    expected = sorted([(c - STEP / 2) % (2 * math.pi), (-c - STEP / 2) % (2 * math.pi)])
    assert found.shape == (2,)
    assert np.allclose(found, expected, atol=1e-12, rtol=0)


@FAST
@given(st.floats(-0.95, 0.95), st.sampled_from(["x", "y", "z"]), st.sampled_from(["middle", "inner"]),
       st.floats(-math.pi, math.pi))
def test_angle_for_increment_hits_the_target(fraction, axis, frame, other):
    pose = model.pose_vector(middle=other, inner=other / 3)
    move = model.pose_vector(middle=STEP, inner=STEP)
    target = fraction * 1e-6
    angles_ = model.angle_for_increment(PAPER_GEOMETRY, pose, move, axis, target, frame)
    assert np.all((angles_ >= 0) & (angles_ < 2 * math.pi)) and np.all(np.diff(angles_) > 0)
    k, a = model.FRAME_INDEX[frame], model.AXIS_INDEX[axis]
    assert angles_.size in (0, 2)  # each increment is a first harmonic of each frame's angle
    for t in angles_:
        p = pose.copy()
        p[k] = t
        residual = model.increment(PAPER_GEOMETRY, p, move)[a] - target
        # |d(Δf)/dθ| <= 2Δθ, so an angle within 1e-12 rad of the root leaves at most 2Δθ·1e-12.
        assert abs(residual) <= 2 * STEP * 1e-12 + 1e-21


def test_angle_for_increment_finds_both_roots_near_the_extreme():
    # Two roots 1e-4 rad apart, closer than the grid spacing, still both found.
    amp = 2 * math.sin(STEP / 2)
    found = model.angle_for_increment(PAPER_GEOMETRY, [0, 0, 0], [0, STEP, 0], "y", amp * (1 - 1e-9), "middle")
    assert found.size == 2
    assert found[1] - found[0] == pytest.approx(2 * math.sqrt(2e-9), rel=1e-3)
    assert model.angle_for_increment(PAPER_GEOMETRY, [0, 0, 0], [0, STEP, 0], "y", amp * 1.001, "middle").size == 0


def test_angle_for_increment_of_a_frame_that_does_not_matter_is_empty():
    # The outer frame turns about the vertical: no angle of it changes what the triad reads.
    assert model.angle_for_increment(PAPER_GEOMETRY, [0, 1.0, 0.2], [0, STEP, STEP], "x", 0.0, "outer").size == 0


def test_angle_for_increment_accepts_dict_poses_and_rejects_unknown_names():
    found = model.angle_for_increment(PAPER_GEOMETRY, {"inner": 0.0}, {"middle": STEP, "inner": STEP}, "z", 0.5e-6, "middle")
    assert found.size == 2
    with pytest.raises(ValueError, match="unknown frame"):
        model.angle_for_increment(PAPER_GEOMETRY, {"iner": 0.0}, [0, STEP, 0], "z", 0.5e-6, "middle")
    with pytest.raises(ValueError, match="unknown axis"):
        model.angle_for_increment(PAPER_GEOMETRY, [0, 0, 0], [0, STEP, 0], "w", 0.5e-6, "middle")


@FAST
@given(st.floats(0.1, 10), st.floats(-math.pi, math.pi), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi))
def test_periodic_roots_of_a_first_harmonic(amplitude, phase, level, start):
    # R cos(t − φ) = c·R has the two roots φ ± arccos(c) when |c| < 1 and none when |c| > 1.
    h = lambda t: (amplitude * np.cos(t - phase) - level * amplitude)[:, None]  # noqa: E731
    (roots,) = model.periodic_roots(h, start, constant_tol=1e-12)
    assert np.all((roots >= start) & (roots < start + 2 * math.pi))
    if abs(level) < 1 - 1e-12:
        w = math.acos(level)
        assert roots.size == 2
        # near |c| = 1 the roots are ill-conditioned: δt ≈ rounding / (R sin w)
        tol = max(1e-11, 1e-15 / max(math.sin(w), 1e-300))
        for e in (phase - w, phase + w):
            gap = np.abs((roots - e + math.pi) % (2 * math.pi) - math.pi)  # circular distance
            assert gap.min() <= tol
    elif abs(level) > 1 + 1e-9:
        assert roots.size == 0


def _bisect_brackets(h, a, b, cols, tol):
    """The reference: periodic_roots' refinement before regula falsi, bisection of every bracket."""
    k = np.arange(a.size)
    fa = h(a)[k, cols]
    for _ in range(80):
        mid = 0.5 * (a + b)
        fm = h(mid)[k, cols]
        left = np.sign(fm) == np.sign(fa)
        a, fa, b = np.where(left, mid, a), np.where(left, fm, fa), np.where(left, b, mid)
        if np.all(b - a < tol):
            break
    return 0.5 * (a + b)


@FAST
@given(st.floats(-0.3, 0.3), st.sampled_from(["x", "y", "z"]), st.sampled_from(["outer", "middle", "inner"]),
       st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3))
# found by the search: a bisection left its bracket an ulp over half, and every step after it bisected
@example(-0.19159005503334842, "x", "inner", [0.0, 0.0, 0.0])
def test_the_refinement_finds_bisections_roots_of_the_model(fraction, axis, frame, pose):
    """model._refine (regula falsi) against bisection on the brackets of the model's own increments:
    every root within the tolerance of bisection's, in a third of the evaluations or fewer."""
    move = [0.0, 0.0, 0.0]
    move[model.FRAMES.index(frame)] = STEP
    k, a_ = model.FRAMES.index(frame), model.AXES.index(axis)
    f = model.sweep(PAPER_GEOMETRY, np.array(pose), np.array(move), k)
    target = fraction * STEP  # g: a 2-arcsec step changes an axis by at most ~1 g · 2 arcsec

    calls = []

    def h(t):
        calls.append(1)
        return f(t)[:, a_:a_ + 1] - target
    t = 2 * math.pi * np.arange(model.GRID) / model.GRID
    H = h(t)[:, 0]
    j = np.nonzero(H * np.roll(H, -1) < 0)[0]
    if not j.size:
        return
    a, b, cols = t[j], t[j] + 2 * math.pi / model.GRID, np.zeros(j.size, dtype=int)
    calls.clear()
    fast = model._refine(h, a, b, cols, model.ROOT_TOL)
    n_fast = len(calls)
    calls.clear()
    slow = _bisect_brackets(h, a, b, cols, model.ROOT_TOL)
    assert np.all(np.abs(fast - slow) <= model.ROOT_TOL)
    assert n_fast <= max(12, len(calls) // 2)
