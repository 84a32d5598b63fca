"""The straightforward reference the analysis' fast paths are held equal to (tests/reports/test_stats.py,
test_window_batch.py) and that bench/bench_reports.py times them against: blocking and AR(1) standard
errors each from their own sums (re-centred at every level), and one window's statistics at a time.
The analysis itself uses reports/analysis/stats.py `window_sems` and measurements.py
`window_stats_many`, which compute the same numbers from one pass of sums over many windows at once.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.model.window_samples import expected_samples, lost_samples
from tiltlab.reports.analysis.measurements import AXES, WindowStats
from tiltlab.reports.analysis.samples import Samples
from tiltlab.reports.analysis.stats import _blocking_level, chi2_99


def blocking_sem(x: np.ndarray, min_blocks: int = 8) -> tuple[float, int]:
    """(standard error of the mean, chosen block length in samples) of a 1-D series.

    `min_blocks`: the deepest level considered keeps at least this many blocks, so the error estimate
    itself keeps a few degrees of freedom. n < 2 gives (nan, 0).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if n < 2:
        return math.nan, 0
    mu = float(x.mean())
    y = x - mu
    s2, gam, ns = [], [], []
    while y.shape[0] >= max(2, min_blocks):
        m = y.shape[0]
        ym = y - y.mean()
        tie = bool(ym.max() == ym.min())  # all block means equal: no variance (not a rounding residue)
        s2.append(0.0 if tie else float(np.dot(ym, ym)) / m)
        gam.append(0.0 if tie else float(np.dot(ym[:-1], ym[1:])) / m)
        ns.append(m)
        if m % 2:
            y = y[:-1]
        y = 0.5 * (y[0::2] + y[1::2])
    if not s2:
        ym = y - y.mean()
        return float(math.sqrt(np.dot(ym, ym) / (n * (n - 1)))), 1
    if s2[0] == 0.0:
        return 0.0, 1
    d = len(s2)
    terms = [ns[j] * (gam[j] / s2[j]) ** 2 if s2[j] > 0 else 0.0 for j in range(d)]
    tail = np.cumsum(terms[::-1])[::-1]
    k = d - 1
    for j in range(d):
        if tail[j] < chi2_99(j + 1):
            k = j
            break
    # s_k^2 / n_k with the unbiased (n-1) form so small-block levels are not optimistic.
    sem2 = s2[k] / max(ns[k] - 1, 1)
    return float(math.sqrt(sem2)), 2 ** k


