"""np.percentile (its default, linear interpolation) of values read in blocks, never held together.

A series panel's scale is the central 99 % of the raw output in its windows (plots.series_limits);
over a long dwell those values are more than a figure should hold. The percentile needs two order
statistics per q, found here by narrowing, all of them in the same passes: while the candidates of a
rank (at first every value) are more than CAP, a pass sorts them into BINS equal bins between their
lowest and highest and keeps the bin that holds the rank; then the candidates left are gathered and
np.partition picks the rank. A value's bin is floor((v − lo) / (hi − lo) · BINS), which never
decreases as v grows, so a bin's values are all above those of the bins before it. Each pass reads
every block again (from the page cache: the callers read a memory-mapped sample file); the two
ranks of a q are next to each other and nearly always share their passes. The interpolation between the two order statistics is numpy's own
arithmetic (numpy/lib/_function_base_impl.py `_quantile`, `_lerp`), so the result is np.percentile's bit
for bit (tests/reports/test_series_stream.py holds it so against the installed numpy).
"""

from __future__ import annotations

import numpy as np

CAP = 1 << 16  # candidates gathered and partitioned at once: 512 kB
BINS = 1 << 12


def _bins(v: np.ndarray, lo: float, width: float) -> np.ndarray:
    return np.minimum(((v - lo) / width * BINS).astype(np.int64), BINS - 1)


def _candidates(v: np.ndarray, stages) -> np.ndarray:
    for lo, width, j in stages:
        v = v[_bins(v, lo, width) == j]
    return v


def _range(read, stages) -> tuple[float, float]:
    lo, hi = np.inf, -np.inf
    for v in read():
        c = _candidates(v, stages)
        if c.size:
            lo, hi = min(lo, float(c.min())), max(hi, float(c.max()))
    return lo, hi


def order_statistics(read, n: int, ranks) -> dict[int, float]:
    """{k: the k-th smallest (0-based)} of the n values the blocks of `read()` hold (read is called
    once per pass and yields 1-D float arrays)."""
    if any(not 0 <= k < n for k in ranks):
        raise ValueError(f"ranks {sorted(ranks)} are not all among {n} values")
    out: dict[int, float] = {}
    # regions of candidates: (stages, count, below, ranks, lo, hi); lo/hi None until a pass finds them
    regions = [((), n, 0, sorted(set(ranks)), None, None)]
    while regions:
        for i, (stages, count, below, ks, lo, hi) in enumerate(regions):
            if count > CAP and lo is None:
                lo, hi = _range(read, stages)
                regions[i] = (stages, count, below, ks, lo, hi)
        gathered: dict[int, list] = {i: [] for i, r in enumerate(regions) if r[1] <= CAP}
        hists = {i: np.zeros(BINS, np.int64) for i, r in enumerate(regions) if r[1] > CAP and r[4] < r[5]}
        if gathered or hists:
            for v in read():
                for i in gathered:
                    gathered[i].append(_candidates(v, regions[i][0]))
                for i in hists:
                    stages, _, _, _, lo, hi = regions[i]
                    c = _candidates(v, stages)
                    if c.size:
                        hists[i] += np.bincount(_bins(c, lo, hi - lo), minlength=BINS)
        following = []
        for i, (stages, count, below, ks, lo, hi) in enumerate(regions):
            if i in gathered:
                c = np.concatenate(gathered[i])
                c.partition([k - below for k in ks])
                out.update({k: float(c[k - below]) for k in ks})
            elif i in hists:
                cum = np.cumsum(hists[i])
                by_bin: dict[int, list] = {}
                for k in ks:
                    by_bin.setdefault(int(np.searchsorted(cum, k - below, side="right")), []).append(k)
                for j, kk in by_bin.items():
                    following.append((stages + ((lo, hi - lo, j),), int(hists[i][j]),
                                      below + (int(cum[j - 1]) if j else 0), kk, None, None))
            else:  # every candidate the same value
                out.update({k: lo for k in ks})
        regions = following
    return out


def percentile(read, n: int, q, transform=lambda v: v) -> np.ndarray:
    """np.percentile(transform(all values), q) for the n values `read()` yields, transform being
    monotone non-decreasing elementwise (so that it keeps the order statistics)."""
    quantiles = np.true_divide(np.asanyarray(q, dtype=np.float64), 100)
    virtual = (n - 1) * quantiles
    prev = np.floor(virtual)
    nxt = prev + 1
    top = virtual >= n - 1
    prev_i = np.where(top, n - 1, np.maximum(prev, 0)).astype(np.intp)
    next_i = np.where(top, n - 1, np.maximum(nxt, 0)).astype(np.intp)
    found = order_statistics(read, n, set(prev_i.tolist()) | set(next_i.tolist()))
    a = transform(np.array([found[r] for r in prev_i.tolist()]))
    b = transform(np.array([found[r] for r in next_i.tolist()]))
    gamma = np.asanyarray(virtual - prev, dtype=np.float64)
    diff = b - a
    out = np.add(a, diff * gamma)
    np.subtract(b, diff * (1 - gamma), out=out, where=gamma >= 0.5)
    return out
