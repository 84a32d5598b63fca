"""σ measured at the measurement's own time scale: the scatter of repeats, pooled over the run.

The σ of a difference (the station's noise model, or the windows' blocking) only knows the noise the
model declares or that is faster than a window; a drift the station never measured (a Gauss–Markov
process, a random walk, a thermal ramp) moves the difference of two window means without showing in
either. The repeats of one `measure` whose every repeat is a first step on the dead band (`approach`,
or a slew before each: the journal's history `first-step`) have the same true output change, so the
scatter of their differences is the noise of a difference with this dwell and dead time, drift and
all. Per axis, over every such group g of n_g ≥ 2 repeats,

    X = Σ_g Σ_i (d_gi − d̄_g)² / σ_gi²   (d̄_g weighted by 1/σ_gi²),   ν = Σ_g (n_g − 1),

with σ_gi the σ each measurement was judged with, and, on a table that declares its step
repeatability (`table.errors`), that term of the measurement's budget added in quadrature: each
repeat's true increment differs by it, so the scatter holds it besides the noise (the budget's other
terms are the same for every repeat of one pose and leave the scatter alone). Null differences join them: where a measurement's
before window follows the previous one's after window at the same commanded pose, with no move, no
approach and no longer gap than that measurement's dead time between them, the two windows differ by
noise alone, at this dwell, drift included, in time the procedure spends anyway; each adds
(d_j/σ_j)² to X and one degree of freedom (σ_j the earlier measurement's, d_j corrected for a linear
drift the run found). If σ is right, X ~ χ²_ν; the model is rejected
when X exceeds its upper χ² quantile at REJECT_P. Then σ comes from the data: each σ_gi is scaled by
ρ = √(X/ν), and k is widened to the Student-t quantile for ν degrees of freedom. Only an excess
rejects: a scatter below the model keeps the model's σ (the cautious side).
"""

from __future__ import annotations

import math

from tiltlab.engine.base.frozen import record
from tiltlab.engine.model.statistics.chi2 import chi2_sf
# the rejection level, in the model: the plan's characteristic counts this test's false rejections
from tiltlab.engine.model.statistics.scatter_test import REJECT_P


@record
class ScatterCheck:
    axis: str
    dof: int  # ν = Σ (n_g − 1) over the groups of first-step repeats
    groups: int
    chi2: float | None  # X
    p_value: float | None  # P(χ²_ν ≥ X)
    ratio: float | None  # ρ = √(X/ν): the data's σ over the σ judged with
    rejected: bool
    null_pairs: int = 0  # null differences among the ν degrees of freedom

    def sentence(self) -> str:
        """The one sentence the verdict and the report give when the data reject σ."""
        if self.null_pairs:
            parts = ([f"the scatter of repeats over {self.groups} steps"] if self.groups else []) + [
                f"{self.null_pairs} null differences (consecutive windows with no move between them)"]
            what = f"{' and '.join(parts)} ({self.dof} degrees of freedom) reject"
        else:
            what = f"the scatter of repeats ({self.dof} degrees of freedom over {self.groups} steps) rejects"
        return (f"{what} the station's σ (χ² p = {self.p_value:.2g}): σ is taken from the data, {self.ratio:.2f}× "
                f"the model's, with a Student-t factor for {self.dof} degrees of freedom")


def repeatability_g(m, axis: str) -> float:
    """The measurement's step-repeatability term of its budget on `axis` (0 without one): the part of
    its expected increment that differs from repeat to repeat."""
    terms = (getattr(m, "budget", None) or {}).get("terms_g") or {}
    return float((terms.get("step_repeatability") or {}).get(axis) or 0.0)


