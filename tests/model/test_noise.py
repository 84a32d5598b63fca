"""engine/model/noise.py: the σ of a window-mean difference from a noise model. The time-domain closed
forms (the fast path the checker and the reports use) equal the PSD integral (the definition), and
both give the design facts' closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.model import noise as n

N, K, B = 2e-6, 0.12e-6, 0.1e-6


# ---------------------------------------------------------------- the frequency domain (the definition)
# σ² = ∫₀^∞ S(f)|H(f)|² df, integrated numerically: what engine/model/noise.py's closed forms must equal.

def psd(model: n.NoiseModel, f: np.ndarray) -> np.ndarray:
    """One-sided PSD of the output (g²/Hz) without the quantisation term."""
    f = np.asarray(f, dtype=float)
    s = np.full_like(f, model.density ** 2)
    if model.bias_instability:
        s = s + model.bias_instability ** 2 / (math.pi * f)
    if model.random_walk:
        s = s + model.random_walk ** 2 / (2.0 * math.pi ** 2 * f ** 2)
    if model.gm_sigma and model.gm_tau > 0:
        s = s + 4.0 * model.gm_sigma ** 2 * model.gm_tau / (1.0 + (2.0 * math.pi * f * model.gm_tau) ** 2)
    return s


def transfer2(wins, f: np.ndarray) -> np.ndarray:
    """|H(f)|² of the weighted sum of window means."""
    f = np.asarray(f, dtype=float)
    h = np.zeros(f.shape, dtype=complex)
    for w in wins:
        h += w.weight * np.exp(-2j * math.pi * f * w.centre) * np.sinc(f * w.length)  # np.sinc(x) = sin(πx)/(πx)
    return np.abs(h) ** 2


def variance_psd(model: n.NoiseModel, wins, points_per_cycle: int = 24) -> float:
    """∫₀^∞ S(f)|H(f)|² df by quadrature: a logarithmic grid below 1/span, a linear one above it that
    resolves every oscillation of |H|², up to 400/τ_min, and the white tail beyond in closed form. The
    quantisation term is added from `terms` (its PSD depends on the sample interval)."""
    span = max(w.end for w in wins) - min(w.start for w in wins)
    tmin = min(w.length for w in wins)
    f_lo = 1.0 / span
    f_hi = 400.0 / tmin
    low = np.geomspace(f_lo * 1e-7, f_lo, 4000)
    high = np.linspace(f_lo, f_hi, int(points_per_cycle * (f_hi - f_lo) * span) + 2)
    total = 0.0
    for grid in (low, high):
        y = psd(model, grid) * transfer2(wins, grid)
        total += float(np.trapezoid(y, grid)) if hasattr(np, "trapezoid") else float(np.trapz(y, grid))
    # beyond f_hi only the white term matters: |H|² averages to Σc²/(2π²f²τ²)
    total += model.density ** 2 * sum(w.weight ** 2 / (2 * math.pi ** 2 * w.length ** 2) for w in wins) / f_hi
    if model.quantisation:
        total += n.terms(n.NoiseModel(quantisation=model.quantisation), wins)["quantisation"]
    return total


@pytest.mark.parametrize("tau, dead", [(10, 0), (60, 8), (120, 300)])
def test_white_noise_gives_n2_over_tau_whatever_the_dead_time(tau, dead):
    m = n.NoiseModel(density=N)
    assert n.variance(m, n.before_after(tau, dead)) == pytest.approx(N * N / tau, rel=1e-12)
    assert variance_psd(m, n.before_after(tau, dead)) == pytest.approx(N * N / tau, rel=2e-3)


@pytest.mark.parametrize("tau, dead", [(10, 0), (60, 8), (120, 300)])
def test_random_walk_gives_k2_times_dead_time_plus_two_thirds_tau(tau, dead):
    m = n.NoiseModel(random_walk=K)
    assert n.variance(m, n.before_after(tau, dead)) == pytest.approx(K * K * (dead + 2 * tau / 3), rel=1e-9)
    assert variance_psd(m, n.before_after(tau, dead)) == pytest.approx(K * K * (dead + 2 * tau / 3), rel=2e-3)


@pytest.mark.parametrize("tau", [0.1, 1.0, 30.0, 1000.0])
def test_no_dead_time_is_twice_the_allan_variance(tau):
    assert n.adev(n.NoiseModel(density=N), tau)[0] == pytest.approx(N / math.sqrt(2 * tau))
    assert n.adev(n.NoiseModel(random_walk=K), tau)[0] == pytest.approx(K * math.sqrt(tau / 3))
    assert n.adev(n.NoiseModel(quantisation=1e-8), tau)[0] == pytest.approx(math.sqrt(3) * 1e-8 / tau)
    # flicker: the flat floor 0.664·B at every τ (the B of IEEE Std 952)
    assert n.adev(n.NoiseModel(bias_instability=B), tau)[0] == pytest.approx(n.FLICKER_ADEV * B, rel=1e-9)
    assert n.FLICKER_ADEV == pytest.approx(0.664, abs=1e-3)


def test_the_back_design_cancels_a_linear_drift_and_weighs_white_noise_by_three_halves():
    wins = n.before_after_back(60.0, 8.0, 20.0)
    assert sum(w.weight for w in wins) == pytest.approx(0.0, abs=1e-15)
    assert sum(w.weight * w.centre for w in wins) == pytest.approx(0.0, abs=1e-9)  # a ramp gives nothing
    equal = n.before_after_back(60.0, 10.0, 10.0)
    assert [w.weight for w in equal] == pytest.approx([-0.5, 1.0, -0.5])
    assert n.variance(n.NoiseModel(density=N), equal) == pytest.approx(0.75 * N * N / 60.0)


def test_a_filter_that_does_not_sum_to_zero_is_refused():
    with pytest.raises(ValueError):
        n.variance(n.NoiseModel(random_walk=K), (n.Win(0, 1, 1.0),))


models = st.builds(
    n.NoiseModel,
    density=st.floats(0, 5e-6), bias_instability=st.floats(0, 1e-6), random_walk=st.floats(0, 0.2e-6),
    gm_sigma=st.floats(0, 3e-6), gm_tau=st.floats(10, 5000))


@settings(max_examples=25, deadline=None)
@given(models, st.floats(2, 300), st.floats(0, 100), st.floats(0, 100), st.booleans())
def test_the_closed_forms_equal_the_psd_integral(model, tau, d1, d2, back):
    """The fast path (structure functions over the windows, in closed form) against the definition
    σ² = ∫ S(f)|H(f)|² df by quadrature."""
    wins = n.before_after_back(tau, d1, d2) if back else n.before_after(tau, d1)
    fast = n.variance(model, wins)
    slow = variance_psd(model, wins)
    assert fast == pytest.approx(slow, rel=5e-3, abs=1e-22)


def test_terms_split_the_variance_by_noise_kind():
    m = n.NoiseModel(density=N, random_walk=K, gm_sigma=1e-6, gm_tau=600)
    t = n.terms(m, n.before_after(60, 8))
    assert set(t) == {"white", "random_walk", "gauss_markov"} and sum(t.values()) == pytest.approx(
        n.variance(m, n.before_after(60, 8)))
    # a Gauss–Markov drift short against its τ looks like a random walk of K = σ·√(2/τ)
    gm = n.NoiseModel(gm_sigma=1e-6, gm_tau=1e5)
    rw = n.NoiseModel(random_walk=1e-6 * math.sqrt(2 / 1e5))
    assert n.variance(gm, n.before_after(10, 5)) == pytest.approx(n.variance(rw, n.before_after(10, 5)), rel=1e-3)


def test_transfer_of_two_windows_is_the_design_formula():
    f = np.linspace(0.001, 2.0, 50)
    tau, dead = 7.0, 3.0
    T = tau + dead
    want = 4 * np.sin(np.pi * f * T) ** 2 * np.sinc(f * tau) ** 2
    assert transfer2(n.before_after(tau, dead), f) == pytest.approx(want, rel=1e-9, abs=1e-15)


all_terms = st.builds(
    n.NoiseModel,
    density=st.floats(0, 5e-6), bias_instability=st.floats(0, 1e-6), random_walk=st.floats(0, 0.2e-6),
    quantisation=st.floats(0, 1e-6), gm_sigma=st.floats(0, 3e-6), gm_tau=st.floats(0.5, 5000))


@settings(max_examples=200, deadline=None)
@given(all_terms, st.lists(st.floats(0.1, 1e7), min_size=1, max_size=8), st.floats(0, 1e4), st.floats(0, 1e4),
       st.sampled_from(["before-after", "before-after-back"]))
def test_sigma_over_a_grid_of_lengths_is_sigma_at_each(model, taus, d1, d2, design):
    """sigma_grid (numpy over the lengths, the checker's dwell search) against sigma() one length at a time."""
    grid = n.sigma_grid(model, design, taus, d1, d2)
    one = [n.sigma(model, n.before_after(t, d1) if design == "before-after" else n.before_after_back(t, d1, d2))
           for t in taus]
    assert grid.shape == (len(taus),)
    assert grid.tolist() == one  # the same operations in the same order: the same numbers


def test_sigma_over_a_grid_refuses_an_unknown_design():
    with pytest.raises(ValueError):
        n.sigma_grid(n.NoiseModel(density=1e-6), "after-only", [1.0], 0.0)
