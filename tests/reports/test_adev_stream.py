"""The overlapping ADEV read in blocks (reports/analysis/adev/stream.py) against allantools.oadev of the
same column whole, and the memory the noise analysis of a hold takes, which must not grow with it."""

from __future__ import annotations

import tracemalloc

import allantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.reports.analysis import allan
from tiltlab.reports.analysis.adev import stream as adev_stream
from tiltlab.reports.analysis.allan import analyse_windows
from tiltlab.reports.analysis.samples import load_samples, write_rec

# The phase is the same running sum as allantools' np.cumsum (same additions, same order), so what
# differs is the mean's rounding (a constant offset of a few ulp, cancelled by the second difference
# up to the phase's rounding, eps·√N relative) and the order the squares are summed in: well under
# 1e-9 for the lengths drawn here (and at 10^8 samples).
RTOL = 1e-9


@st.composite
def holds(draw):
    n = draw(st.integers(16, 3000))
    seed = draw(st.integers(0, 2**32 - 1))
    offset = draw(st.floats(-2.0, 2.0))
    white = draw(st.floats(1e-6, 1.0))
    walk = draw(st.sampled_from([0.0, 1e-4, 1e-2])) * white
    cols = draw(st.integers(1, 3))
    rng = np.random.default_rng(seed)
    y = offset + white * rng.standard_normal((n, cols)) + np.cumsum(walk * rng.standard_normal((n, cols)), axis=0)
    return y


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
@settings(max_examples=200, deadline=None)
@given(holds(), st.sampled_from([1, 2, 4, 8, 64]), st.sampled_from([1, 2, 8, 32, 1024]), st.floats(1.0, 1000.0),
       st.integers(0, 7))
def test_streamed_oadev_is_allantools_oadev(y, block_rows, lookback_blocks, rate, start):
    """Every block size against every look-back: lags inside a block, in the blocks kept, and
    rebuilt from the carries; windows starting at any row, ending in a partial block."""
    n = y.shape[0] - start
    got = adev_stream.oadev_octave(y, start, y.shape[0], rate, block_rows=block_rows,
                                   lookback_rows=block_rows * lookback_blocks)
    for c in range(y.shape[1]):
        taus, dev, _err, ns = allantools.oadev(np.array(y[start:, c]), rate=rate, data_type="freq", taus="octave")
        keep = taus <= n / rate / 4.0
        t, d, k = got[c]
        np.testing.assert_array_equal(t, taus[keep])
        np.testing.assert_array_equal(k, ns[keep])
        np.testing.assert_allclose(d, dev[keep], rtol=RTOL, atol=0)


def test_a_short_or_non_finite_hold_has_no_adev():
    assert len(adev_stream.oadev_octave(np.ones((3, 2)), 0, 3, 1.0)[0][0]) == 0
    y = np.random.default_rng(0).standard_normal((100, 1))
    y[50, 0] = np.nan
    assert len(adev_stream.oadev_octave(y, 0, 100, 1.0)[0][0]) == 0


def test_block_sizes_must_be_powers_of_two():
    import pytest

    with pytest.raises(ValueError):
        adev_stream.oadev_octave(np.ones((100, 1)), 0, 100, 1.0, block_rows=3)


def test_the_noise_analysis_of_a_hold_takes_memory_of_blocks_not_of_the_hold(tmp_path, monkeypatch):
    """A 400,000-sample hold of a samples.rec: allantools' phase and temporaries of one axis alone
    are 3.2 MB each; read in blocks (of 2^12 rows, 2^14 kept) the analysis holds a few blocks."""
    n, rate = 400_000, 200.0
    rng = np.random.default_rng(2)
    write_rec(tmp_path, np.arange(n), 1.0 + np.arange(n) / rate,
              [0.001, 0.002, -1.0] + 2e-6 * rng.normal(size=(n, 3)), np.full(n, 25.0))
    s = load_samples(tmp_path)
    monkeypatch.setattr(adev_stream, "BLOCK_ROWS", 1 << 12)
    monkeypatch.setattr(adev_stream, "LOOKBACK_ROWS", 1 << 14)
    monkeypatch.setattr(allan, "DRAW_CHUNK", 2)  # the bootstrap's series, a few MB whatever the hold
    windows = [{"phase": "noise", "measurement": None, "t0": 1.0, "t1": 1.0 + (n - 1) / rate}]
    tracemalloc.start()
    try:
        out = analyse_windows(s, windows, rate)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert set(out) == {"x", "y", "z"}
    assert out["z"].n_samples == n
    assert peak < 2.5e6, f"{peak / 1e6:.1f} MB"
