"""The overlapping Allan deviation at octave τ of a hold too long to hold, read in blocks of rows.

allantools.oadev(y, rate, data_type="freq", taus="octave") integrates the output to a phase
x_k = Σ_{i<k} (y_i − ȳ)/rate (x_0 = 0, N + 1 points for N samples) and, for each m = 2^j, sums
(x_{k+2m} − 2x_{k+m} + x_k)² over every k: σ²(m/rate) = Σ / (2 (N + 1 − 2m) (m/rate)²). On a
day-long hold that is the phase and temporaries as long as the hold, per axis. Here the columns of
a memory-mapped sample file are read BLOCK_ROWS rows at a time (their pages given back once read,
resident.release_rows), in two passes:

1. the mean of each column (math.fsum of the blocks' sums);
2. the phase of all columns, one block after the other, as the running sum of (y − ȳ) carried from
   block to block (np.cumsum on the carry followed by the block: the same additions in the same
   order as one np.cumsum over the whole column). For each m and each phase point of the block as
   the lead, x_{k+2m} − 2x_{k+m} + x_k needs the phase m and 2m points back. The lags are powers of
   two, so the points 2m back lie in one block of the phase (m ≥ BLOCK_ROWS) or in the block before
   and this one (m < BLOCK_ROWS):
   - lags up to LOOKBACK_ROWS come from the phase blocks kept (LOOKBACK_ROWS / BLOCK_ROWS of them);
   - a longer lag takes an exact decimation of the phase: the phase at each block's start (the
     running sum's carry, one number per block and column, kept from the lead's pass) is all that
     is needed to rebuild any block of the phase exactly, from that carry and the block's rows read
     again from the file. The phase at multiples of the block alone would give only the
     non-overlapping ADEV at those τ (its averages of blocks are the decimated output); the
     overlapping one needs every phase point, and the carry plus one block's rows gives each of them
     as the same float as the lead's pass did.

Peak memory is O(BLOCK_ROWS + LOOKBACK_ROWS) per column plus the carries (N / BLOCK_ROWS each);
each lag beyond LOOKBACK_ROWS costs one more read of the file. What differs from allantools is the
mean's rounding (math.fsum here, np.nanmean there: a constant offset of a few ulp of ȳ, which the
second difference cancels up to the rounding of the phase) and the order the squares are added in
(pairwise per block, math.fsum over the blocks, against one pairwise sum): a relative difference of
order eps·√N in each second difference. tests/reports/test_adev_stream.py holds the two equal to 1e-9.

The data are taken finite: a hold with a non-finite sample has no ADEV here (its mean is not finite,
and nothing is returned), where allantools would trim leading and trailing NaNs.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.reports.analysis.resident import release_rows

BLOCK_ROWS = 1 << 16  # rows read at a time: 3 MB of sample records, 1.5 MB of a block's phase
LOOKBACK_ROWS = 1 << 20  # phase kept for the lags (24 MB for three axes); longer lags read again


def octave_ms(n: int) -> list[int]:
    """The averaging factors m = 1, 2, 4, … up to a quarter of n samples (allan.py's τ range)."""
    out, m = [], 1
    while m <= n / 4.0 and m < n + 1:
        out.append(m)
        m *= 2
    return out


def oadev_octave(y, r0: int, r1: int, rate: float, *, block_rows: int | None = None,
                 lookback_rows: int | None = None) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per column of `y` (rows r0 … r1-1 of a 2-D array, e.g. the (n, 3) accelerations of a sample
    file): (τ, ADEV, number of terms) at τ = m/rate for m of octave_ms, as allantools.oadev(…,
    data_type="freq", taus="octave") gives them."""
    B = int(block_rows or BLOCK_ROWS)
    L = int(lookback_rows or LOOKBACK_ROWS)
    if B != 1 << (B.bit_length() - 1) or L != 1 << (L.bit_length() - 1) or L < B:
        raise ValueError(f"block_rows and lookback_rows must be powers of two, lookback >= block ({B}, {L})")
    n = int(r1 - r0)
    cols = int(y.shape[1])
    ms = octave_ms(n)
    empty = [(np.empty(0), np.empty(0), np.empty(0))] * cols
    if not ms:
        return empty
    mean = _means(y, r0, r1, B)
    if not np.all(np.isfinite(mean)):
        return empty

    def rows(a: int, e: int) -> np.ndarray:
        """(y − ȳ) of data rows a … e-1, as a (cols, e − a) array."""
        d = np.subtract(np.asarray(y[r0 + a:r0 + e], dtype=np.float64).T, mean[:, None], order="C")
        release_rows((y,), r0 + a, r0 + e)
        return d

    def phase_block(b: int, carry: np.ndarray) -> np.ndarray:
        """Phase points b·B … of block b (the running sum through data row b·B − 2 is `carry`)."""
        k0, k1 = b * B, min((b + 1) * B, n + 1)
        if b == 0:  # x_0 = 0, then the running sum of rows 0 … k1 − 2
            d = rows(0, k1 - 1)
            return np.cumsum(np.concatenate([np.zeros((cols, 1)), d], axis=1), axis=1)
        d = rows(k0 - 1, k1 - 1)
        return np.cumsum(np.concatenate([carry[:, None], d], axis=1), axis=1)[:, 1:]

    nblocks = -(-(n + 1) // B)
    carries = np.zeros((nblocks, cols))  # the phase point before each block's first: its carry
    kept: dict[int, np.ndarray] = {}
    sums: dict[int, list[np.ndarray]] = {m: [] for m in ms}
    for b in range(nblocks):
        k0 = b * B
        cur = phase_block(b, carries[b])
        if b + 1 < nblocks:
            carries[b + 1] = cur[:, -1]
        k1 = k0 + cur.shape[1]
        kept[b] = cur
        kept.pop(b - L // B - 1, None)
        rebuilt: dict[int, np.ndarray] = {}  # a block 2m back for m is m back for 2m: rebuilt once

        def at(a: int, e: int) -> np.ndarray:
            """Phase points a … e-1 (e − a ≤ B, a ≥ 0)."""
            ba, bz = a // B, (e - 1) // B
            parts = []
            for bb in range(ba, bz + 1):
                blk = kept.get(bb)
                if blk is None:  # beyond the look-back: rebuilt from its carry and its rows
                    blk = rebuilt.get(bb)
                    if blk is None:
                        blk = rebuilt[bb] = phase_block(bb, carries[bb])
                lo, hi = max(a, bb * B) - bb * B, min(e, (bb + 1) * B) - bb * B
                parts.append(blk[:, lo:hi])
            return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

        for m in ms:
            s = max(k0, 2 * m)
            if s >= k1:
                continue
            lead = cur[:, s - k0:]
            v = np.subtract(lead, 2 * at(s - m, k1 - m))
            v += at(s - 2 * m, k1 - 2 * m)
            sums[m].append(np.sum(v * v, axis=1))
    out = []
    for c in range(cols):
        taus, devs, ns = [], [], []
        for m in ms:
            terms = n + 1 - 2 * m
            s = math.fsum(float(p[c]) for p in sums[m])
            taus.append(m / rate)
            devs.append(math.sqrt(s / (2.0 * terms)) / m)
            ns.append(terms)
        out.append((np.array(taus), np.array(devs), np.array(ns, dtype=float)))
    return out


def _means(y, r0: int, r1: int, B: int) -> np.ndarray:
    parts = []
    for a in range(r0, r1, B):
        e = min(r1, a + B)
        parts.append(np.sum(np.asarray(y[a:e], dtype=np.float64), axis=0))
        release_rows((y,), a, e)
    cols = int(y.shape[1])
    return np.array([math.fsum(float(p[c]) for p in parts) for c in range(cols)]) / float(r1 - r0)
