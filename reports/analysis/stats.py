"""Statistics of sample windows: the mean, its standard error with the samples' correlation taken into
account, and the paper's "primary smoothing sequence".

Standard error of a window mean — automated blocking (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461
(1989); stopping rule of Jonsson, Phys. Rev. E 98, 043304 (2018)). The window is averaged pairwise
again and again; at blocking level k the n_k block means are nearly independent once the blocks are
longer than the correlation time, and s_k^2 / n_k then estimates var(mean). Jonsson's statistic
M_k = sum_{j>=k} n_j (gamma_j / s_j^2)^2 (gamma = lag-1 autocovariance of the block means) is
chi^2-distributed with d-k degrees of freedom when the remaining levels are uncorrelated; the first
level where it falls below a 99 % quantile is chosen. As in Jonsson's reference implementation the
quantile at level k is that of k+1 degrees of freedom — stricter at the low levels than chi^2(d-k);
with chi^2(d-k) a 3σ interval missed zero 0.9 % of the time instead of 0.27 % on AR(1) noise
(φ = 0.9, 12 000 samples), with k+1 0.4 %. For white noise this is level 0 (the plain s/sqrt(n)); for
drifting or filtered data it moves up and the error grows as it must.

Blocking needs many correlation times in a window; with fewer it stops too early and is optimistic
(AR(1) φ = 0.9 in 800 samples: 3σ missed 3 % of the time). `window_sems` also fits the lag-1
autocorrelation and gives var(mean) of the AR(1) process with it; the analysis uses the larger of the
two estimates (0.5 % in that case), so that short-range correlation is never under-counted. Odd lengths drop
the last element at each level (the estimate is of the full window's mean; the dropped sample changes
it by O(1/n)). A window whose samples are all equal (a quantised, noise-free output) has zero error.
"""

from __future__ import annotations

import math

import numpy as np

# chi^2 0.99 quantiles for 1..10 degrees of freedom; Wilson-Hilferty beyond (error < 0.5 %).
_CHI2_99 = (6.634897, 9.210340, 11.344867, 13.276704, 15.086272, 16.811894, 18.475307, 20.090235,
            21.665994, 23.209251)
_Z99 = 2.3263479


def chi2_99(df: int) -> float:
    if df <= len(_CHI2_99):
        return _CHI2_99[df - 1]
    a = 2.0 / (9.0 * df)
    return df * (1.0 - a + _Z99 * math.sqrt(a)) ** 3


