"""A series panel read in blocks (reports/render/series/stream.py) against the span read whole: the
smoothing, the envelopes and the scale bit for bit, each part fed in pieces of random lengths; and
the memory of a long panel, which must not grow with the span."""

from __future__ import annotations

import tracemalloc

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.reports.analysis import measurements as A
from tiltlab.reports.analysis.stats import SmoothingStream, exponential_smoothing
from tiltlab.reports.render import plots
from tiltlab.reports.render.series import stream as series_stream
from tiltlab.reports.render.series import percentile as stream_percentile
from tiltlab.reports.render.series.envelope import EnvelopeStream, envelope
from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run


def cuts(draw, n: int) -> list[int]:
    """Piece boundaries 0 < … < n, some pieces empty-free and of any length."""
    k = draw(st.integers(0, 8))
    return sorted(set(draw(st.lists(st.integers(1, max(1, n - 1)), min_size=k, max_size=k)) + [0, n]))


def series(draw, n: int) -> np.ndarray:
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 31)))
    kind = draw(st.sampled_from(["white", "walk", "quantised", "spike", "constant"]))
    x = {"white": lambda: 0.002 + 2e-6 * rng.normal(size=n),
         "walk": lambda: -1.0 + 1e-6 * np.cumsum(rng.normal(size=n)),
         "quantised": lambda: 1e-5 * np.round(2e-6 * rng.normal(size=n) / 1e-5),
         "spike": lambda: np.where(np.arange(n) == n // 3, 5e-4, 1e-6 * rng.normal(size=n)),
         "constant": lambda: np.full(n, 0.25)}[kind]()
    return x


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_the_smoothing_fed_in_pieces_is_the_smoothing_of_the_whole(data):
    n = data.draw(st.integers(1, 3000))
    x = series(data.draw, n)
    alpha = data.draw(st.sampled_from([1.0, 0.5, 0.03, 1e-3, 1e-5]))  # chunks of 1 to all samples
    s0 = data.draw(st.sampled_from([None, float(x[: max(1, n // 7)].mean())]))
    whole = exponential_smoothing(x, alpha, s0=s0)
    s = SmoothingStream(n, alpha, s0)
    c = cuts(data.draw, n)
    fed = np.concatenate([s.feed(x[a:b]) for a, b in zip(c, c[1:])])
    assert np.array_equal(fed, whole)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_the_envelope_fed_in_pieces_is_the_envelope_of_the_whole(data):
    n = data.draw(st.integers(1, 3000))
    x = series(data.draw, n)
    t = 10.0 + np.arange(n) / 200.0
    columns = data.draw(st.integers(1, 400))
    e = EnvelopeStream(n, columns)
    c = cuts(data.draw, n)
    for a, b in zip(c, c[1:]):
        e.feed(t[a:b], x[a:b])
    te, xe = e.result()
    tw, xw = envelope(t, x, columns)
    assert np.array_equal(te, tw) and np.array_equal(xe, xw)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_the_percentiles_of_blocks_are_numpys(data):
    n = data.draw(st.integers(1, 4000))
    x = series(data.draw, n)
    ref, scale = 0.002, 1e6
    c = cuts(data.draw, n)

    def read():
        for a, b in zip(c, c[1:]):
            yield x[a:b]

    old = stream_percentile.CAP, stream_percentile.BINS
    stream_percentile.CAP, stream_percentile.BINS = data.draw(st.sampled_from([1, 16, 1 << 16])), 8
    try:
        got = stream_percentile.percentile(read, n, (0.5, 99.5), lambda v: (v - ref) * scale)
    finally:
        stream_percentile.CAP, stream_percentile.BINS = old
    want = np.percentile((x - ref) * scale, [0.5, 99.5])
    assert np.array_equal(got, want), (got, want)


def _run(tmp_path, dwell: float, seed: int = 2, drop=()):
    ms = [SynthMeasurement(expected_g={"x": 8e-6, "y": -5e-6, "z": 0.0}, axes=("x", "y"), repeat=1 + i)
          for i in range(2)]
    d = make_run(tmp_path / f"run{dwell:g}", SynthRun(ms, dwell=dwell, settle=0.5, gap=0.3, seed=seed,
                                                      drop=list(drop)))
    return A.analyse(d), A.load_samples(d)


def _whole(samples, m, axis, columns, scale=1e6):
    """What plots._series_panel computed from the span read whole."""
    t, x, s, tau = A.smoothed_series(samples, m, axis)
    r = m.results[axis]
    ref = r.before_g if r.before_g is not None else float(np.mean(x))
    inwin = np.zeros(t.shape, bool)
    for w in (m.before, m.after):
        if w is not None:
            inwin |= (t >= w.t0) & (t <= w.t1)
    raw = ((x[inwin] if inwin.any() else x) - ref) * scale
    smooth = ((s[inwin] if inwin.any() else s) - ref) * scale
    lo, hi = np.percentile(raw, [0.5, 99.5]) if raw.size > 10 else (raw.min(), raw.max())
    return envelope(t, x, columns), envelope(t, s, columns), tau, ref, raw.size, float(lo), float(hi), \
        float(smooth.min()), float(smooth.max())


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 1000), st.sampled_from([7, 64, 1 << 16]), st.sampled_from([1, 50, 1 << 16]),
       st.sampled_from([60, 253, 760]), st.booleans())
def test_a_panel_read_in_blocks_is_the_panel_of_the_span_read_whole(tmp_path_factory, seed, rows, cap, columns,
                                                                    lost):
    an, samples = _run(tmp_path_factory.mktemp("p"), 4.0, seed, [(3.0, 3.4)] if lost else [])
    old = series_stream.BLOCK_ROWS, stream_percentile.CAP
    series_stream.BLOCK_ROWS, stream_percentile.CAP = rows, cap
    try:
        for m in an.measurements:
            for axis in ("x", "y"):
                p = series_stream.panel_series(samples, m, axis, columns, m.results[axis].before_g, 1e6)
                (tw, xw), (ts, sw), tau, ref, size, lo, hi, slo, shi = _whole(samples, m, axis, columns)
                assert np.array_equal(p.raw[0], tw) and np.array_equal(p.raw[1], xw)
                assert np.array_equal(p.smooth[0], ts) and np.array_equal(p.smooth[1], sw)
                assert (p.tau_s, p.ref, p.raw_size, p.raw_lo, p.raw_hi, p.smooth_lo, p.smooth_hi) == (
                    tau, ref, size, lo, hi, slo, shi)
    finally:
        series_stream.BLOCK_ROWS, stream_percentile.CAP = old


def test_a_panel_without_a_before_mean_is_drawn_about_the_spans_mean(tmp_path):
    """The one number not bit for bit: the span's mean, correctly rounded here (series_stream.py)."""
    an, samples = _run(tmp_path, 4.0)
    m = an.measurements[0]
    p = series_stream.panel_series(samples, m, "x", 300, None, 1e6)
    x = np.asarray(samples.accel[samples.window(m.t_start, m.t_end), 0])
    assert abs(p.ref - float(np.mean(x))) <= 4 * np.finfo(float).eps * float(np.max(np.abs(x)))


def test_the_series_figure_holds_a_few_blocks_not_the_span(tmp_path):
    """Two 40 min dwells at 200 Hz: ~1 M samples in each panel's span, 7.7 MB an array. Read whole,
    its copies and temporaries were several times that; read in blocks, the drawing holds about one."""
    an, samples = _run(tmp_path, 2400.0)
    m = an.measurements[0]
    plots.series_figure(samples, [m])  # matplotlib's first use (fonts, caches) is not the panel's
    tracemalloc.start()
    try:
        plots.series_figure(samples, [m])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 12e6, f"{peak / 1e6:.1f} MB"
