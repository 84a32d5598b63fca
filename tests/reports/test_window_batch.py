"""`measurements.window_stats_many` (windows of equal length stacked and reduced at once, blocking and
AR(1) from one pass of sums) against tests/stats_reference.py `window_stats_reference` (one window at a time, each
estimator from its own sums), on sample series with lost samples, off-grid windows, windows past the
data and empty ones.

Counts (n, missing, expected samples, block lengths) must be equal. Means are the same numpy mean of
the same numbers and must agree to a few ulps. σ agrees to 1e-9 relative (tests/test_stats.py says
why that is float64 rounding with a wide margin). The drift slope is a sum of products of either sign,
so its rounding is relative to Σ|y·t| rather than to the slope itself: a slope near zero can differ in
its last digits by more than 1e-9 of itself while both are rounding of the same sum; the tolerance is
1e-9 of that bound. A window whose samples are all equal has σ = 0 in the batched path and the
reference's rounding residue there (a few ulps of the data).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from stats_reference import window_stats_reference
from window_cases import RTOL, check, runs

from tiltlab.reports.analysis import measurements as A
from tiltlab.reports.analysis.samples import Samples


@settings(max_examples=120, deadline=None)
@given(runs())
def test_batched_windows_equal_one_window_at_a_time(case):
    samples, spans, rate = case
    fast = A.window_stats_many(samples, spans, rate)
    assert len(fast) == len(spans)
    for (t0, t1), f in zip(spans, fast):
        check(f, window_stats_reference(samples, t0, t1, rate), samples)


def test_a_run_analysed_in_batches_equals_the_reference(tmp_path):
    """The whole analysis of a synthetic run: every window as the reference computes it."""
    from tiltlab.reports.analysis.journal import read_run
    from tiltlab.reports.analysis.samples import load_samples
    from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run

    ms = [SynthMeasurement(expected_g={"x": 8e-6, "y": -5e-6, "z": 0.0}, axes=("x", "y"), repeat=1 + i % 3)
          for i in range(9)]
    d = make_run(tmp_path / "run", SynthRun(ms, dwell=3.0, settle=0.5, gap=0.3, seed=4, drop=[(5.0, 5.2)]))
    an = A.analyse(d)
    run, samples = read_run(d), load_samples(d)
    assert len(an.measurements) == 9
    for m in an.measurements:
        for w in (m.before, m.after):
            check(w, window_stats_reference(samples, w.t0, w.t1, an.sample_rate), samples)
    assert math.isfinite(an.measurements[0].results["x"].sigma_g)
    assert run.measurements


@settings(max_examples=150, deadline=None)
@given(st.floats(0.0, 1e5), st.floats(0.5, 600.0), st.floats(0.0, 120.0), st.booleans(),
       st.sampled_from([(2e-6, 0, 0, 0), (0, 1e-7, 0, 0), (0, 0, 3e-8, 0), (1e-6, 2e-7, 1e-8, 1e-7)]))
def test_the_model_sigma_shared_by_repeats_is_the_models(t0, dwell, dead, back, terms):
    """analysis._model_sigma (windows moved to start at 0 and the value shared between repeats of one
    design) against engine/noise.sigma on the journal's absolute times."""
    from tiltlab.engine.model.noise import NoiseModel, sigma, windows_from_spans

    model = NoiseModel(density=terms[0], bias_instability=terms[1], random_walk=terms[2], quantisation=terms[3])
    spans = [(t0, t0 + dwell), (t0 + dwell + dead, t0 + 2 * dwell + dead)]
    weights = [-1.0, 1.0]
    if back:
        spans.append((t0 + 2 * dwell + 2 * dead, t0 + 3 * dwell + 2 * dead))
        weights = [-0.5, 1.0, -0.5]
    wins = windows_from_spans(spans, weights)
    ref = sigma(model, wins)
    assert abs(A._model_sigma(model, wins) - ref) <= RTOL * ref


def test_chunks_and_threads_do_not_change_a_number(monkeypatch):
    """A long run is cut into chunks of consecutive windows, analysed on two threads: the numbers are
    bit for bit those of one chunk on one thread (a window's numbers do not depend on its batch)."""
    rng = np.random.default_rng(8)
    n = 30_000
    m = np.zeros((n, 6))
    m[:, 0] = np.arange(n)
    m[:, 1] = 50.0 + np.arange(n) / 200.0
    m[:, 2:5] = [0.0025, 0.0023, -0.99999] + 1e-6 * np.cumsum(rng.normal(size=(n, 3)), axis=0) * 0.1
    m = np.delete(m, np.arange(7000, 7013), axis=0)  # a lost burst
    s = Samples.from_matrix(m, "test")
    spans = [(50.0 + a, 50.0 + a + d) for a, d in zip(rng.uniform(0, 150, 60), rng.choice([2.0, 5.0, 0.3], 60))]
    monkeypatch.setattr(A, "THREADS", 1)
    one = A.window_stats_many(s, spans, 200.0)
    monkeypatch.setattr(A, "CHUNK_ROWS", 1500)
    monkeypatch.setattr(A, "BATCH_ELEMENTS", 4000)
    monkeypatch.setattr(A, "THREADS", 2)
    many = A.window_stats_many(s, spans, 200.0)
    assert many == one
    for (t0, t1), w in zip(spans, many):
        check(w, window_stats_reference(s, t0, t1, 200.0), s)
