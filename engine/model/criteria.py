"""The noise-sufficiency rule shared by `tiltlab check` (W452) and the reports' `below-noise` verdict.

A measured increment e is judged by the IEEE 1293 50 % criterion on a one-sided k·σ confidence bound
of the observed difference d (reports/analysis/measurements.py, docs/results.md): resolved when d − kσ ≥ f·|e|,
unresolved when d + kσ < f·|e|. Whatever the sensor does, d lies between 0 (a dead sensor) and |e|
(a perfect one). If kσ ≥ max(f, 1 − f)·|e|, the kσ interval around either extreme still reaches
across f·|e|, so no outcome of the run could decide the criterion: the measurement cannot test it.
Hence one rule, `decidable`, and the checker asks it before the run with the σ that the station's
noise model (engine/model/noise.py: white noise, bias instability, random walk, Gauss–Markov drift) gives
the measurement's estimate — the before/after difference of two T-second windows D apart (the move and
the settle), or the drift-cancelling before/after/back design — the same σ the reports use, so a dwell
the checker accepts is one the report can judge (unless the run's noise is worse than the model: the
reports then take the σ the windows show). For white noise alone σ = N/√T (`difference_sigma`).

Pure functions, no imports beyond math: the reports and the checker both load this module.
"""

from __future__ import annotations

import math

FRACTION = 0.5  # IEEE 1293: an output change of at least 50 % of the expected one
K_SIGMA = 3.0
MIN_COVERAGE = 0.5  # a window with fewer than half its samples has no usable mean


def window_has_data(n: int, missing: int, min_coverage: float = MIN_COVERAGE) -> bool:
    """The coverage rule of the reports and of `tiltlab run`'s summary: a window of `n` samples with
    `missing` lost ones has a usable mean when it holds at least two samples and at least
    `min_coverage` of the n + missing it should hold."""
    return n >= 2 and n >= min_coverage * (n + missing)


def margin(fraction: float = FRACTION) -> float:
    """max(f, 1 − f): the part of |e| that k·σ must stay below."""
    return max(fraction, 1.0 - fraction)


def decidable(expected_g: float, sigma_g: float, k: float = K_SIGMA, fraction: float = FRACTION) -> bool:
    """True when the 50 % criterion can judge an expected increment `expected_g` measured with
    standard error `sigma_g` of the difference: k·σ < max(f, 1 − f)·|e|."""
    return k * sigma_g < margin(fraction) * abs(expected_g)


def difference_sigma(density: float, dwell_s: float) -> float:
    """σ of the difference of two window means of `dwell_s` seconds each under white noise of one-sided
    density `density` (g/√Hz): each mean has variance N²/(2T), the difference twice that, σ = N/√T."""
    return density / math.sqrt(dwell_s)


def dwell_for(expected_g: float, density: float, k: float = K_SIGMA, fraction: float = FRACTION) -> float:
    """The window length T (s) at which k·N/√T = max(f, 1 − f)·|e|: any dwell longer than this makes the
    increment decidable; inf for a zero increment, 0 for a noiseless station."""
    if density <= 0:
        return 0.0
    if expected_g == 0:
        return math.inf
    return (k * density / (margin(fraction) * abs(expected_g))) ** 2


def dwell_grid(t_min: float = 0.1, t_max: float = 1e7) -> tuple[float, ...]:
    """The window lengths dwell_for_sigma tries first: 121, evenly in ln T."""
    grid = _GRIDS.get((t_min, t_max))
    if grid is None:  # the same 121 lengths for every increment: made once
        grid = _GRIDS[(t_min, t_max)] = tuple(t_min * (t_max / t_min) ** (i / 120) for i in range(121))
    return grid


def dwell_for_sigma(expected_g: float, sigma_at, k: float = K_SIGMA, fraction: float = FRACTION,
                    t_min: float = 0.1, t_max: float = 1e7, on_grid=None) -> float:
    """The shortest window length T (s) at which k·σ(T) < max(f, 1 − f)·|e|, for a σ(T) of the
    station's noise model (engine/model/noise.py) that need not fall with T: with a random walk or a
    Gauss–Markov drift σ has a minimum, and past it a longer dwell makes things worse. inf when no T
    up to `t_max` decides the increment. `on_grid`: σ at dwell_grid(t_min, t_max)'s lengths, when the
    caller has them (noise.sigma_grid: the same numbers, all at once)."""
    if expected_g == 0:
        return math.inf
    need = margin(fraction) * abs(expected_g) / k
    grid = dwell_grid(t_min, t_max)
    prev = None
    for i, t in enumerate(grid):
        if (on_grid[i] if on_grid is not None else sigma_at(t)) < need:
            if prev is None:
                return t
            return crossing(sigma_at, need, prev, t)
        prev = t
    return math.inf


def crossing(sigma_at, need: float, lo: float, hi: float, halvings: int = 40) -> float:
    """A length T in (lo, hi] with σ(T) < need, within the width `halvings` bisections in ln T would
    leave of the crossing, given σ(lo) ≥ need > σ(hi).

    Regula falsi on σ − need over ln T with the Illinois rule (the end that stays has its value halved),
    a bisection step whenever two steps in a row did not halve the bracket, and no step nearer an end
    than half the width (Dekker's rule): the same bracket, closed to the same width around a sign
    change of σ − need, in about ten evaluations of σ instead of forty (each is the noise model's
    integral over the windows, and a check asks for hundreds). tests/model/test_criteria.py holds
    it to that, and to bisection's answer where the crossing is well defined."""
    a, b = math.log(lo), math.log(hi)
    tol = (b - a) * 2.0 ** -halvings
    fa, fb = sigma_at(lo) - need, sigma_at(hi) - need
    side = 0  # which end moved last: -1 the upper (hi), +1 the lower
    slow = 0
    while b - a > tol:
        width = b - a
        x = b - fb * width / (fb - fa) if slow < 2 and fb != fa else 0.5 * (a + b)
        # never nearer an end than half the width asked for: next to the converged end, that step
        # across either closes the bracket or moves the other end (and x stays inside it)
        x = min(max(x, a + 0.5 * tol), b - 0.5 * tol)
        t = math.exp(x)
        fx = sigma_at(t) - need
        if fx < 0:
            b, fb, hi = x, fx, t
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = x, fx
            if side == +1:
                fb *= 0.5
            side = +1
        slow = 0 if b - a <= 0.5 * width else slow + 1
    return hi


_GRIDS: dict[tuple[float, float], tuple[float, ...]] = {}
