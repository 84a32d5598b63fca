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
   lower < r ≤ upper;
5. the reports' in-run test of σ (reports/analysis/sigma/repeats.py): a plan's repeats are first steps
   (`approach: true`, so no null differences), ν = Σ (n_i − 1) over the axis' rungs; with σ right the
   test rejects with probability REJECT_P, and then every rung of the axis is judged again with σ·ρ,
   ρ = √(X/ν) for X in χ²_ν's rejected tail, and the Student-t k for ν (`axis_characteristic`: the
   rungs share that ρ, so the bracket is the mixture of the two branches). The rejection is taken as
   independent of the rungs' own verdicts: exact for a rung of one repeat (its difference is not in X);
   for a rung of n ≥ 2 any event's probability errs by less than REJECT_P (the rejected branch's weight),
   and tests/model/test_plan_oc.py holds the result to the reports' code.

Pure functions on floats; math only.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from tiltlab.engine.model.criteria import FRACTION, K_SIGMA, decidable
from tiltlab.engine.model.statistics.scatter_test import REJECT_P, rejection_nodes
from tiltlab.engine.model.statistics.student import student_k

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


def sigma_test_dof(repeats) -> int:
    """ν of the reports' scatter test on one axis of a plan: Σ (n − 1) over its rungs' repeats."""
    return sum(int(n) - 1 for n in repeats)


@dataclass(frozen=True)
class AxisCharacteristic:
    p_bracket: float  # P(the reports' bracket contains r)
    p_tight: float  # P(it is the ladder's narrowest around r)
    groups: tuple  # per rung: {resolved, failed, other}, the test of σ counted
    p_sigma_rejected: float  # P(the scatter test rejects σ): REJECT_P with ν ≥ 1, else 0


def axis_characteristic(rungs, true_resolution_g: float, k: float = K_SIGMA, fraction: float = FRACTION,
                        reject_p: float = REJECT_P, nodes: int | None = None) -> AxisCharacteristic:
    """The characteristic of one axis of rungs at a true r, with the reports' test of σ (assumption 5):
    the branch where σ stands, weight 1 − reject_p, and the rejected one, σ·ρ over χ²_ν's tail
    (engine/model/statistics/scatter_test.py, `nodes` points) with the t-widened k.

    A rung is (expected_g, σ_g of one repeat, repeats), judged by `measurement_probabilities`, or
    (expected_g, σ_g, repeats, verdicts) with verdicts(true_g, [(ρ, ν or None)]) giving one repeat's
    verdict probabilities per branch (a sequential measure: engine/model/plan/sequential_oc.py `rung_verdicts`)."""
    nu = sigma_test_dof(r[2] for r in rungs) if reject_p > 0 else 0
    branches = [(1.0 - reject_p if nu else 1.0, 1.0, None)]
    if nu:
        tail = rejection_nodes(nu, reject_p) if nodes is None else rejection_nodes(nu, reject_p, nodes)
        branches += [(w, rho, nu) for w, rho in tail]
    per_rung = []
    for r in rungs:
        e, s, n = r[0], r[1], r[2]
        if len(r) > 3 and r[3] is not None:
            ps = r[3](true_resolution_g, [(rho, dof) for _, rho, dof in branches])
        else:
            ps = [measurement_probabilities(e, s * rho, true_resolution_g, student_k(k, dof), fraction)
                  for _, rho, dof in branches]
        per_rung.append([group_probabilities(p, n) for p in ps])
    p_in = p_tight = 0.0
    groups = [{"resolved": 0.0, "failed": 0.0, "other": 0.0} for _ in rungs]
    for b, (w, _, _) in enumerate(branches):
        probs = [(abs(r[0]), per_rung[i][b]) for i, r in enumerate(rungs)]
        a, t = bracket_probability(probs, true_resolution_g)
        p_in += w * a
        p_tight += w * t
        for acc, (_, g) in zip(groups, probs):
            for key in acc:
                acc[key] += w * g[key]
    return AxisCharacteristic(p_in, p_tight, tuple(groups), reject_p if nu else 0.0)
