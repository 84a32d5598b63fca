"""A window read in blocks (reports/analysis/window_blocks.py) against the same window stacked whole
(measurements.py `_batch`) and against the reference one window at a time, within the bounds of
tests/window_cases.py `check` (the same order of magnitude of rounding: only the order of the sums
differs); and the memory it takes, which must not grow with the window."""

from __future__ import annotations

import tracemalloc

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from stats_reference import window_stats_reference
from window_cases import check, runs

from tiltlab.reports.analysis import measurements as A
from tiltlab.reports.analysis import window_blocks
from tiltlab.reports.analysis.samples import Samples, load_samples, write_rec


@settings(max_examples=150, deadline=None)
@given(runs(), st.sampled_from([2, 4, 8, 16, 64, 256]))
def test_a_window_read_in_blocks_is_the_window_stacked_whole(case, block_rows):
    samples, spans, rate = case
    whole = A.window_stats_many(samples, spans, rate)
    old = window_blocks.LONG_ROWS, window_blocks.BLOCK_ROWS
    window_blocks.LONG_ROWS, window_blocks.BLOCK_ROWS = 1, block_rows
    try:
        blocks = A.window_stats_many(samples, spans, rate)
    finally:
        window_blocks.LONG_ROWS, window_blocks.BLOCK_ROWS = old
    for (t0, t1), b, w in zip(spans, blocks, whole):
        check(b, w, samples)
        check(b, window_stats_reference(samples, t0, t1, rate), samples)


def test_blocks_are_aligned_on_the_window_start_whatever_the_row(monkeypatch):
    """Windows starting at odd rows, of lengths just around powers of two: the blocking levels' block
    sums are those of the whole window, so the chosen level is the same."""
    rng = np.random.default_rng(3)
    n = 9000
    m = np.zeros((n, 6))
    m[:, 0] = np.arange(n)
    m[:, 1] = 10.0 + np.arange(n) / 200.0
    m[:, 2:5] = 1e-6 * np.cumsum(rng.normal(size=(n, 3)), axis=0) + [0.001, -0.002, -1.0]
    s = Samples.from_matrix(m, "test")
    spans = [(10.0 + a / 200.0, 10.0 + (a + k - 1) / 200.0) for a in (1, 7, 333) for k in (255, 256, 257, 4097)]
    monkeypatch.setattr(A, "THREADS", 1)
    whole = A.window_stats_many(s, spans, 200.0)
    monkeypatch.setattr(window_blocks, "LONG_ROWS", 100)
    monkeypatch.setattr(window_blocks, "BLOCK_ROWS", 64)
    blocks = A.window_stats_many(s, spans, 200.0)
    for b, w in zip(blocks, whole):
        check(b, w, s)
        assert b.block == w.block


def _peak_bytes(samples, spans) -> int:
    tracemalloc.start()
    try:
        A.window_stats_many(samples, spans, 200.0)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_long_window_takes_memory_of_a_block_not_of_the_window(tmp_path, monkeypatch):
    """A window of 600,000 samples of a samples.rec: stacked whole, its accelerations, times and
    sequence numbers alone are 24 MB; read in blocks the analysis holds a few blocks."""
    n = 600_000
    rng = np.random.default_rng(1)
    write_rec(tmp_path, np.arange(n), 1.0 + np.arange(n) / 200.0,
              [0.001, 0.002, -1.0] + 2e-6 * rng.normal(size=(n, 3)), np.full(n, 25.0))
    s = load_samples(tmp_path)
    monkeypatch.setattr(A, "THREADS", 1)
    peak = _peak_bytes(s, [(1.0, 1.0 + (n - 1) / 200.0)])
    assert peak < 8e6, f"{peak / 1e6:.1f} MB"



def _level(z: np.ndarray, k: int) -> np.ndarray:
    """Level k's block sums of the whole rows, as stats.window_sems makes them."""
    for _ in range(k):
        if z.shape[1] % 2:
            z = z[:, :-1]
        z = z[:, 0::2] + z[:, 1::2]
    return z


@settings(max_examples=100, deadline=None)
@given(st.integers(2, 3000), st.integers(0, 2 ** 31), st.sampled_from([2, 4, 8]), st.integers(0, 5),
       st.sampled_from([8, 64]))
def test_a_level_is_found_flat_in_blocks_where_it_is_flat_whole(n, seed, period, k, block_rows):
    """Counts repeating with a period: every block sum of a level at or above the period is the
    same number, which the blocks must find as the whole rows do (stats.py then takes the level's
    variance as none, not as its rounding residue)."""
    rng = np.random.default_rng(seed)
    a = float(rng.uniform(-1, 1))
    pattern = rng.choice([a, a + float(10 ** rng.uniform(-7, -2))], size=period)
    x = np.tile(pattern, n // period + 1)[:n]
    accel = np.column_stack([x, x * 3.0, rng.normal(size=n)])
    mean = accel.mean(axis=0)
    z = _level(np.ascontiguousarray((accel - mean).T), k)
    if z.shape[1] == 0 or k >= block_rows.bit_length() - 1:
        return
    got = window_blocks._flat_level(accel, (), 0, n, block_rows, k, mean)
    assert got.tolist() == (z.max(axis=1) == z.min(axis=1)).tolist()
