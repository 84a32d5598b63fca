"""The calibration model and its fit (engine/model/calibration_fit.py), on synthetic per-position means drawn from
the noise model: the truth is recovered within 4σ, the reported σ is the spread over 200 seeds, the
six-position case is the Ferraris closed form, and identifiability is known before any data."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.model import calibration_fit as cal
from tiltlab.engine.model import orientation_schemes as schemes
from tiltlab.engine.model.station import load_station

PAPER = load_station("procedures/stations/paper.yaml")
N = 2e-6  # g/√Hz, the paper station's white noise
RATE = 200.0
DWELL = 60.0
SIGMA = cal.mean_sigma(N, RATE, int(DWELL * RATE) + 1)  # σ of one position's mean, ≈ N/√(2T)

# tens of µg, hundreds of ppm, arcseconds, tens of µg/g²
ARCSEC = math.pi / 180 / 3600
TRUE_BIAS = np.array([35e-6, -22e-6, 48e-6])
TRUE_SCALE = np.array([320e-6, -180e-6, 260e-6])
TRUE_MIS = np.array([[0, 8, -5], [4, 0, 6], [-7, 3, 0]]) * ARCSEC
TRUE_K2 = np.array([25e-6, -15e-6, 40e-6])


def tumble_inputs(count, geom=PAPER.geometry):
    return np.array([schemes.reading(geom, schemes.solve_up(geom, d)) for d in schemes.tumble_directions(count)])


def truth_means(a, bias=TRUE_BIAS, scale=TRUE_SCALE, mis=TRUE_MIS, k2=TRUE_K2):
    k1 = np.diag(1 + scale) @ (np.eye(3) + mis)
    return bias + a @ k1.T + k2 * a ** 2


def flat(f: cal.Fit) -> np.ndarray:
    v = f.values_json()
    return np.array([*v["bias_g"].values(), *v["scale_factor"].values(), *v["misalignment_rad"].values(),
                     *v["k2_per_g"].values()])


def flat_sigma(sigma: dict) -> np.ndarray:
    return np.array([*sigma["bias_g"].values(), *sigma["scale_factor"].values(), *sigma["misalignment_rad"].values(),
                     *sigma["k2_per_g"].values()], dtype=float)


TRUTH = np.concatenate([TRUE_BIAS, TRUE_SCALE, [TRUE_MIS[0, 1], TRUE_MIS[0, 2], TRUE_MIS[1, 0], TRUE_MIS[1, 2],
                                                TRUE_MIS[2, 0], TRUE_MIS[2, 1]], TRUE_K2])


def test_noise_free_means_give_back_the_truth_exactly():
    a = tumble_inputs(24)
    f = cal.fit(a, truth_means(a), SIGMA)
    assert flat(f) == pytest.approx(TRUTH, abs=1e-14)
    assert f.chi2 < 1e-12 and f.dof == 3 * 24 - 15 and not f.scaled


def test_every_estimate_within_4_sigma_of_the_truth():
    a = tumble_inputs(24)
    rng = np.random.default_rng(12)
    y = truth_means(a) + SIGMA * rng.standard_normal(a.shape)
    f = cal.fit(a, y, SIGMA)
    z = (flat(f) - TRUTH) / flat_sigma(f.sigma)
    assert np.all(np.abs(z) < 4), z
    # and the σ the fit reports is the one the checker predicts before the run
    assert flat_sigma(f.sigma) == pytest.approx(flat_sigma(cal.identify(a, SIGMA).sigma), rel=2e-3)


def test_the_spread_over_200_seeds_is_the_reported_sigma():
    a = tumble_inputs(24)
    rng = np.random.default_rng(2026)
    est, sig, chi2 = [], [], []
    for _ in range(200):
        f = cal.fit(a, truth_means(a) + SIGMA * rng.standard_normal(a.shape), SIGMA)
        est.append(flat(f))
        sig.append(flat_sigma(f.sigma))
        chi2.append(f.chi2)
    est, sig = np.array(est), np.array(sig)
    ratio = est.std(axis=0, ddof=1) / sig.mean(axis=0)
    assert np.all(np.abs(ratio - 1) < 0.15), ratio
    assert np.all(np.abs(est.mean(axis=0) - TRUTH) < 4 * sig.mean(axis=0) / math.sqrt(200))
    assert np.mean(chi2) == pytest.approx(3 * 24 - 15, rel=0.1)  # χ² has its dof on average


def ferraris(y_plus: np.ndarray, y_minus: np.ndarray, g: float):
    """The Ferraris closed form as imucal computes it (its eq. 19-23), written out for this test.

    y_plus[:, j] / y_minus[:, j]: the mean output (3,) with body axis j along +g / −g. Returns the
    bias vector (the diagonal of B = (U+ + U−)/2), the bias matrix B itself, and K_a·R_a = (U+ − U−)/2g.
    """
    u_s = y_plus + y_minus
    b = u_s / 2
    u_d = y_plus - y_minus
    k_sq = np.diag(u_d @ u_d.T) / (4 * g ** 2)
    k_a = np.diag(np.sqrt(k_sq))
    r_a = np.linalg.inv(k_a) @ u_d / (2 * g)
    return np.diag(b), b, k_a @ r_a


def six_positions(geom, y_of):
    """(inputs (6, 3), U+ (3, 3), U− (3, 3)) of the six ± axis positions in the specific-force sense."""
    dirs = schemes.tumble_directions(6)
    a = np.array([schemes.reading(geom, schemes.solve_up(geom, d)) for d in dirs])
    y = y_of(a)
    return a, y, np.stack([y[0], y[2], y[4]], axis=1), np.stack([y[1], y[3], y[5]], axis=1)


@pytest.mark.parametrize("output", ["specific-force", "gravity-vector"])
def test_six_positions_without_k2_are_the_ferraris_closed_form(output):
    from tiltlab.engine.model.gimbal import Geometry

    geom = Geometry.from_names({"outer": "z", "middle": "x", "inner": "y"}, output)
    g = float(geom.f_n[2])  # +1 or −1: "x_p" reads +1 g in the specific-force sense
    rng = np.random.default_rng(7)
    groups = ("bias", "scale_factor", "misalignment")
    noise = SIGMA * rng.standard_normal((6, 3))
    a, y, u_plus, u_minus = six_positions(geom, lambda a: truth_means(a, k2=np.zeros(3)) + noise)
    f = cal.fit(a, y, SIGMA, groups)
    b_diag, b_matrix, k1 = ferraris(u_plus, u_minus, g)
    # scale factor and misalignment: the fit's K1 is Ferraris's K_a·R_a, to rounding
    assert np.max(np.abs(f.k1 - k1)) < 1e-12
    # bias: least squares averages all six positions, i.e. the rows of Ferraris's B matrix; imucal keeps only
    # B's diagonal (each axis's own up/down pair), which differs from it by noise alone (docs/decisions.md)
    assert np.max(np.abs(f.bias - b_matrix.mean(axis=1))) < 1e-12
    assert np.max(np.abs(f.bias - b_diag)) < 4 * SIGMA
    # without noise the two bias estimates are the same number, to 1e-12
    a, y, u_plus, u_minus = six_positions(geom, lambda a: truth_means(a, k2=np.zeros(3)))
    f = cal.fit(a, y, SIGMA, groups)
    b_diag, _, k1 = ferraris(u_plus, u_minus, g)
    assert np.max(np.abs(f.bias - b_diag)) < 1e-12 and np.max(np.abs(f.k1 - k1)) < 1e-12


finite = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(6, 30), seed=st.integers(0, 2**31), groups=st.sets(st.sampled_from(cal.GROUPS), min_size=1))
def test_the_per_axis_solve_is_the_whole_block_least_squares(n, seed, groups):
    """Fast path (three small solves) against the slow one (one (3n, P) weighted system)."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, 3))
    a /= np.linalg.norm(a, axis=1)[:, None]
    y = truth_means(a) + 1e-6 * rng.standard_normal((n, 3))
    sigma = rng.uniform(0.5e-7, 2e-7, (n, 3))
    idf = cal.identify(a, sigma, groups)
    if idf.deficient:
        return
    f = cal.fit(a, y, sigma, groups)
    A = cal.block_design(a, groups)
    target = y.T.reshape(-1).copy()
    for i in range(3):  # the fixed part of K1 (an unfitted scale factor is 1)
        target[i * n:(i + 1) * n] -= a @ np.array(cal.columns(i, groups).fixed_k1)
    w = 1 / sigma.T.reshape(-1)
    theta, *_ = np.linalg.lstsq(A * w[:, None], target * w, rcond=None)
    residual = target - A @ theta
    assert f.chi2 == pytest.approx(float(np.sum((residual * w) ** 2)), rel=1e-8, abs=1e-12)
    assert f.residuals.T.reshape(-1) == pytest.approx(residual, abs=1e-13)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_correct_inverts_the_model(seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.2, 1.2, (20, 3))
    bias, scale = rng.uniform(-1e-3, 1e-3, 3), rng.uniform(-1e-3, 1e-3, 3)
    mis = rng.uniform(-1e-3, 1e-3, (3, 3)) * (1 - np.eye(3))
    k2 = rng.uniform(-1e-4, 1e-4, 3)
    k1 = np.diag(1 + scale) @ (np.eye(3) + mis)
    y = bias + a @ k1.T + k2 * a ** 2
    assert cal.correct(y, bias, k1, k2) == pytest.approx(a, abs=1e-14)


