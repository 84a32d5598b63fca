"""A time-series panel's lines read from the samples in blocks, reduced as they are read.

A panel shows a measurement's span, its raw output and its primary smoothing each reduced to a
min/max envelope per pixel column (envelope.py), scaled to the central 99 % of the raw output in
its windows (plots.series_limits). Read whole, a span of two 1 h dwells is ~1.4 M samples and
several copies of it while drawing; here the span is read BLOCK_ROWS rows at a time from the
memory-mapped sample file, each block smoothed (stats.SmoothingStream), reduced (EnvelopeStream) and
its pages given back (resident.release_rows), and the percentiles found in a few more passes over
the windows (stream_percentile.py). Everything drawn is what the whole span gives, bit for bit —
smoothing, envelopes and scale (tests/reports/test_series_stream.py) — except the reference of a
panel whose before window has no mean: the span's mean, here math.fsum's correctly rounded one
where np.mean of the whole span rounds its pairwise sums, which moves the drawn curve by no more
than a few ulps of the output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiltlab.engine.lang.signals import AXES
from tiltlab.reports.analysis.measurements import smoothing_of
from tiltlab.reports.analysis.resident import release_rows
from tiltlab.reports.analysis.stats import SmoothingStream
from tiltlab.reports.render.series import percentile as stream_percentile
from tiltlab.reports.render.series.envelope import EnvelopeStream

BLOCK_ROWS = 1 << 16  # rows of the span read at a time: 0.5 MB of each array
PERCENTILES = (0.5, 99.5)  # of the raw output in the windows: the panel's scale (plots.series_limits)


@dataclass
class PanelSeries:
    n: int  # samples in the span
    t_first: float | None  # s, the span's first sample
    tau_s: float
    ref: float | None  # g, what the panel subtracts (the before mean, else the span's mean)
    raw: tuple[np.ndarray, np.ndarray]  # (t s, output g): the envelope of the raw output
    smooth: tuple[np.ndarray, np.ndarray]  # the envelope of the primary smoothing
    raw_size: int  # samples the scale is taken from (the windows', else the span's)
    raw_lo: float | None  # of (output − ref)·scale there: the percentiles, or min and max of 10 or fewer
    raw_hi: float | None
    smooth_lo: float | None  # of (smoothing − ref)·scale there: min and max
    smooth_hi: float | None


def _pieces(r0: int, r1: int):
    for a in range(r0, r1, BLOCK_ROWS):
        yield a, min(a + BLOCK_ROWS, r1)


def _ranges(samples, m, i0: int, i1: int) -> list[tuple[int, int]]:
    """Rows of the span inside the before and after windows, merged; the whole span where none are."""
    out = []
    for w in (m.before, m.after):
        if w is not None:
            sl = samples.window(w.t0, w.t1)
            a, b = max(i0, sl.start), min(i1, sl.stop)
            if b > a:
                out.append((a, b))
    out.sort()
    merged: list[tuple[int, int]] = []
    for a, b in out:
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged or [(i0, i1)]


def panel_series(samples, m, axis: str, columns: int, ref: float | None, scale: float) -> PanelSeries:
    """The lines and scale of one panel (plots._series_panel) of measurement m's axis, `columns`
    pixel columns wide; `ref` None: the span's mean."""
    sl, tau_s, alpha, k = smoothing_of(samples, m)
    i0, i1 = sl.start, sl.stop
    n = i1 - i0
    if n == 0:
        e = (np.empty(0), np.empty(0))
        return PanelSeries(0, None, tau_s, ref, e, e, 0, None, None, None, None)
    col = AXES.index(axis)
    arrays = (samples.t, samples.accel)
    t_all, x_all = samples.t, samples.accel[:, col]
    if ref is None:
        parts = []
        for a, b in _pieces(i0, i1):
            parts.append(float(np.asarray(x_all[a:b], dtype=np.float64).sum()))
            release_rows(arrays, a, b)
        ref = math.fsum(parts) / n
    s0 = float(np.asarray(x_all[i0:i1][:k], dtype=np.float64).mean())  # as smoothed_series starts it
    smoother = SmoothingStream(n, alpha, s0)
    raw_env, smooth_env = EnvelopeStream(n, columns), EnvelopeStream(n, columns)
    ranges = _ranges(samples, m, i0, i1)
    smin, smax = math.inf, -math.inf
    for a, b in _pieces(i0, i1):
        t = np.asarray(t_all[a:b], dtype=np.float64)
        x = np.asarray(x_all[a:b], dtype=np.float64)
        s = smoother.feed(x)
        raw_env.feed(t, x)
        smooth_env.feed(t, s)
        for r0, r1 in ranges:
            lo, hi = max(a, r0), min(b, r1)
            if hi > lo:
                smin, smax = min(smin, float(s[lo - a : hi - a].min())), max(smax, float(s[lo - a : hi - a].max()))
        release_rows(arrays, a, b)

    def f(v):
        return (np.asarray(v, dtype=np.float64) - ref) * scale

    def read():
        for r0, r1 in ranges:
            for a, b in _pieces(r0, r1):
                yield np.asarray(x_all[a:b], dtype=np.float64)
                release_rows(arrays, a, b)

    size = sum(b - a for a, b in ranges)
    if size > 10:
        lo, hi = (float(v) for v in stream_percentile.percentile(read, size, PERCENTILES, f))
    else:
        x = np.concatenate(list(read()))
        lo, hi = float(f(x.min())), float(f(x.max()))
    return PanelSeries(n, float(t_all[i0]), tau_s, ref, raw_env.result(), smooth_env.result(), size, lo, hi,
                       float(f(smin)), float(f(smax)))
