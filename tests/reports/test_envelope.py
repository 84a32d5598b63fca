"""The figures' series reduction: per pixel column the lowest and the highest sample, so a spike keeps
its height (a stride or block means would hide it)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.reports.render.series.envelope import envelope

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(st.lists(finite, min_size=1, max_size=600), st.integers(1, 80))
def test_the_envelope_is_a_subsequence_that_keeps_every_blocks_extremes(values, columns):
    x = np.array(values)
    t = np.arange(x.size, dtype=float)  # the sample index as time: picks are read back from it
    te, xe = envelope(t, x, columns)
    idx = te.astype(int)
    assert np.all(np.diff(idx) > 0)  # in order, each sample at most once
    assert np.array_equal(xe, x[idx])  # real samples, not made-up points
    if x.size <= 2 * columns:
        assert np.array_equal(idx, np.arange(x.size))  # short enough: drawn whole
        return
    assert xe.size <= 2 * columns + 2
    assert idx[0] == 0 and idx[-1] == x.size - 1  # the line spans the whole series
    b = -(-x.size // columns)
    for k in range(0, x.size, b):  # every block's lowest and highest value is drawn
        block = x[k:k + b]
        kept = xe[(idx >= k) & (idx < k + b)]
        assert kept.min() == block.min() and kept.max() == block.max()


def test_a_single_spike_keeps_its_height_where_block_means_flattened_it():
    rng = np.random.default_rng(0)
    x = rng.normal(0.0, 1.0, 200_000)
    x[123_457] = 500.0  # one bad frame
    t = np.arange(x.size) / 200.0
    _, xe = envelope(t, x, 380)
    assert xe.max() == 500.0 and xe.min() == x.min()
    assert xe.size <= 2 * 380 + 2
    # what the figures drew before (3000 block means): the spike at a fraction of its height
    b = -(-x.size // 3000)
    means = x[: (x.size // b) * b].reshape(-1, b).mean(axis=1)
    assert means.max() < 20.0
