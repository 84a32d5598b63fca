"""The Allan fit's bootstrap (reports/analysis/allan.py): series drawn from a noise model
(reports/analysis/adev/draw.py) show that model's ADEV, and the draws of the ADEV carry the
correlation of overlapping estimates between neighbouring τ, which independent χ² draws do not."""

from __future__ import annotations

import numpy as np
import pytest

from tiltlab.engine.model.noise import NoiseModel, adev
from tiltlab.reports.analysis import allan
from tiltlab.reports.analysis.adev.stream import oadev_octave
from tiltlab.reports.analysis.adev.draw import series


@pytest.mark.parametrize("model", [NoiseModel(density=2e-6), NoiseModel(random_walk=1e-7),
                                   NoiseModel(gm_sigma=2e-6, gm_tau=60.0), NoiseModel(bias_instability=1e-6),
                                   NoiseModel(quantisation=1e-7)], ids=["white", "walk", "gm", "flicker", "quant"])
def test_a_drawn_series_shows_its_models_adev(model):
    rng = np.random.default_rng(5)
    rate, n = 20.0, 1 << 16
    ratios = []
    for _ in range(8):
        t, d, _n = oadev_octave(series(model, n, rate, rng)[:, None], 0, n, rate)[0]
        ratios.append(d / adev(model, t))
    mid = np.mean(ratios, axis=0)[2:9]  # past the first τ's discretisation, short of the long τ's scatter
    assert np.all(np.abs(mid - 1.0) < 0.05), mid


def test_bootstrap_draws_are_correlated_between_neighbouring_tau_and_scatter_as_their_edf():
    import allantools

    model = NoiseModel(density=2e-6)
    rate, n = 20.0, 20 * 3600
    taus = np.array([2.0 ** k / rate for k in range(3, 14)])
    avar = adev(model, taus) ** 2
    edf = np.array([allan._edf(allantools, 0, t, rate, n) for t in taus])
    d = allan._draws(taus, model, n, rate, edf, avar, 200) / avar
    r = np.corrcoef(np.log(d[:, 4:8]).T)
    assert min(r[i, i + 1] for i in range(3)) > 0.3  # overlapping estimates at τ and 2τ share data
    # the relative scatter of each point is that its degrees of freedom give (within the draws' own
    # scatter), never less; the hold is drawn at its rate divided by D (allan.SIM_ROWS samples), and the
    # first two octaves at or past D are estimated from fewer overlaps there, so drawn wider
    sd, want = d.std(axis=0)[:8], np.sqrt(2.0 / edf[:8])
    d_ = 1
    while n // d_ > allan.SIM_ROWS:
        d_ *= 2
    m = np.rint(taus[:8] * rate)
    exact = (m < d_) | (m >= 4 * d_)
    assert 1 < d_ and exact.sum() >= 5
    assert np.all(sd > 0.85 * want), sd / want
    assert np.allclose(sd[exact], want[exact], rtol=0.3), sd / want


def test_the_gauss_markov_intervals_upper_ends_are_values_whose_draws_reach_down_to_the_estimate(monkeypatch):
    """The 68.3 % interval of σ_GM and T is the set of values whose draws would hold the estimate between
    their 15.9 and 84.1 % points: drawn with both at their upper ends, about 15.9 % of the refits come
    out at or below the estimate. Taken from the spread at the centre alone, the ends sat too close to
    the estimate (the spread grows with T) and held the truth in 11 and 10 of 20 bench holds."""
    from scipy.signal import lfilter

    rate, n = 20.0, 20 * 3600 * 4
    rng = np.random.default_rng(116)
    phi = np.exp(-1.0 / (rate * 600.0))
    e = 2e-6 * np.sqrt(1.0 - phi * phi) * rng.standard_normal(n)
    x = 2e-6 * np.sqrt(rate / 2) * rng.standard_normal(n) + lfilter([1.0], [1.0, -phi], e)
    a = allan.analyse_axis("x", x, rate)
    assert a.gauss_markov_sigma_g is not None
    (_, s_hi), (_, t_hi) = a.interval["gauss_markov_sigma_g"], a.interval["gauss_markov_tau_s"]
    at_ends = NoiseModel(density=a.white_density_g_rtHz, random_walk=a.random_walk_g_rts or 0.0, gm_sigma=s_hi,
                         gm_tau=t_hi)
    taus, edf = np.array(a.tau_s), np.array(a.edf)
    monkeypatch.setattr(allan, "BOOTSTRAP_SEED", 7)  # draws of their own, not the interval's
    draws = allan._draws(taus, at_ends, n, rate, edf, adev(at_ends, taus) ** 2, 100)
    grid = allan._gm_grid(taus)
    refits = [allan._fit(taus, v, np.sqrt(edf / 2.0), allan.TERMS[1:], True, grid) for v in draws]
    below_s = np.mean([r["gauss_markov_sigma_g"] <= a.gauss_markov_sigma_g for r in refits])
    below_t = np.mean([r["gauss_markov_tau_s"] <= a.gauss_markov_tau_s for r in refits])
    assert below_s <= 0.3 and below_t <= 0.3, (below_s, below_t)