def first_step_groups(measurements, axis: str) -> list[list]:
    """The repeat groups (consecutive repeats of one measure, as `group_repeats` forms them) of the
    AxisResults of `axis` where the axis is measured in every repeat, every repeat is a first step,
    and each has a difference and a σ; groups of one are left out (they hold no scatter). Each entry
    is (AxisResult, the σ of its difference's scatter: σ and the step repeatability in quadrature)."""
    groups, cur, key = [], [], None
    for m in measurements:
        p = m.planned
        k = (p.step, p.line, p.label, tuple(sorted(p.move_deg.items())), tuple(p.axes))
        if p.repeat <= 1 or k != key:
            if cur:
                groups.append(cur)
            cur, key = [], k
        cur.append(m)
    if cur:
        groups.append(cur)
    out = []
    for g in groups:
        rs = [m.results.get(axis) for m in g]
        if (len(g) >= 2 and all(axis in m.planned.axes and m.planned.history.get(axis) == "first-step" for m in g)
                and all(r is not None and r.difference_g is not None and r.sigma_g for r in rs)):
            out.append([(r, math.hypot(r.sigma_g, repeatability_g(m, axis))) for m, r in zip(g, rs)])
    return out


# Two windows are of one dwell when their lengths agree this closely (the scan quantises a window's
# ends to its period).
SAME_DWELL = 0.01


def _span(w) -> float:
    return w.t1 - w.t0


def null_pairs(measurements, axis: str, ramp=None) -> list[tuple[float, float]]:
    """(d, σ) of every null difference of `axis`: the previous measurement's after window and this
    one's before window, where nothing moved between them (module docstring); `ramp`: a
    ramp.RampCheck that found a linear drift, which each d is corrected for."""
    out = []
    for m0, m1 in zip(measurements, measurements[1:]):
        p0, p1 = m0.planned, m1.planned
        if not (p0.design == p1.design == "before-after" and axis in p0.axes and axis in p1.axes):
            continue
        if any(p1.approach_deg.values()) or None in (m0.before, m0.after, m1.before):
            continue
        a, b = m0.after, m1.before
        if a.mean_g.get(axis) is None or b.mean_g.get(axis) is None:
            continue
        frames = set(p0.pose_deg) | set(p1.pose_deg)
        if any(abs(p0.pose_deg.get(k, 0.0) + p0.move_deg.get(k, 0.0) - p1.pose_deg.get(k, 0.0)) > 1e-9 for k in frames):
            continue
        gap, dead = b.t0 - a.t1, a.t0 - m0.before.t1
        if not (0.0 <= gap <= dead + 1e-6) or abs(_span(a) - _span(b)) > SAME_DWELL * _span(a):
            continue
        r0 = m0.results.get(axis)
        if r0 is None or not r0.sigma_g:
            continue
        d = b.mean_g[axis] - a.mean_g[axis]
        if ramp is not None and ramp.detected:
            d -= ramp.slope_g_per_s * 0.5 * ((b.t0 + b.t1) - (a.t0 + a.t1))
        out.append((d, r0.sigma_g))
    return out


def scatter_check(measurements, axis: str, ramp=None) -> ScatterCheck:
    groups = first_step_groups(measurements, axis)
    nulls = null_pairs(measurements, axis, ramp)
    dof = sum(len(g) - 1 for g in groups) + len(nulls)
    if dof == 0:
        return ScatterCheck(axis, 0, 0, None, None, None, False)
    x = sum((d / sigma) ** 2 for d, sigma in nulls)
    for g in groups:
        # the inverse-variance weighted mean: then X is χ²_{n−1} per group also where σ differs in it
        w = [1.0 / sd ** 2 for _, sd in g]
        mean = sum(wi * r.difference_g for wi, (r, _) in zip(w, g)) / sum(w)
        x += sum(((r.difference_g - mean) / sd) ** 2 for r, sd in g)
    p = chi2_sf(x, dof)
    return ScatterCheck(axis, dof, len(groups), x, p, math.sqrt(x / dof), p < REJECT_P, len(nulls))


__all__ = ["REJECT_P", "SAME_DWELL", "ScatterCheck", "first_step_groups", "null_pairs", "repeatability_g", "scatter_check"]
