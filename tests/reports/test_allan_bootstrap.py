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