def test_a_4_point_tumble_about_one_axis_cannot_identify_that_axis():
    start = np.zeros(3)
    a = schemes.inputs(PAPER.geometry, schemes.dividing(2, 4, start))  # inner (about y) in 90° steps
    idf = cal.identify(a, SIGMA)
    assert idf.deficient
    # y never sees an input: its scale factor and K2, and every axis's misalignment to y, are lost
    assert set(idf.unidentified) == {"scale_factor.y", "k2_per_g.y", "misalignment_rad.xy", "misalignment_rad.zy"}
    with pytest.raises(ValueError, match="identify"):
        cal.fit(a, truth_means(a), SIGMA)
    # an 8-point dividing head about the same axis is no better for y: the axis along the rotation stays dark
    a8 = schemes.inputs(PAPER.geometry, schemes.dividing(2, 8, start))
    assert "scale_factor.y" in cal.identify(a8, SIGMA).unidentified


def test_k2_needs_the_axis_horizontal_somewhere():
    """K2 ∘ a² against K0: with only an axis's own up/down pair, a² is 1 at both, and K0 and K2 alias;
    the six ± positions give each axis four horizontal positions (a² = 0) as well, so they do identify
    K2 (rank 15 of 15, docs/decisions.md), with three degrees of freedom left."""
    six = tumble_inputs(6)
    idf = cal.identify(six, SIGMA)
    assert not idf.deficient and idf.dof == 3
    own_pairs = six[:2]  # +x up, x down only
    idf = cal.identify(own_pairs, SIGMA, ("bias", "scale_factor", "k2"))
    assert "k2_per_g.x" in idf.unidentified and "bias_g.x" in idf.unidentified


def test_chi2_rejecting_the_noise_model_widens_sigma():
    a = tumble_inputs(24)
    rng = np.random.default_rng(3)
    y = truth_means(a) + 3 * SIGMA * rng.standard_normal(a.shape)  # three times the noise the model says
    f = cal.fit(a, y, SIGMA)
    assert f.scaled and f.p_value < cal.CHI2_REJECT_P
    plain = cal.identify(a, SIGMA).sigma
    assert flat_sigma(f.sigma) == pytest.approx(flat_sigma(plain) * math.sqrt(f.chi2 / f.dof), rel=2e-3)


def test_groups_left_out_are_zero_with_no_sigma():
    a = tumble_inputs(12)
    f = cal.fit(a, truth_means(a, k2=np.zeros(3), mis=np.zeros((3, 3))), SIGMA, ("bias", "scale_factor"))
    assert np.all(f.misalignment == 0) and np.all(f.k2 == 0)
    assert f.sigma["k2_per_g"] == {"x": None, "y": None, "z": None}
    assert all(v is None for v in f.sigma["misalignment_rad"].values())
    assert f.scale == pytest.approx(TRUE_SCALE, abs=1e-14)