def blocking_sem_columns(x: np.ndarray, min_blocks: int = 8, *, rows: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """`blocking_sem` of each column of an (n, k) array at once: (sem (k,), block length (k,)).

    The same levels and stopping rule per column; vectorised because a long run has thousands of
    windows × 3 axes and the per-call overhead of the 1-D version dominated the analysis time.
    """
    x = np.asarray(x, dtype=np.float64)
    k, n = x.shape if rows else x.shape[::-1]
    if n < 2:
        return np.full(k, np.nan), np.zeros(k, dtype=int)
    # Work on rows (k, n): reductions along the contiguous axis are several times faster in numpy.
    # (`rows=True`: x is already (k, n), centred or not; it is not modified.)
    y = np.array(x if rows else x.T, order="C")
    y -= y.mean(axis=1, keepdims=True)
    s2, gam, ns = [], [], []
    while y.shape[1] >= max(2, min_blocks):
        m = y.shape[1]
        y -= y.mean(axis=1, keepdims=True)
        tie = y.max(axis=1) == y.min(axis=1)
        s2.append(np.where(tie, 0.0, np.einsum("ij,ij->i", y, y) / m))
        gam.append(np.where(tie, 0.0, np.einsum("ij,ij->i", y[:, :-1], y[:, 1:]) / m))
        ns.append(m)
        if m % 2:
            y = y[:, :-1]
        y = 0.5 * (y[:, 0::2] + y[:, 1::2])
    if not s2:
        y -= y.mean(axis=1, keepdims=True)
        return np.sqrt(np.einsum("ij,ij->i", y, y) / (n * (n - 1))), np.ones(k, dtype=int)
    S2 = np.array(s2)  # (d, k)
    level, sem = _blocking_level(S2, np.array(gam), np.array(ns, dtype=np.float64)[:, None])
    sem = np.where(S2[0] == 0.0, 0.0, sem)
    return sem, np.where(S2[0] == 0.0, 1, 2 ** level)


def ar1_sem_columns(x: np.ndarray, *, rows: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Standard error of each column's mean under an AR(1) model fitted by its lag-1 autocorrelation r
    (clipped to [0, 0.999]): var(mean) = s²/(n-1) · [(1+r)/(1-r) − 2r(1−r^n)/(n(1−r)²)].
    Returns (sem (k,), effective number of independent samples (k,))."""
    x = np.asarray(x, dtype=np.float64)
    k, n = x.shape if rows else x.shape[::-1]
    if n < 3:
        return np.full(k, np.nan), np.zeros(k)
    y = x - x.mean(axis=1, keepdims=True) if rows else np.array(x.T, order="C")
    if not rows:
        y -= y.mean(axis=1, keepdims=True)
    c0 = np.einsum("ij,ij->i", y, y) / n
    c1 = np.einsum("ij,ij->i", y[:, :-1], y[:, 1:]) / n
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(c0 > 0, c1 / np.where(c0 > 0, c0, 1.0), 0.0)
    r = np.clip(r, 0.0, 0.999)
    f = (1 + r) / (1 - r) - 2 * r * (1 - r ** n) / (n * (1 - r) ** 2)
    f = np.maximum(f, 1.0)
    sem = np.sqrt(c0 * n / (n - 1) * f / n)
    return sem, n / f


def window_missing(samples: Samples, sl: slice, t0: float, t1: float, rate: float | None) -> int:
    """Samples lost from the window [t0, t1] (the samples `sl`), by the one accounting the runtime
    uses too (engine/model/window_samples.py lost_samples): a hardware window whose mapped sample times jitter by
    a fraction of a period holds one sample more or fewer without a loss (docs/run-folder.md), and
    every lost frame still shows as a seq gap."""
    n = sl.stop - sl.start
    t0_us, t1_us = int(round(t0 * 1e6)), int(round(t1 * 1e6))
    if n == 0:
        return expected_samples((t1_us - t0_us) / 1e6, rate) if rate else 0
    seq = samples.seq
    return lost_samples(np.asarray(seq[sl]), int(round(float(samples.t[sl.start]) * 1e6)),
                        int(round(float(samples.t[sl.stop - 1]) * 1e6)),
                        int(seq[sl.start - 1]) if sl.start > 0 else None,
                        int(seq[sl.stop]) if sl.stop < len(samples) else None, t0_us, t1_us, rate)


def window_stats_reference(samples: Samples, t0: float, t1: float, rate: float | None) -> WindowStats:
    """One window the straightforward way (the reference `window_stats_many` is held equal to in
    tests/test_window_batch.py): its own copy, blocking and AR(1) each from their own sums."""
    sl = samples.window(t0, t1)
    n = sl.stop - sl.start
    missing = window_missing(samples, sl, t0, t1, rate)
    expected_n = n + missing if (rate or missing) else None
    mean, sigma, block, drift = {}, {}, {}, {}
    if n:
        rows = np.array(np.asarray(samples.accel[sl], dtype=np.float64).T, order="C")  # (3, n), one copy
        t = np.asarray(samples.t[sl], dtype=np.float64)
        tc = t - t.mean()
        denom = float(np.dot(tc, tc))
        means = rows.mean(axis=1)
        rows -= means[:, None]
        sems, blocks = blocking_sem_columns(rows, rows=True)
        # The larger of blocking and an AR(1) fit (stats.py: blocking is optimistic in windows of few
        # correlation times); `block` then records the AR(1)'s samples per independent one.
        ar_sems, n_eff = ar1_sem_columns(rows, rows=True)
        use_ar = np.nan_to_num(ar_sems, nan=0.0) > np.nan_to_num(sems, nan=0.0)
        sems = np.where(use_ar, ar_sems, sems)
        blocks = np.where(use_ar, np.maximum(1, np.round(n / np.maximum(n_eff, 1.0))).astype(int), blocks)
        slopes = (rows @ tc) / denom if denom > 0 else [None] * 3
        for k, axis in enumerate(AXES):
            mean[axis] = float(means[k])
            sigma[axis] = None if math.isnan(sems[k]) else float(sems[k])
            block[axis] = int(blocks[k])
            drift[axis] = None if slopes[k] is None else float(slopes[k])
    else:
        for axis in AXES:
            mean[axis] = sigma[axis] = drift[axis] = None
            block[axis] = 0
    return WindowStats(t0, t1, n, expected_n, missing, mean, sigma, block, drift)
