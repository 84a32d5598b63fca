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

from tiltlab.reports.analysis import measurements as A
from tiltlab.reports.analysis.samples import Samples

AXES = ("x", "y", "z")
RTOL = 1e-9
EPS = np.finfo(np.float64).eps


def column(kind: str, n: int, rng) -> np.ndarray:
    e = rng.normal(size=n)
    if kind == "white":
        return 0.0025 + 2e-6 * e
    if kind == "walk":
        return -0.99999 + 1e-6 * np.cumsum(e)
    if kind == "quantised":  # 10 µg counts of 2 µg noise: mostly ties
        return 1e-5 * np.round((0.5 + 2e-6 * e) / 1e-5)
    if kind == "step":
        return np.where(np.arange(n) < n // 2, 0.1, 0.1 + 8e-6) + 1e-6 * e
    return np.full(n, 0.25)  # constant: a noise-free quantised output


@st.composite
def runs(draw):
    n = draw(st.integers(1, 2500))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 31)))
    rate = 200.0
    seq = np.arange(n, dtype=np.float64)
    keep = np.ones(n, dtype=bool)
    for _ in range(draw(st.integers(0, 4))):  # lost frames: runs of missing sequence numbers
        a = draw(st.integers(0, max(0, n - 1)))
        keep[a : a + draw(st.integers(1, 30))] = False
    offset = draw(st.sampled_from([0.0, 0.3, 0.999]))
    m = np.zeros((n, 6))
    m[:, 0] = seq
    m[:, 1] = 100.0 + (seq + offset) / rate
    for k in range(3):
        m[:, 2 + k] = column(draw(st.sampled_from(["white", "walk", "quantised", "step", "constant"])), n, rng)
    m[:, 5] = 25.0
    m = m[keep]
    if m.shape[0] > 1 and draw(st.booleans()):  # a sequence number repeated or going back
        j = draw(st.integers(1, m.shape[0] - 1))
        m[j, 0] = m[j - 1, 0] - draw(st.sampled_from([0.0, 1.0, 5.0]))
    span = 100.0 + n / rate
    spans = []
    # a few durations repeated (so that batches of equal length form) and odd ones
    durations = [draw(st.sampled_from([0.0, 0.005, 0.02, 0.5, 1.0, 2.5])) for _ in range(3)]
    for _ in range(draw(st.integers(1, 14))):
        t0 = draw(st.floats(99.0, span + 1.0, allow_nan=False))
        d = draw(st.one_of(st.sampled_from(durations), st.floats(0.0, 6.0, allow_nan=False)))
        spans.append((t0, t0 + d))
    spans += spans[: draw(st.integers(0, 2))]  # the same window twice
    return Samples.from_matrix(m, "test"), spans, draw(st.sampled_from([rate, None]))


def check(fast: A.WindowStats, ref: A.WindowStats, samples: Samples) -> None:
    assert (fast.t0, fast.t1, fast.n, fast.missing, fast.expected_n) == (ref.t0, ref.t1, ref.n, ref.missing,
                                                                         ref.expected_n)
    if ref.n == 0:
        assert fast == ref
        return
    sl = samples.window(ref.t0, ref.t1)
    x = np.asarray(samples.accel[sl])
    tc = np.asarray(samples.t[sl]) - np.mean(samples.t[sl])
    for k, a in enumerate(AXES):
        scale = float(np.max(np.abs(x[:, k])))
        assert abs(fast.mean_g[a] - ref.mean_g[a]) <= 4 * EPS * scale
        const = np.ptp(x[:, k]) == 0.0
        if ref.sigma_g[a] is None:
            assert fast.sigma_g[a] is None
        elif const:
            assert fast.sigma_g[a] == 0.0 and ref.sigma_g[a] <= 8 * EPS * scale
        else:
            assert abs(fast.sigma_g[a] - ref.sigma_g[a]) <= RTOL * ref.sigma_g[a]
            assert fast.block[a] == ref.block[a]
        if ref.drift_g_per_s[a] is None:
            assert fast.drift_g_per_s[a] is None
        else:
            y = x[:, k] - ref.mean_g[a]
            bound = float(np.sum(np.abs(y * tc)) / np.dot(tc, tc))
            assert abs(fast.drift_g_per_s[a] - ref.drift_g_per_s[a]) <= RTOL * bound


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
