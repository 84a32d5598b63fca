"""The operating characteristic of a measure with `stop_when_decided: P` (engine/model/statistics/sequential.py):
the probability of each verdict the reports give it, and of each look it stops at, computed by
numerical integration over the looks' Gaussian differences.

The picture is the checker's (`sequential.simulate`, which engine/core/check/sequential_check.py
samples for the expected station time): at look k of K the difference is d_k = μ + A_k − B, B the
before window's mean (variance σ_K²/2) and A_k the after window's mean so far, the mean of k
independent slices whose variances make Var(d_k) = σ_k², the noise model's σ of that difference. So

    Cov(d_j, d_k) = σ_K²/2 + V_min(j,k) / (j·k),   V_k = Σ_{i ≤ k} (slice variance i),

and the looks are a Gaussian vector of that covariance around μ = max(0, |e| − r/2) (the dead band's
first step, engine/model/plan/oc.py). An axis is decided at look k when d_k lies outside the
continuation interval C_k = [f|e| − zσ_k, f|e| + zσ_k); the measure stops at the first look where
every measured axis is decided (their noises independent); the last look ends it. The reports judge
the window at its actual length with k = z (reports/analysis/measurements.py: `judge` with the test's
z). Every probability is a sum of P(d_i ∈ C_i for i in I, lo ≤ d_j < t) over sets of earlier looks I
(inclusion and exclusion turn "decided at i" into "anything less undecided"): a Gauss–Legendre
product rule of NODES points a side over the box of the C_i (bounded: C_i is 2zσ_i wide) times the
normal distribution of d_j given d_I. tests/model/test_plan_sequential_oc.py holds it
to the reports' own judgement of sampled looks.

Pure functions; numpy.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np

from tiltlab.engine.model.criteria import FRACTION, decidable
from tiltlab.engine.model.plan.oc import true_change
from tiltlab.engine.model.statistics import sequential
from tiltlab.engine.model.statistics.student import student_k

NODES = 20  # Gauss–Legendre points per look of the continuation box


@dataclass(frozen=True)
class SequentialAxis:
    """One measured axis of the measure: its expected increment (g) and σ of the difference at each look."""

    expected_g: float
    sigmas_g: tuple  # σ_k, k = 1 … K


def covariance(sigmas_g) -> np.ndarray:
    """The looks' covariance in the checker's picture (module docstring)."""
    s = np.asarray(sigmas_g, dtype=float)
    K = len(s)
    vb = 0.5 * s[-1] ** 2
    n = np.arange(1, K + 1, dtype=float)
    va = np.maximum(s * s - vb, 0.0)
    v = np.cumsum(np.maximum(np.diff(np.concatenate([[0.0], va * n * n])), 0.0))  # V_k
    j = np.minimum.outer(np.arange(K), np.arange(K))
    return vb + v[j] / np.outer(n, n)


@functools.lru_cache(maxsize=8)
def _legendre(m: int):
    return np.polynomial.legendre.leggauss(m)


def erfc(x) -> np.ndarray:
    """erfc over an array: Numerical Recipes' Chebyshev fit (erfcc), fractional error below 1.2e-7
    everywhere, so a tail keeps its relative accuracy (math.erfc one element at a time is most of the
    characteristic's time; tests/model/test_plan_sequential_oc.py holds the two together)."""
    x = np.asarray(x, dtype=float)
    a = np.abs(x)
    t = 1.0 / (1.0 + 0.5 * a)
    poly = (-1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (-0.18628806 + t * (
        0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
    r = t * np.exp(-a * a + poly)
    return np.where(x >= 0, r, 2.0 - r)


def _phi(x):
    return 0.5 * erfc(-np.asarray(x, dtype=float) / math.sqrt(2.0))


def _box(mu: float, cov: np.ndarray, looks: tuple, lows, highs, m: int):
    """(points (P, i), weights·density (P,)) of the Gauss–Legendre product rule over the box of the
    continuation intervals of `looks` (their joint density)."""
    x, w = _legendre(m)
    axes = [0.5 * (highs[i] - lows[i]) * x + 0.5 * (highs[i] + lows[i]) for i in looks]
    ws = [0.5 * (highs[i] - lows[i]) * w for i in looks]
    pts = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    wt = np.prod(np.stack([g.ravel() for g in np.meshgrid(*ws, indexing="ij")], axis=1), axis=1)
    c = cov[np.ix_(looks, looks)]
    dx = pts - mu
    dens = np.exp(-0.5 * np.einsum("pi,ij,pj->p", dx, np.linalg.inv(c), dx)) / math.sqrt(
        (2 * math.pi) ** len(looks) * np.linalg.det(c))
    return pts, wt * dens


class _Looks:
    """The looks of one axis: their covariance around μ and continuation intervals C_k. `below(I, j, t)`
    = P(d_i ∈ C_i for every i in I, d_j < t): the box's quadrature (built once per I) times the normal
    distribution of d_j given d_I; memoised, since every verdict region and pattern reuses its ends."""

    def __init__(self, mu: float, cov: np.ndarray, lows, highs, m: int):
        self.mu, self.cov, self.lows, self.highs, self.m = mu, cov, list(lows), list(highs), m
        self._cond: dict = {}
        self._below: dict = {}

    def _conditional(self, looks: tuple, j: int):
        key = (looks, j)
        if key not in self._cond:
            pts, wd = _box(self.mu, self.cov, looks, self.lows, self.highs, self.m)
            idx = list(looks)
            b = np.linalg.solve(self.cov[np.ix_(idx, idx)], self.cov[idx, j])  # regression of d_j on d_I
            cm = self.mu + (pts - self.mu) @ b
            cs = math.sqrt(max(self.cov[j, j] - self.cov[idx, j] @ b, 1e-300))
            self._cond[key] = (wd, cm, cs)
        return self._cond[key]

    def below(self, looks: tuple, j: int, t: float) -> float:
        key = (looks, j, t)
        if key in self._below:
            return self._below[key]
        if t == -math.inf:
            out = 0.0
        elif not looks:
            out = 1.0 if t == math.inf else float(_phi((t - self.mu) / math.sqrt(self.cov[j, j])))
        else:
            wd, cm, cs = self._conditional(looks, j)
            out = float(np.sum(wd)) if t == math.inf else float(np.sum(wd * _phi((t - cm) / cs)))
        self._below[key] = out
        return out

    def pattern(self, undecided: tuple, decided: tuple, j: int, lo: float, hi: float) -> float:
        """P(d_i ∈ C_i for i in `undecided`, d_i ∉ C_i for i in `decided`, lo ≤ d_j < hi): inclusion and
        exclusion over the decided looks, each d_i ∉ C_i being everything less d_i ∈ C_i."""
        if hi <= lo:
            return 0.0
        total = 0.0
        for r in range(len(decided) + 1):
            for w in itertools.combinations(decided, r):
                looks = tuple(sorted(undecided + w))
                total += (-1) ** r * (self.below(looks, j, hi) - self.below(looks, j, lo))
        return total


def _regions(e: float, sigma: float, k: float, fraction: float) -> dict:
    """The reports' verdict regions of d at σ with k (`judge`): {verdict: (lo, hi)}."""
    if not decidable(e, sigma, k, fraction):
        return {"below-noise": (-math.inf, math.inf)}
    bar = fraction * e
    return {"resolved": (bar + k * sigma, math.inf), "unresolved": (-math.inf, bar - k * sigma),
            "inconclusive": (bar - k * sigma, bar + k * sigma)}


def _patterns(j: int):
    """Every split of looks 0 … j−1 into (undecided, decided), as tuples."""
    for flags in itertools.product((True, False), repeat=j):
        yield (tuple(i for i, u in enumerate(flags) if u), tuple(i for i, u in enumerate(flags) if not u))


def _axis_tables(ax: SequentialAxis, r_g: float, z: float, branches, fraction: float, m: int):
    """Per look j (0-based) and split u of the earlier looks into undecided and decided ones:
    stop[j][u] = P(u, d_j decided at j) (any d_j at the last look), and per branch (ρ, k of the
    judgement) judged[b][j][u][v] = P(u, d_j decided at j and judged v)."""
    e = abs(ax.expected_g)
    s = list(ax.sigmas_g)
    K = len(s)
    bar = fraction * e
    lows = [bar - z * sk for sk in s]
    highs = [bar + z * sk for sk in s]
    looks = _Looks(true_change(e, r_g), covariance(s), lows, highs, m)

    def decided_at(u, j, lo, hi):  # P(u, lo ≤ d_j < hi, d_j outside C_j unless j is the last look)
        p = looks.pattern(u[0], u[1], j, lo, hi)
        if j < K - 1:
            p -= looks.pattern(u[0], u[1], j, max(lo, lows[j]), min(hi, highs[j]))
        return p

    stop = [{u: decided_at(u, j, -math.inf, math.inf) for u in _patterns(j)} for j in range(K)]
    judged = []
    for rho, k_judge in branches:
        per = []
        for j in range(K):
            regs = _regions(e, rho * s[j], k_judge, fraction)
            if "below-noise" in regs:  # the whole line: the stopping table itself
                per.append({u: {"below-noise": stop[j][u]} for u in _patterns(j)})
            else:
                per.append({u: {v: decided_at(u, j, lo, hi) for v, (lo, hi) in regs.items()} for u in _patterns(j)})
        judged.append(per)
    return stop, judged


@dataclass(frozen=True)
class SequentialOC:
    verdicts: dict  # axis -> {resolved, unresolved, inconclusive, below-noise}: the reports' verdict
    p_stop: tuple  # P(the measure stops at look k), k = 1 … K

    def expected_fraction(self) -> float:
        """The after window's expected length as a fraction of its dwell."""
        return sequential.expected_fraction(list(self.p_stop))


def measure_branches(axes: dict, true_resolution_g: float, z: float, branches, fraction: float = FRACTION,
                     m: int = NODES) -> list[SequentialOC]:
    """`measure_characteristic` for several judgements of the same looks at once: `branches` [(ρ, k)],
    the reports judging the stopped window at σ·ρ with k (ρ = 1, k = z as the run has it; a rejection of
    σ by the scatter of repeats gives ρ > 1 and the t-widened k). The stopping rule is the runtime's,
    at the model's σ and z, the same in every branch.

    The measure stops at the first look where every axis is decided at that look (the runtime asks each
    look afresh: engine/core/run/executor.py), so per look j the axes' splits of the earlier looks are
    combined, the axes being independent, over those where every earlier look left some axis undecided."""
    branches = list(branches)
    names = list(axes)
    tables = {a: _axis_tables(axes[a], true_resolution_g, z, branches, fraction, m) for a in names}
    K = len(axes[names[0]].sigmas_g)

    def valid(js: int, combo) -> bool:
        return all(any(i in u[0] for u in combo) for i in range(js))

    # per axis, look and split of its earlier looks: the probability that the other axes let the measure
    # stop there (their splits such that every earlier look left some axis undecided, all decided at j)
    weight = {a: [dict.fromkeys(_patterns(j), 0.0) for j in range(K)] for a in names}
    p_stop = [0.0] * K
    for j in range(K):
        for combo in itertools.product(list(_patterns(j)), repeat=len(names)):
            if not valid(j, combo):
                continue
            stops = [tables[a][0][j][u] for a, u in zip(names, combo)]
            p_stop[j] += math.prod(stops)
            for ia, a in enumerate(names):
                weight[a][j][combo[ia]] += math.prod(p for ib, p in enumerate(stops) if ib != ia)
    out = []
    for n in range(len(branches)):
        verdicts = {}
        for a in names:
            probs = {"resolved": 0.0, "unresolved": 0.0, "inconclusive": 0.0, "below-noise": 0.0}
            judged = tables[a][1][n]
            for j in range(K):
                for u, w in weight[a][j].items():
                    for v, p in judged[j][u].items():
                        probs[v] += p * w
            verdicts[a] = {v: min(1.0, max(0.0, p)) for v, p in probs.items()}
        out.append(SequentialOC(verdicts, tuple(p_stop)))
    return out


def measure_characteristic(axes: dict, true_resolution_g: float, z: float, rho: float = 1.0,
                           k_judge: float | None = None, fraction: float = FRACTION, m: int = NODES) -> SequentialOC:
    """The verdict of every axis of a sequential measure ({axis: SequentialAxis}) and its stopping look,
    for a triad of resolution r. `rho`, `k_judge`: the reports' judgement after a rejection of σ (σ·ρ,
    the t-widened k; the stopping rule is the runtime's, at the model's σ and z)."""
    return measure_branches(axes, true_resolution_g, z, [(rho, z if k_judge is None else k_judge)], fraction, m)[0]


def rung_verdicts(axes: dict, z: float, fraction: float = FRACTION) -> dict:
    """axis -> the `verdicts` of one sequential measure's rung for oc.axis_characteristic: one repeat's
    verdict probabilities on the axis per branch (ρ, ν or None), the reports' k being z, or its
    Student-t widening for ν after a rejection of σ. The axes share one integration per (r, branches)."""
    @functools.lru_cache(maxsize=64)
    def every(true_g: float, branches: tuple) -> dict:
        ocs = measure_branches(axes, true_g, z, [(rho, student_k(z, dof)) for rho, dof in branches], fraction)
        return {a: [oc.verdicts[a] for oc in ocs] for a in axes}

    return {a: (lambda true_g, branches, a=a: every(true_g, tuple(branches))[a]) for a in axes}
