"""The sequential test of a measure with `stop_when_decided: P` (docs/dsl.md): a group-sequential test
of the after − before difference at LOOKS equally spaced looks into the after window.

At look k (the after window k/LOOKS of its dwell long) the difference d_k is compared with the
criterion f·|e| (engine/model/criteria.py) at z·σ_k, where σ_k is the noise model's σ of that
difference (the before window whole, the after window as long as it is at that look) and
z = Φ⁻¹(1 − (1 − P)/LOOKS): resolved when d_k − z·σ_k ≥ f·|e|, unresolved when d_k + z·σ_k < f·|e|,
otherwise the window goes on; the last look ends it whatever it decides. The error spending is
Bonferroni's (an equal share of 1 − P per look), so by the union bound over the looks:

    P(resolved   | true change ≤ f·|e|) ≤ 1 − P
    P(unresolved | true change ≥ f·|e|) ≤ 1 − P

whatever the correlation of the looks (tests/model/test_sequential.py measures both in simulation).
The bound is conservative: the looks are strongly correlated, so the true rates are below it.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.model.criteria import FRACTION

LOOKS = 4  # looks into the after window, at 1/4, 2/4, 3/4 and all of its dwell
MC_PATHS = 4000  # paths of the check's expected window length (a fixed seed: the check is repeatable)


@frozen
class SequentialPlan:
    """What the runtime needs to decide at scan time: the looks' ends (s from the after window's start),
    z, the criterion's fraction, the measured axes with their expected increments (g)."""

    confidence: float
    looks_s: tuple[float, ...]
    z: float
    expected_g: tuple[tuple[str, float], ...]  # measured axis -> the model's increment
    fraction: float = FRACTION

    @property
    def error_rate(self) -> float:
        """The bound on each wrong verdict's probability (the union bound over the looks)."""
        return 1.0 - self.confidence


def z_bound(confidence: float, looks: int = LOOKS) -> float:
    """Φ⁻¹(1 − (1 − P)/looks): each look spends an equal share of the error rate on each side."""
    # start-up: statistics (and random, which it loads) only for a measure with stop_when_decided
    from statistics import NormalDist

    return NormalDist().inv_cdf(1.0 - (1.0 - confidence) / looks)


def plan(confidence: float, dwell_s: float, expected_g: dict[str, float], looks: int = LOOKS) -> SequentialPlan:
    return SequentialPlan(confidence, tuple(dwell_s * k / looks for k in range(1, looks + 1)),
                          z_bound(confidence, looks), tuple(expected_g.items()))


def decide(difference_g: float, expected_g: float, sigma_g: float, z: float, fraction: float = FRACTION) -> str | None:
    """One axis at one look: resolved, unresolved, or None (not decided yet)."""
    d = difference_g * math.copysign(1.0, expected_g)
    bar = fraction * abs(expected_g)
    if d - z * sigma_g >= bar:
        return "resolved"
    if d + z * sigma_g < bar:
        return "unresolved"
    return None


def decided(verdicts: list[str | None]) -> bool:
    """The measure's verdict is decided when every measured axis is."""
    return all(v is not None for v in verdicts)


def simulate(expected_g: float, sigmas_g: list[float], z: float, true_ratio: float = 1.0,
             fraction: float = FRACTION, paths: int = MC_PATHS, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(the look each path stopped at, 0-based; its verdict: +1 resolved, −1 unresolved, 0 neither) for
    a sensor whose output changes by true_ratio·e, on a white-noise picture of the difference: the
    before mean (variance σ_K²/2: the after window whole is as long as the before one) and the after
    mean's running sum of independent slices, each look's variance σ_k² − σ_K²/2 (the noise model's σ_k,
    so coloured terms enter through σ_k). A fixed seed: the check gives the same number every time."""
    K = len(sigmas_g)
    rng = np.random.default_rng(seed)
    vb = 0.5 * sigmas_g[-1] ** 2
    va = np.array([max(s * s - vb, 0.0) for s in sigmas_g])  # var of the after mean at each look
    # the after mean at look k is the mean of k equal slices' means: var(their sum) = k²·va_k
    n = np.arange(1, K + 1, dtype=float)
    slice_var = np.maximum(np.diff(np.concatenate([[0.0], va * n * n])), 0.0)
    before = rng.normal(0.0, math.sqrt(vb), paths)
    sums = np.cumsum(rng.normal(0.0, 1.0, (paths, K)) * np.sqrt(slice_var), axis=1)
    diff = true_ratio * abs(expected_g) + sums / n - before[:, None]
    bar = fraction * abs(expected_g)
    s = np.asarray(sigmas_g)
    res, unres = diff - z * s >= bar, diff + z * s < bar
    done = res | unres
    done[:, -1] = True
    first = np.argmax(done, axis=1)
    rows = np.arange(paths)
    verdict = np.where(res[rows, first], 1, np.where(unres[rows, first], -1, 0))
    return first, verdict


def stop_probabilities(expected_g: float, sigmas_g: list[float], z: float, true_ratio: float = 1.0,
                       fraction: float = FRACTION, paths: int = MC_PATHS, seed: int = 0) -> list[float]:
    """P(the test stops at look k), k = 1..K (`simulate`)."""
    first, _ = simulate(expected_g, sigmas_g, z, true_ratio, fraction, paths, seed)
    return [float(np.mean(first == k)) for k in range(len(sigmas_g))]


def expected_fraction(p_stop: list[float]) -> float:
    """The after window's expected length as a fraction of its dwell."""
    K = len(p_stop)
    return sum(p * (k + 1) / K for k, p in enumerate(p_stop))


__all__ = ["LOOKS", "SequentialPlan", "decide", "decided", "expected_fraction", "plan", "simulate", "stop_probabilities",
           "z_bound"]
