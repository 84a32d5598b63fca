"""Sample series and windows for the window statistics' tests (tests/reports/test_window_batch.py,
test_window_blocks.py), and the bounds within which two computations of a window's statistics are
the same numbers.

Counts (n, missing, expected samples, block lengths) must be equal. Means are the same numbers
summed in another order and must agree to a few ulps of the data. σ agrees to 1e-9 relative
(tests/reports/test_stats.py says why that is float64 rounding with a wide margin). The drift slope is
a sum of products of either sign, so its rounding is relative to Σ|y·t| rather than to the slope
itself: a slope near zero can differ in its last digits by more than 1e-9 of itself while both are
rounding of the same sum; the tolerance is 1e-9 of that bound. A window whose samples are all equal
has σ = 0 in the analysis and the reference's rounding residue there (a few ulps of the data).
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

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
