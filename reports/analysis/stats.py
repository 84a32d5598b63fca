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


class SmoothingStream:
    """`exponential_smoothing` of a series fed in pieces of any lengths, one after the other: the
    same numbers, bit for bit (tests/reports/test_series_stream.py). A piece is cut at the chunk
    boundaries exponential_smoothing uses for the whole series (multiples of L from its start, L from
    its length n), and the cumulative sum of a chunk cut by a piece goes on from where the piece before
    left it: numpy's cumsum adds in order, so starting it from that value adds the same numbers in the
    same order. A figure reads a long series in blocks this way (reports/render/series/stream.py)."""

    def __init__(self, n: int, alpha: float, s0: float | None = None):
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"smoothing factor must be in (0, 1], got {alpha}")
        self.n, self.alpha, self.s0, self.at = int(n), float(alpha), s0, 0
        self.prev = None if s0 is None else float(s0)
        if alpha < 1.0:
            self.w = 1.0 - alpha
            self.lw = -math.log(self.w)
            self.L = int(max(1, min(max(self.n, 1), math.floor(40.0 / self.lw))))
        self.acc = 0.0  # the cumulative sum of the current chunk so far

    def feed(self, x: np.ndarray) -> np.ndarray:
        """The smoothed values of the next len(x) samples."""
        x = np.asarray(x, dtype=np.float64)
        out = np.empty(x.shape[0])
        if x.shape[0] == 0:
            return out
        if self.prev is None:
            self.prev = float(x[0])
        if self.alpha == 1.0:
            out[:] = x
            self.at += x.shape[0]
            return out
        pos = 0
        while pos < x.shape[0]:
            c = self.at % self.L  # where in its chunk this sample is
            m = min(x.shape[0] - pos, self.L - c, self.n - self.at if self.n > self.at else x.shape[0] - pos)
            j = np.arange(c, c + m, dtype=np.float64)
            seg = x[pos : pos + m] * np.exp(j * self.lw)
            if c:
                acc = np.cumsum(np.concatenate(([self.acc], seg)))[1:]
            else:
                acc = np.cumsum(seg)
            self.acc = float(acc[-1])
            out[pos : pos + m] = np.exp(-(j + 1.0) * self.lw) * (self.prev + acc * self.alpha / self.w)
            pos += m
            self.at += m
            if self.at % self.L == 0 or self.at == self.n:
                self.prev = float(out[pos - 1])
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
    return sems_from_level_sums(S, Q, C, ends, ns, n, lambda k, row: _flat(levels[k][row]), min_blocks)


def _flat(z: np.ndarray) -> bool:
    return bool(z.max() == z.min())


def level_lengths(n: int, min_blocks: int = 8) -> list[int]:
    """The number of block sums at each blocking level `window_sems` takes of n samples: n >> k, down
    to the last level that keeps at least max(2, min_blocks) of them (level 0 always)."""
    out = [n]
    while (out[-1] >> 1) >= max(2, min_blocks):
        out.append(out[-1] >> 1)
    return out


def sems_from_level_sums(S, Q, C, ends, ns, n: int, flat, min_blocks: int = 8
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`window_sems`' estimates from the sums of each blocking level's block sums z of the centred
    rows: S = Σz, Q = Σz², C = Σz_i z_{i+1}, ends = z_0 + z_{m−1} (each (d, R)), ns the levels' lengths,
    n the samples per row; flat(k, row): whether level k's block sums of that row are all equal. The
    sums may come from the whole rows at once (window_sems) or from blocks of them read one after the
    other (reports/analysis/window_blocks.py, a window too long to hold)."""
    R = S.shape[1]
    nan = np.full(R, np.nan)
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
        tie[0, k] = flat(0, k)
    cand[1:] = V[1:] <= 1e-6 * np.where(tie[0], 0.0, V[0])
    for lev, row in zip(*np.nonzero(cand[1:])):
        tie[lev + 1, row] = flat(int(lev) + 1, int(row))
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