def _blocking_level(S2: np.ndarray, G: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The blocking level of each column and its standard error of the mean, from every level's
    variance S2 (d, k), lag-1 autocovariance G (d, k) and block count N (d, 1): the first level from
    which on the summed N·(G/S2)² stays below the 99 % χ² quantile (uncorrelated blocks)."""
    d = S2.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(S2 > 0, N * (G / np.where(S2 > 0, S2, 1.0)) ** 2, 0.0)
    tail = np.cumsum(terms[::-1], axis=0)[::-1]
    q = np.array([chi2_99(j + 1) for j in range(d)])[:, None]
    below = tail < q
    level = np.where(below.any(axis=0), below.argmax(axis=0), d - 1)
    sem = np.sqrt(S2[level, np.arange(S2.shape[1])] / np.maximum(N[level, 0] - 1, 1))
    return level, sem


def exponential_smoothing(x: np.ndarray, alpha: float, s0: float | None = None) -> np.ndarray:
    """First-order ("primary") exponential smoothing s_i = a x_i + (1 - a) s_{i-1}, s_0 = x_0.

    Exact, vectorised in chunks: within a chunk of L samples the recursion is a weighted cumulative
    sum with weights w^-j (w = 1 - a), L chosen so w^-L stays below e^40; only the carry between chunks
    is a Python loop (n / L iterations).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    out = np.empty(n)
    if n == 0:
        return out
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"smoothing factor must be in (0, 1], got {alpha}")
    if alpha == 1.0:
        out[:] = x
        return out
    w = 1.0 - alpha
    lw = -math.log(w)
    L = int(max(1, min(n, math.floor(40.0 / lw))))
    j = np.arange(L, dtype=np.float64)
    up = np.exp(j * lw)  # w^-j
    down = np.exp(-(j + 1.0) * lw)  # w^(j+1)
    prev = float(x[0]) if s0 is None else float(s0)
    # With s_{-1} = s0 (= x_0 by default), s_0 = a x_0 + w s0 = x_0: the sequence starts on the data.
    for c in range(0, n, L):
        seg = x[c : c + L]
        m = seg.shape[0]
        acc = np.cumsum(seg * up[:m]) * alpha
        out[c : c + m] = down[:m] * (prev + acc / w)
        prev = float(out[c + m - 1])
    return out


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of `width` samples (shrinking at the ends), via a cumulative sum."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if n == 0 or width <= 1:
        return x.copy()
    c = np.concatenate([[0.0], np.cumsum(x)])
    h = width // 2
    i = np.arange(n)
    lo = np.clip(i - h, 0, n)
    hi = np.clip(i - h + width, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


# ------------------------------------------------------------------ the fast path (one pass of sums)

def window_sems(x: np.ndarray, min_blocks: int = 8, *, centred: bool = False
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Blocking and AR(1) standard errors of each row of an (R, n) array from one pass of sums per
    blocking level: (blocking sem (R,), block length (R,), AR(1) sem (R,), AR(1) n_eff (R,)).

    The same estimates as `blocking_sem_columns(x, rows=True)` and `ar1_sem_columns(x, rows=True)`
    of tests/stats_reference.py, the straightforward reference (tests/reports/test_stats.py holds the
    two equal to float64 rounding). Instead of re-centring the block means at every level, each level takes the sums
    S = Σz, Q = Σz², C = Σz_i z_{i+1} of its block sums z (the rows centred once, so these are well
    conditioned) and gives s² = (Q − S²/m)/m and γ = (C − μ(2S − z_0 − z_{m−1}) + (m−1)μ²)/m with
    μ = S/m, scaled by the block length² (block means are block sums / 2^k, exact in binary). The
    lag-1 autocorrelation of the AR(1) fit is level 0's γ/s², so its sums are not computed twice.
    All rows are reduced along one axis at once, so equal-length windows stacked in one array cost
    a few numpy calls per level, not per window. `centred`: x is already centred (used as given, not
    modified).
    """
    x = np.asarray(x, dtype=np.float64)
    R, n = x.shape
    nan = np.full(R, np.nan)
    if n < 2:
        return nan, np.zeros(R, dtype=int), nan.copy(), np.zeros(R)
    if centred:
        z = x
    else:
        z = x - x.mean(axis=1, keepdims=True)
    # One pass of sums per level; the arithmetic on them is done for all levels at once below.
    sums, levels, ns = [], [], []
    while True:
        m = z.shape[1]
        sums.append((z.sum(axis=1), np.einsum("ij,ij->i", z, z), np.einsum("ij,ij->i", z[:, :-1], z[:, 1:]),
                     z[:, 0] + z[:, m - 1]))
        levels.append(z)
        ns.append(m)
        if m % 2:
            z = z[:, :-1]
        if z.shape[1] // 2 < max(2, min_blocks):
            break
        z = z[:, 0::2] + z[:, 1::2]
    S, Q, C, ends = (np.array(a) for a in zip(*sums))  # (d, R) each
    M = np.array(ns, dtype=np.float64)[:, None]
    inv = 1.0 / (M * 4.0 ** np.arange(len(ns))[:, None])  # 1/(m·B²), B = 2^k samples per block
    mu = S / M
    V = np.maximum(Q - S * mu, 0.0) * inv
    G = (C - mu * (2.0 * S - ends) + (M - 1) * mu * mu) * inv
    # A level whose block means are all equal has no variance: its computed one is a rounding residue
    # (~2^-52 of the block means squared), which as γ/s² would read as a strong correlation. Level 0
    # then is a window whose samples are all equal (σ = 0 by definition); a deeper level has collapsed
    # by far more than 10^-6 of level 0's variance. Only such rows are compared exactly.
    tie = np.zeros(V.shape, dtype=bool)
    cand = np.empty(V.shape, dtype=bool)
    cand[0] = V[0] <= 1e-9 * Q[0] * inv[0]
    for k in np.flatnonzero(cand[0]).tolist():
        tie[0, k] = levels[0][k].max() == levels[0][k].min()
    cand[1:] = V[1:] <= 1e-6 * np.where(tie[0], 0.0, V[0])
    for lev, row in zip(*np.nonzero(cand[1:])):
        zl = levels[lev + 1][row]
        tie[lev + 1, row] = zl.max() == zl.min()
    if tie.any():
        V = np.where(tie, 0.0, V)
        G = np.where(tie, 0.0, G)
    const = tie[0]
    c0, c1 = V[0], G[0]
    # AR(1) (the reference's ar1_sem_columns), from level 0's sums
    if n < 3:
        ar_sem, n_eff = nan.copy(), np.zeros(R)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(c0 > 0, c1 / np.where(c0 > 0, c0, 1.0), 0.0)
        r = np.clip(r, 0.0, 0.999)
        f = (1 + r) / (1 - r) - 2 * r * (1 - r ** n) / (n * (1 - r) ** 2)
        f = np.maximum(f, 1.0)
        ar_sem = np.sqrt(c0 * n / (n - 1) * f / n)
        ar_sem = np.where(const, 0.0, ar_sem)
        n_eff = n / f
    # blocking (the reference's blocking_sem_columns): the levels that keep at least min_blocks blocks
    if n < max(2, min_blocks):
        sem = np.sqrt(c0 / (n - 1))
        return np.where(const, 0.0, sem), np.ones(R, dtype=int), ar_sem, n_eff
    level, sem = _blocking_level(V, G, M)
    return np.where(const, 0.0, sem), np.where(const, 1, 2 ** level), ar_sem, n_eff
