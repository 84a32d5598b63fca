"""The operating characteristic of a resolution plan: the probability of each verdict, before the run.

A measurement of a rung e (the model's expected increment, |e|) on a triad of true resolution r is
judged by the criterion of engine/model/criteria.py, as the reports apply it
(reports/analysis/measurements.py `judge`): with d the observed difference projected on sign(e) and σ
the noise model's standard error of the estimate,

- below-noise   when k·σ ≥ max(f, 1 − f)·|e| (no outcome could decide),
- resolved      when d − k·σ ≥ f·|e|,
- unresolved    when d + k·σ <  f·|e|,
- inconclusive  otherwise.

What it assumes (docs/planning.md says it in words):

1. the sensor's response is IEEE 1293's dead band, a play of width r re-centred before each repeat
   (`approach: true`, and the excursion of `design: before-after-back`): the true output change is
   max(0, |e| − r/2), so the 50 % line falls at |e| = r (the simulator's physics, docs/dsl.md);
2. d is normal around that change with the σ the station's noise model gives the design's windows
   (engine/model/noise.py, all its terms): the report's σ when the run's noise is that of the model;
3. repeats are independent, and a rung's group verdict is the reports' (`group_verdict`): resolved
   only when every repeat is; failed (unresolved, or mixed) when any repeat is unresolved;
4. rungs are independent of each other, and the bracket is the reports' (`resolution_bracket`): lower
   the largest failed rung, upper the smallest resolved rung above it; it contains r when
   lower < r ≤ upper.

Pure functions on floats; math only.
"""

from __future__ import annotations

import itertools
import math

from tiltlab.engine.model.criteria import FRACTION, K_SIGMA, decidable

VERDICTS = ("resolved", "unresolved", "inconclusive", "below-noise")


def phi(x: float) -> float:
    """The standard normal distribution function."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def true_change(expected_g: float, true_resolution_g: float) -> float:
    """The dead band's output change for a first step of |e| on a triad of resolution r (g)."""
    return max(0.0, abs(expected_g) - 0.5 * true_resolution_g)


def measurement_probabilities(expected_g: float, sigma_g: float, true_resolution_g: float,
                              k: float = K_SIGMA, fraction: float = FRACTION) -> dict[str, float]:
    """P(verdict) of one measurement: the four verdicts of `judge`, summing to 1."""
    e = abs(expected_g)
    if sigma_g <= 0:  # a noiseless estimate decides by the point value, as judge does for σ = 0
        d = true_change(e, true_resolution_g)
        res = d >= fraction * e
        return {"resolved": float(res), "unresolved": float(not res), "inconclusive": 0.0, "below-noise": 0.0}
    if not decidable(e, sigma_g, k, fraction):
        return {"resolved": 0.0, "unresolved": 0.0, "inconclusive": 0.0, "below-noise": 1.0}
    mu = true_change(e, true_resolution_g)
    p_res = phi((mu - fraction * e) / sigma_g - k)
    p_unres = phi((fraction * e - mu) / sigma_g - k)
    return {"resolved": p_res, "unresolved": p_unres, "inconclusive": max(0.0, 1.0 - p_res - p_unres),
            "below-noise": 0.0}


def group_probabilities(p: dict[str, float], repeats: int) -> dict[str, float]:
    """(resolved, failed, other) of a rung's `repeats` independent repeats under the reports' group
    verdict: resolved when all are resolved; failed (unresolved or mixed) when any is unresolved;
    otherwise inconclusive or untestable, which the bracket does not use."""
    n = int(repeats)
    pr, pu = p["resolved"], p["unresolved"]
    resolved = pr ** n
    failed = 1.0 - (1.0 - pu) ** n
    return {"resolved": resolved, "failed": failed, "other": max(0.0, 1.0 - resolved - failed)}


def right_verdict(group: dict[str, float], expected_g: float, true_resolution_g: float) -> float:
    """P(the rung's group verdict is the one r implies): resolved for |e| ≥ r, failed below."""
    return group["resolved"] if abs(expected_g) >= true_resolution_g else group["failed"]


def bracket_probability(rungs: list[tuple[float, dict[str, float]]], true_resolution_g: float) -> tuple[float, float]:
    """(p_bracket, p_tight) for rungs [(|e|, group probabilities)]: P(lower < r ≤ upper), the reports'
    bracket containing r, and P(it is the narrowest the ladder gives: its two rungs either side of r).

    Enumerated over every rung's outcome (3^m cases; a plan has a handful of rungs per axis)."""
    es = [abs(e) for e, _ in rungs]
    below = [e for e in es if e < true_resolution_g]
    above = [e for e in es if e >= true_resolution_g]
    tight = (max(below) if below else None, min(above) if above else None)
    p_in = p_tight = 0.0
    for outcome in itertools.product(("resolved", "failed", "other"), repeat=len(rungs)):
        p = 1.0
        for (_, g), o in zip(rungs, outcome):
            p *= g[o]
        if p == 0.0:
            continue
        failed = [e for e, o in zip(es, outcome) if o == "failed"]
        lower = max(failed) if failed else None
        resolved = [e for e, o in zip(es, outcome) if o == "resolved" and (lower is None or e > lower)]
        upper = min(resolved) if resolved else None
        if lower is not None and upper is not None and lower < true_resolution_g <= upper:
            p_in += p
            if (lower, upper) == tight:
                p_tight += p
    return p_in, p_tight
