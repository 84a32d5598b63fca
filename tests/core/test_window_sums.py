"""A window kept as running sums reports what concatenating all its batches reported.

The reference below is the window's arithmetic as it was before the running sums: every batch
kept, concatenated at the window's end, masked, averaged. Counts, sequence numbers and losses must
come out exactly equal; the mean to within the rounding of the two summation orders.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tiltlab.engine.core.run import window_sums
from tiltlab.engine.core.run.executor import Window
from tiltlab.engine.model.window_samples import expected_samples, lost_samples


def reference(chunks, t0_us, t1_us, rate):
    """(n, mean, first_seq, last_seq, missing) from all batches at once."""
    n, mean, first_seq, last_seq, missing = 0, np.full(3, np.nan), None, None, 0
    if chunks:
        t = np.concatenate([c[0] for c in chunks])
        seq = np.concatenate([c[1] for c in chunks])
        accel = np.concatenate([c[2] for c in chunks])
        t_us = np.rint(t * 1e6).astype(np.int64)
        m = (t_us >= t0_us) & (t_us <= t1_us)
        n = int(m.sum())
        if n:
            mean = accel[m].mean(axis=0)
            idx = np.flatnonzero(m)
            first, last = int(idx[0]), int(idx[-1])
            first_seq, last_seq = int(seq[first]), int(seq[last])
            missing = lost_samples(seq[first:last + 1], int(t_us[first]), int(t_us[last]),
                                   int(seq[first - 1]) if first > 0 else None,
                                   int(seq[last + 1]) if last < len(seq) - 1 else None, t0_us, t1_us, rate)
    if not n:
        missing = expected_samples((t1_us - t0_us) / 1e6, rate) if rate else 0
    return n, mean, first_seq, last_seq, missing


@st.composite
def streams(draw):
    """Batches as an IMU delivers them: times mostly on a grid (sometimes jittered or stepping
    back), sequence numbers mostly +1 (sometimes repeated, skipping or restarting)."""
    rate = draw(st.sampled_from([0.0, 100.0, 200.0, 1000.0]))
    dt_us = 1e6 / (rate or 200.0)
    n_chunks = draw(st.integers(0, 12))
    scale = draw(st.sampled_from([1.0, 1e-3, 1e3]))
    start = draw(st.integers(0, 10_000)) * 1.0
    t, seq, chunks = start, draw(st.integers(0, 2**31)), []
    for _ in range(n_chunks):
        k = draw(st.integers(0, 40))
        ts, ss = [], []
        for _ in range(k):
            t += dt_us * draw(st.sampled_from([1, 1, 1, 1, 2, 0.5, -1])) + draw(st.sampled_from([0, 0, 0.3, -0.4]))
            seq += draw(st.sampled_from([1, 1, 1, 1, 1, 0, 2, 5, -7]))
            ts.append(t / 1e6)
            ss.append(seq)
        accel = np.asarray(draw(st.lists(st.floats(-2.0, 2.0), min_size=3 * k, max_size=3 * k)),
                           dtype=float).reshape(k, 3) * scale
        dtype = np.int64 if min(ss, default=0) < 0 else draw(st.sampled_from([np.uint32, np.int64]))
        chunks.append((np.asarray(ts, dtype=float), np.asarray(ss, dtype=dtype), accel))
    # The window somewhere over the stream, its edges on, between or off the samples' grid.
    t0_us = int(start + draw(st.integers(-10, 400)) * dt_us / 2) + draw(st.integers(-1, 1))
    t1_us = t0_us + int(draw(st.integers(0, 400)) * dt_us / 2) + draw(st.integers(-1, 3))
    return chunks, t0_us, t1_us, rate


def check_equal(chunks, t0_us, t1_us, rate):
    w = Window(t0_us, t1_us, rate)
    for c in chunks:
        w.add(c)
    w.finish()
    n, mean, first_seq, last_seq, missing = reference(chunks, t0_us, t1_us, rate)
    assert (w.n, w.first_seq, w.last_seq, w.missing) == (n, first_seq, last_seq, missing)
    if not n:
        assert np.isnan(w.mean()).all()
        return
    # Bound of pairwise summation (numpy's, blocks of 8×16) on each side, relative to the mean of |x|.
    t_us = np.rint(np.concatenate([c[0] for c in chunks]) * 1e6)
    inside = np.concatenate([c[2] for c in chunks])[(t_us >= t0_us) & (t_us <= t1_us)]
    tol = 2 * (16 + math.log2(n)) * np.finfo(float).eps * np.abs(inside).mean(axis=0)
    np.testing.assert_array_less(np.abs(w.mean() - mean), tol + 1e-300)


def one_per_batch(times_us, seqs):
    return [(np.array([t / 1e6]), np.array([q]), np.full((1, 3), 0.5)) for t, q in zip(times_us, seqs)]


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
@settings(max_examples=300, deadline=None)
@given(streams(), st.sampled_from([1, 2, 3, 7, 4096]))
# The window opens in a time gap with no seq gap (no loss at the lead), the sample before it in an
# earlier fold; and closes in one, the sample after it in a later fold (no loss at the trail).
@example((one_per_batch([0, 5000, 15000, 20000], [0, 1, 2, 3]), 6000, 20000, 200.0), 1)
@example((one_per_batch([0, 5000, 15000, 20000], [0, 1, 2, 3]), 0, 14000, 200.0), 1)
@example((one_per_batch([0, 5000, 15000, 20000], [0, 1, 2, 3]), 0, 14000, 200.0), 2)
def test_running_sums_equal_the_concatenated_window(stream, fold):
    chunks, t0_us, t1_us, rate = stream
    old = window_sums.FOLD
    window_sums.FOLD = fold  # small folds put the window's edges and gaps across fold boundaries
    try:
        check_equal(chunks, t0_us, t1_us, rate)
    finally:
        window_sums.FOLD = old


def test_a_long_window_holds_no_more_than_one_fold_of_samples():
    # 2000 s at 200 Hz in 10 ms scans: before the running sums the window kept all 400 000 samples.
    w = Window(0, 1_999_995_000, 200.0)
    t = np.array([0.0, 0.005])
    seq = np.array([0, 1], dtype=np.uint32)
    accel = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    held = 0
    for i in range(200_000):
        w.add((t + i * 0.01, seq + 2 * i, accel))
        held = max(held, w.sums.pending_n)
    assert held < window_sums.FOLD
    w.finish()
    assert w.n == 400_000 and w.missing == 0 and (w.first_seq, w.last_seq) == (0, 399_999)
    assert w.mean().tolist() == [0.0, 0.0, 1.0]


def rebatch(chunks, cuts):
    """The same samples in other batches: cut the concatenated stream at the sorted indices `cuts`."""
    if not chunks:
        return []
    t = np.concatenate([c[0] for c in chunks])
    seq = np.concatenate([c[1] for c in chunks])
    accel = np.concatenate([c[2] for c in chunks])
    edges = [0, *sorted({min(c, len(seq)) for c in cuts}), len(seq)]
    return [(t[a:b], seq[a:b], accel[a:b]) for a, b in zip(edges, edges[1:])]


@settings(max_examples=200, deadline=None)
@given(streams(), st.lists(st.integers(0, 500), max_size=30), st.sampled_from([1, 3, 8, 4096]))
def test_the_mean_is_the_same_bit_for_bit_however_the_stream_is_batched(stream, cuts, fold):
    """One batch per scan or one per run of skipped scans (runtime.Executor._quiet_scans): the
    window reports the same, to the last bit of its mean."""
    chunks, t0_us, t1_us, rate = stream
    old = window_sums.FOLD
    window_sums.FOLD = fold
    try:
        results = []
        for batches in (chunks, rebatch(chunks, cuts), rebatch(chunks, [])):
            w = Window(t0_us, t1_us, rate)
            for c in batches:
                w.add(c)
            w.finish()
            results.append((w.n, w.first_seq, w.last_seq, w.missing, w.mean().tobytes()))
    finally:
        window_sums.FOLD = old
    assert results[0] == results[1] == results[2]
