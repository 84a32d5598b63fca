"""The dwell and the repeats of every rung of a resolution plan: the least station time at which every
rung gives the verdict the asked resolution implies, with the asked probability (docs/planning.md).

For a truth r equal to the asked resolution, a rung |e| ≥ r must be resolved and one below must fail.
Rung i with dwell τ (each window) and n repeats takes t_i = n·W·τ + o_i(n) of station time (W windows
per repeat, o_i the moves, settles and approach excursions the checker times) and gives its right
verdict with probability P_i(τ, n) (engine/model/plan/oc.py, with the σ of the station's noise model
for the design's windows at τ, every term of the model). The rungs are independent, so the plan asks

    minimise Σ t_i   subject to   Σ −ln P_i ≤ −ln P   (every rung right: P_all = Π P_i ≥ P),

less −ln(1 − REJECT_P) on the right when any rung repeats (the reports' test of σ, `choose`),

and P_all ≥ P makes the reports' bracket the narrowest one the ladder gives, around r, at least that
often. The objective and the constraint separate over rungs: for a multiplier λ each rung takes the
option of least t_i − λ·ln P_i, and λ is bisected to the smallest value that meets the constraint (a
Lagrangian relaxation over each rung's options: integer dwells of DWELLS, repeats 1 to MAX_REPEATS).
Repeats help a rung that must fail (any unresolved repeat fails it) and hurt one that must be resolved
(every repeat must be), so the options decide that too.

Pure functions on floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tiltlab.engine.model import noise
from tiltlab.engine.model.criteria import FRACTION, K_SIGMA, margin
from tiltlab.engine.model.plan.oc import group_probabilities, measurement_probabilities, right_verdict
from tiltlab.engine.model.statistics.scatter_test import REJECT_P

DWELLS = tuple(range(2, 1801))  # s: whole seconds, for a file a person reads
MAX_REPEATS = 3
WINDOWS = {"before-after": 2, "before-after-back": 3}


class Unreachable(ValueError):
    """No dwell and no number of repeats reaches the asked probability."""


@dataclass(frozen=True)
class RungQuestion:
    """What one rung must decide: its increments on the measured axes, the axes' noise models, the
    dead times of the design (s), and its overhead per number of repeats (s)."""

    expected_g: dict  # measured axis -> the model's exact increment (g)
    models: dict  # measured axis -> noise.NoiseModel
    dead_s: float
    back_dead_s: float
    overhead_s: dict  # repeats -> s


@dataclass(frozen=True)
class RungChoice:
    dwell_s: int
    repeats: int
    sigma_g: dict  # axis -> σ of one repeat's estimate
    p_right: float  # the worst axis' probability of the right verdict
    time_s: float


def sigmas(q: RungQuestion, design: str, dwells=DWELLS) -> dict:
    """axis -> σ (g) at each dwell of `dwells`, from the axis' noise model for the design's windows."""
    out = {}
    for axis, model in q.models.items():
        out[axis] = [float(s) for s in noise.sigma_grid(model, design, dwells, q.dead_s, q.back_dead_s)]
    return out


def options(q: RungQuestion, design: str, truth_g: float, k: float = K_SIGMA, fraction: float = FRACTION,
            dwells=DWELLS) -> list[RungChoice]:
    """Every (dwell, repeats) of the rung with its time and its probability of the right verdict."""
    sig = sigmas(q, design, dwells)
    w = WINDOWS[design]
    out = []
    for i, tau in enumerate(dwells):
        for n in range(1, MAX_REPEATS + 1):
            if n not in q.overhead_s:
                continue
            p = min(right_verdict(group_probabilities(measurement_probabilities(e, sig[a][i], truth_g, k, fraction), n),
                                  e, truth_g) for a, e in q.expected_g.items())
            out.append(RungChoice(int(tau), n, {a: sig[a][i] for a in q.expected_g}, p,
                                  n * w * tau + q.overhead_s[n]))
    return out


def _cost(c: RungChoice) -> float:
    return -math.log(c.p_right) if c.p_right > 0 else math.inf


def choose(questions: list[RungQuestion], design: str, truth_g: float, confidence: float,
           k: float = K_SIGMA, fraction: float = FRACTION, dwells=DWELLS) -> list[RungChoice]:
    """The least-time choice of every rung with P(every rung right) ≥ confidence; Unreachable when none has it.

    Repeats give the reports' in-run test of σ degrees of freedom (engine/model/plan/oc.py, assumption 5),
    and its false rejections (REJECT_P) re-judge the axis with a wider k: a choice with repeats counts
    them as lost, P ≥ (1 − REJECT_P)·Π P_i, one without has none. Both are tried and the shorter kept."""
    budget = -math.log(confidence)
    opts = []
    for q in questions:
        every = options(q, design, truth_g, k, fraction, dwells)
        o = [c for c in every if c.p_right > 0]
        if not o:
            least = min(every, key=lambda c: max(c.sigma_g.values()))
            e = min(abs(v) for v in q.expected_g.values())
            raise Unreachable(f"the {e * 1e6:.4g} µg rung cannot be judged at any dwell: the noise model's least σ "
                              f"is {max(least.sigma_g.values()) * 1e6:.3g} µg (at {least.dwell_s} s), and the "
                              f"criterion needs {k:g}σ below {margin(fraction):g} of the rung")
        opts.append(o)
    single = [[c for c in o if c.repeats == 1] for o in opts]
    tried = []
    if all(single):
        tried.append(_choose_within(single, budget))
    tried.append(_choose_within(opts, budget + math.log1p(-REJECT_P)))
    found = [c for c in tried if c is not None]
    if not found:
        best = [min(o, key=_cost) for o in opts]
        p = math.exp(-sum(_cost(c) for c in best))
        raise Unreachable(f"at most {p:.3g} of the plans' runs could give every rung its verdict "
                          f"(the longest dwell, {dwells[-1]} s, with the best number of repeats)")
    return min(found, key=lambda cs: sum(c.time_s for c in cs))


def _choose_within(opts: list[list[RungChoice]], budget: float) -> list[RungChoice] | None:
    """The least-time choice, one option per rung, with Σ −ln P_i ≤ budget; None when none has it."""
    best = [min(o, key=_cost) for o in opts]
    if budget <= 0 or sum(_cost(c) for c in best) > budget:
        return None

    def pick(lam: float) -> list[RungChoice]:
        return [min(o, key=lambda c: (c.time_s + lam * _cost(c), _cost(c))) for o in opts]

    lo, hi = 0.0, 1.0
    while sum(_cost(c) for c in pick(hi)) > budget:
        hi *= 2.0
        if hi > 1e15:
            return best
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if sum(_cost(c) for c in pick(mid)) > budget:
            lo = mid
        else:
            hi = mid
    chosen = pick(hi)
    # what the relaxation leaves: a shorter option of one rung that still meets the constraint
    improved = True
    while improved:
        improved = False
        total = sum(_cost(c) for c in chosen)
        for i, o in enumerate(opts):
            room = budget - (total - _cost(chosen[i]))
            cheaper = [c for c in o if c.time_s < chosen[i].time_s and _cost(c) <= room]
            if cheaper:
                chosen[i] = min(cheaper, key=lambda c: (c.time_s, _cost(c)))
                improved = True
                break
    return chosen
