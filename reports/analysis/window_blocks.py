"""One window too long to hold, reduced from blocks of its rows read one after the other.

measurements.py `window_stats_many` stacks a window's accelerations, times and sequence numbers
whole (`_batch`): with a day-long hold that is gigabytes. A window longer than LONG_ROWS is read
here instead, BLOCK_ROWS rows at a time from the memory-mapped sample file, each block's pages given
back once read (resident.release_rows), in two passes:

1. the means of the accelerations and of the times (each as the first sample plus the exact sum,
   math.fsum, of the blocks' sums of the deviations from it), and the sequence numbers' gaps;
2. the rows centred on those means: the drift's sums, and the sums of every blocking level's block
   sums that stats.window_sems takes (S, Q, C and the ends; whether a level's block sums are all
   equal, which window_sems asks only of a level whose variance is near none, by one more pass
   then). BLOCK_ROWS is a
   power of two, 2^p, and the blocks start at multiples of it from the window's start, so every
   block sum of a level up to p lies inside one block and is the same sum of the same numbers as
   window_sems makes of the whole row; C carries each level's last block sum into the next block.
   The one block sum per block of level p is kept (n / 2^p numbers) and the deeper levels are taken
   from those in one piece, as window_sems does.

The estimates then come from stats.sems_from_level_sums, the arithmetic window_sems ends with. What
differs from the window stacked whole is only the order the sums are added in (float64 rounding):
tests/reports/test_window_blocks.py holds the two equal within the bounds of
tests/reports/test_window_batch.py, and the counts, blocking levels and sequence losses exactly.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.reports.analysis.resident import release_rows
from tiltlab.reports.analysis.stats import level_lengths, sems_from_level_sums

BLOCK_ROWS = 1 << 16  # rows read at a time: 3 MB of sample records, 1.5 MB of accelerations
LONG_ROWS = 1 << 18  # a window of more samples is read in blocks; shorter ones are stacked whole
MIN_BLOCKS = 8  # stats.window_sems' default


def _centred(accel, r0: int, r1: int, about: np.ndarray) -> np.ndarray:
    """Rows r0 … r1-1 of the accelerations less `about` (3,), as a C-ordered (3, L) array: one pass
    over the records, the subtraction writing the transposed copy."""
    return np.subtract(np.asarray(accel[r0:r1], dtype=np.float64).T, about[:, None], order="C")


def long_window(t, seq, accel, i: int, n: int, *, block_rows: int | None = None,
                min_blocks: int = MIN_BLOCKS) -> dict:
    """The reductions `_batch` makes of one window of n samples starting at row i of the arrays
    (views of one sample file): means (3,), slopes (3,) and the slopes' denominator, window_sems'
    (sems, blocks, ar_sems, n_eff) each (3,), seq's first and last value and the samples lost inside
    (seq gaps beyond 1)."""
    B = int(block_rows or BLOCK_ROWS)
    p = B.bit_length() - 1
    if B != 1 << p or n < 2:
        raise ValueError(f"block_rows must be a power of two and the window at least 2 samples ({B}, {n})")
    arrays = (t, seq, accel)
    # pass 1: means, and seq's gaps
    x0 = np.array(accel[i], dtype=np.float64)
    tt0 = float(t[i])
    dx, dt = [], []
    rising, gaps, prev_q = True, 0, None
    for r in range(i, i + n, B):
        e = min(r + B, i + n)
        tb, qb = np.asarray(t[r:e], dtype=np.float64), np.asarray(seq[r:e]).astype(np.int64)
        dx.append(_centred(accel, r, e, x0).sum(axis=1))
        dt.append(float((tb - tt0).sum()))
        steps = np.diff(qb) if prev_q is None else np.diff(np.concatenate(([prev_q], qb)))
        rising = rising and bool((steps > 0).all())
        gaps += int(np.maximum(steps - 1, 0).sum())
        prev_q = int(qb[-1])
        release_rows(arrays, r, e)
    mean = np.array([x0[k] + math.fsum(d[k] for d in dx) / n for k in range(3)])
    tmean = tt0 + math.fsum(dt) / n
    q_first, q_last = int(seq[i]), int(seq[i + n - 1])
    inner = q_last - q_first - (n - 1) if rising else gaps
    # pass 2: the drift's sums and the blocking levels' sums of the centred rows
    ns = level_lengths(n, min_blocks)
    near = [k for k in range(min(p, len(ns)))]  # levels whose block sums lie inside one block
    S = [[] for _ in near]
    Q = [[] for _ in near]
    C = [[] for _ in near]
    first = [None for _ in near]
    last = [None for _ in near]
    deep = []  # level p's block sums, one per whole block
    num, den = [], []
    for r in range(i, i + n, B):
        e = min(r + B, i + n)
        z = _centred(accel, r, e, mean)
        tc = np.asarray(t[r:e], dtype=np.float64) - tmean
        num.append(np.einsum("an,n->a", z, tc))
        den.append(float(np.dot(tc, tc)))
        for k in near:
            m = z.shape[1]
            if m == 0:
                break
            S[k].append(z.sum(axis=1))
            Q[k].append(np.einsum("ij,ij->i", z, z))
            C[k].append(np.einsum("ij,ij->i", z[:, :-1], z[:, 1:]))
            if last[k] is not None:
                C[k].append(last[k] * z[:, 0])
            else:
                first[k] = z[:, 0].copy()
            last[k] = z[:, m - 1].copy()
            if k + 1 == len(ns):
                break
            if m % 2:
                z = z[:, :-1]
            z = z[:, 0::2] + z[:, 1::2]
        else:
            if z.shape[1]:
                deep.append(z)
        release_rows(arrays, r, e)

    def total(parts):
        return np.array([math.fsum(v[a] for v in parts) for a in range(3)])

    sums = [(total(S[k]), total(Q[k]), total(C[k]), first[k] + last[k]) for k in near]
    flats: list = [None] * len(near)  # a level inside the blocks is looked at only where asked (rare)
    if len(ns) > len(near):  # levels p and deeper, from level p's block sums in one piece
        z = np.concatenate(deep, axis=1)
        for k in range(len(near), len(ns)):
            m = z.shape[1]
            assert m == ns[k]
            sums.append((z.sum(axis=1), np.einsum("ij,ij->i", z, z), np.einsum("ij,ij->i", z[:, :-1], z[:, 1:]),
                         z[:, 0] + z[:, m - 1]))
            flats.append(z.max(axis=1) == z.min(axis=1))
            if m % 2:
                z = z[:, :-1]
            z = z[:, 0::2] + z[:, 1::2]
    S_, Q_, C_, E_ = (np.array(a) for a in zip(*sums))

    def flat(k: int, row: int) -> bool:
        if flats[k] is None:
            flats[k] = _flat_level(accel, arrays, i, n, B, k, mean)
        return bool(flats[k][row])

    sems, blocks, ar_sems, n_eff = sems_from_level_sums(S_, Q_, C_, E_, ns, n, flat, min_blocks)
    denom = math.fsum(den)
    with np.errstate(divide="ignore", invalid="ignore"):
        slopes = total(num) / denom
    return {"means": mean, "slopes": slopes, "denom": denom, "sems": sems, "blocks": blocks, "ar_sems": ar_sems,
            "n_eff": n_eff, "q_first": q_first, "q_last": q_last, "inner": inner}


def _flat_level(accel, arrays, i: int, n: int, B: int, k: int, mean: np.ndarray) -> np.ndarray:
    """Per axis, whether level k's block sums (k below the block's power of two) are all equal: one
    more pass, made only for a level whose variance the sums leave in doubt (stats.py says when)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for r in range(i, i + n, B):
        e = min(r + B, i + n)
        z = _centred(accel, r, e, mean)
        for _ in range(k):
            if z.shape[1] % 2:
                z = z[:, :-1]
            z = z[:, 0::2] + z[:, 1::2]
        if z.shape[1]:
            np.minimum(lo, z.min(axis=1), out=lo)
            np.maximum(hi, z.max(axis=1), out=hi)
        release_rows(arrays, r, e)
    return lo == hi
