"""The dwell and the repeats of every rung of a resolution plan: the least station time at which every
rung gives the verdict the asked resolution implies, with the asked probability (docs/planning.md).

For a truth r equal to the asked resolution, a rung |e| ≥ r must be resolved and one below must fail.
Rung i with dwell τ (each window) and n repeats takes t_i = n·W·τ + o_i(n) of station time (W windows
per repeat, o_i the moves, settles and approach excursions the checker times) and gives its right
verdict with probability P_i(τ, n) (engine/model/plan/oc.py, with the σ of the station's noise model
for the design's windows at τ, every term of the model). The rungs are independent, so the plan asks

    minimise Σ t_i   subject to   Σ −ln P_i ≤ −ln P   (every rung right: P_all = Π P_i ≥ P),

less −ln(1 − REJECT_P) on the right when any rung repeats (the reports' test of σ, `choose`); with
a before-after design a rung may also end its after windows by the sequential test (`stop_when_decided`,
engine/model/plan/sequential_oc.py), and t_i is then its expected station time,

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
from dataclasses import dataclass, replace

import numpy as np

from tiltlab.engine.model import noise
from tiltlab.engine.model.criteria import FRACTION, K_SIGMA, margin
from tiltlab.engine.model.plan.oc import group_probabilities, measurement_probabilities, right_verdict
from tiltlab.engine.model.plan.sequential_oc import SequentialAxis, measure_characteristic
from tiltlab.engine.model.statistics import sequential as seq_test
from tiltlab.engine.model.statistics.scatter_test import REJECT_P

DWELLS = tuple(range(2, 1801))  # s: whole seconds, for a file a person reads
MAX_REPEATS = 3
# `stop_when_decided: P` the plan may write (before-after only, E128): the smallest round P whose z,
# Φ⁻¹(1 − (1 − P)/4) = 3.02, is at least the criterion's k = 3, so a stopped window's verdict is never
# less sure than a whole window's
SEQ_CONFIDENCE = 0.995
# the dwells a sequential option is integrated at (engine/model/plan/sequential_oc.py costs milliseconds
# each): whole seconds a factor of about 1.1 apart
SEQ_DWELLS = tuple(sorted({min(1800, max(2, round(2 * 1.1 ** i))) for i in range(72)}))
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
    sigma_g: dict  # axis -> σ of one repeat's estimate (the whole window's)
    p_right: float  # the worst axis' probability of the right verdict
    time_s: float  # the longest: every window its whole dwell (what `tiltlab check` gives as duration_s)
    expected_time_s: float  # the mean: a sequential after window ends at its expected look
    stop_when_decided: float | None = None  # the sequential test's P, or None: fixed windows
    looks_sigma_g: dict | None = None  # axis -> σ of the difference at each look (sequential only)
    fixed_time_s: float | None = None  # a sequential choice: the least time of a fixed one as likely right


def sigmas(q: RungQuestion, design: str, dwells=DWELLS) -> dict:
    """axis -> σ (g) at each dwell of `dwells`, from the axis' noise model for the design's windows."""
    out = {}
    for axis, model in q.models.items():
        out[axis] = [float(s) for s in noise.sigma_grid(model, design, dwells, q.dead_s, q.back_dead_s)]
    return out


def options(q: RungQuestion, design: str, truth_g: float, k: float = K_SIGMA, fraction: float = FRACTION,
            dwells=DWELLS, sequential: bool = False, seq_dwells=SEQ_DWELLS) -> list[RungChoice]:
    """Every (dwell, repeats) of the rung with its times and its probability of the right verdict; with
    `sequential` (before-after only) also every (dwell of seq_dwells, repeats) with `stop_when_decided:
    SEQ_CONFIDENCE`, whose verdicts and expected after window the sequential characteristic gives."""
    sig = sigmas(q, design, dwells)
    w = WINDOWS[design]
    out = []
    for i, tau in enumerate(dwells):
        for n in range(1, MAX_REPEATS + 1):
            if n not in q.overhead_s:
                continue
            p = min(right_verdict(group_probabilities(measurement_probabilities(e, sig[a][i], truth_g, k, fraction), n),
                                  e, truth_g) for a, e in q.expected_g.items())
            t = n * w * tau + q.overhead_s[n]
            out.append(RungChoice(int(tau), n, {a: sig[a][i] for a in q.expected_g}, p, t, t))
    if sequential and design == "before-after":
        out += sequential_options(q, truth_g, fraction, seq_dwells)
    return out


def looks_sigmas(q: RungQuestion, dwells) -> dict:
    """axis -> [(σ at look 1, …, σ at look K)] per dwell: the before window whole, the after window k/K of it."""
    K = seq_test.LOOKS
    out = {}
    for axis, model in q.models.items():
        cols = [noise.sigma_grid(model, "before-after", dwells, q.dead_s, after_fraction=j / K) for j in range(1, K + 1)]
        out[axis] = [tuple(float(c[i]) for c in cols) for i in range(len(dwells))]
    return out


def sequential_options(q: RungQuestion, truth_g: float, fraction: float = FRACTION,
                       dwells=SEQ_DWELLS, confidence: float = SEQ_CONFIDENCE) -> list[RungChoice]:
    """The rung's before-after options with `stop_when_decided: confidence`: each repeat's after window ends
    at the first look where every axis is decided, so its expected time is n·(τ + E[after]) + o(n)."""
    z = seq_test.z_bound(confidence)
    looks = looks_sigmas(q, dwells)
    out = []
    for i, tau in enumerate(dwells):
        axes = {a: SequentialAxis(e, looks[a][i]) for a, e in q.expected_g.items()}
        oc = measure_characteristic(axes, truth_g, z, fraction=fraction)
        frac = oc.expected_fraction()
        for n in range(1, MAX_REPEATS + 1):
            if n not in q.overhead_s:
                continue
            p = min(right_verdict(group_probabilities(oc.verdicts[a], n), e, truth_g) for a, e in q.expected_g.items())
            out.append(RungChoice(int(tau), n, {a: looks[a][i][-1] for a in q.expected_g}, p,
                                  n * 2 * tau + q.overhead_s[n], n * (1.0 + frac) * tau + q.overhead_s[n],
                                  confidence, {a: looks[a][i] for a in q.expected_g}))
    return out


def _cost(c: RungChoice) -> float:
    return -math.log(c.p_right) if c.p_right > 0 else math.inf


def choose(questions: list[RungQuestion], design: str, truth_g: float, confidence: float,
           k: float = K_SIGMA, fraction: float = FRACTION, dwells=DWELLS, sequential: bool = False) -> list[RungChoice]:
    """The least-time choice of every rung with P(every rung right) ≥ confidence; Unreachable when none has it.

    Repeats give the reports' in-run test of σ degrees of freedom (engine/model/plan/oc.py, assumption 5),
    and its false rejections (REJECT_P) re-judge the axis with a wider k: a choice with repeats counts
    them as lost, P ≥ (1 − REJECT_P)·Π P_i, one without has none. Both are tried and the shorter kept.
    The time minimised is the expected one: a sequential option (`sequential`, before-after) is taken
    where its mean station time is below that of every fixed option that reaches the same probability."""
    budget = -math.log(confidence)
    opts = []
    for q in questions:
        every = options(q, design, truth_g, k, fraction, dwells, sequential)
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
    found = [[_against_fixed(c, o) for c, o in zip(cs, opts)] for cs in tried if cs is not None]
    if not found:
        best = [min(o, key=_cost) for o in opts]
        p = math.exp(-sum(_cost(c) for c in best))
        raise Unreachable(f"at most {p:.3g} of the plans' runs could give every rung its verdict "
                          f"(the longest dwell, {dwells[-1]} s, with the best number of repeats)")
    return min(found, key=lambda cs: sum(c.expected_time_s for c in cs))


def _against_fixed(c: RungChoice, opts: list[RungChoice]) -> RungChoice:
    """A sequential choice with the least station time of the rung's fixed options that are right at least
    as often (inf: none is), what the file's comment compares it with."""
    if c.stop_when_decided is None:
        return c
    fixed = [o.time_s for o in opts if o.stop_when_decided is None and o.p_right >= c.p_right]
    return replace(c, fixed_time_s=min(fixed) if fixed else math.inf)


def _choose_within(opts: list[list[RungChoice]], budget: float) -> list[RungChoice] | None:
    """The least-time choice, one option per rung, with Σ −ln P_i ≤ budget; None when none has it."""
    best = [min(o, key=_cost) for o in opts]
    if budget <= 0 or sum(_cost(c) for c in best) > budget:
        return None

    times = [np.array([c.expected_time_s for c in o]) for o in opts]
    costs = [np.array([_cost(c) for c in o]) for o in opts]

    def pick(lam: float) -> list[RungChoice]:
        out = []
        for o, t, c in zip(opts, times, costs):
            v = t + lam * c
            tied = np.flatnonzero(v == v.min())  # ties: the likelier option
            out.append(o[int(tied[np.argmin(c[tied])])])
        return out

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
            cheaper = [c for c in o if c.expected_time_s < chosen[i].expected_time_s and _cost(c) <= room]
            if cheaper:
                chosen[i] = min(cheaper, key=lambda c: (c.expected_time_s, _cost(c)))
                improved = True
                break
    return chosen
