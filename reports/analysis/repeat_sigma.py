"""σ measured at the measurement's own time scale: the scatter of repeats, pooled over the run.

The σ of a difference (the station's noise model, or the windows' blocking) only knows the noise the
model declares or that is faster than a window; a drift the station never measured (a Gauss–Markov
process, a random walk, a thermal ramp) moves the difference of two window means without showing in
either. The repeats of one `measure` whose every repeat is a first step on the dead band (`approach`,
or a slew before each: the journal's history `first-step`) have the same true output change, so the
scatter of their differences is the noise of a difference with this dwell and dead time, drift and
all. Per axis, over every such group g of n_g ≥ 2 repeats,

    X = Σ_g Σ_i (d_gi − d̄_g)² / σ_gi²   (d̄_g weighted by 1/σ_gi²),   ν = Σ_g (n_g − 1),

with σ_gi the σ each measurement was judged with. If σ is right, X ~ χ²_ν; the model is rejected
when X exceeds its upper χ² quantile at REJECT_P. Then σ comes from the data: each σ_gi is scaled by
ρ = √(X/ν), and k is widened to the Student-t quantile for ν degrees of freedom. Only an excess
rejects: a scatter below the model keeps the model's σ (the cautious side).
"""

from __future__ import annotations

import math

from scipy.stats import chi2

from tiltlab.engine.base.frozen import record

# The upper-tail probability at which the scatter of repeats rejects the σ the run was judged with: 1 %
# (a test per axis and run; a false rejection costs only a wider interval, never a false verdict).
REJECT_P = 0.01


@record
class ScatterCheck:
    axis: str
    dof: int  # ν = Σ (n_g − 1) over the groups of first-step repeats
    groups: int
    chi2: float | None  # X
    p_value: float | None  # P(χ²_ν ≥ X)
    ratio: float | None  # ρ = √(X/ν): the data's σ over the σ judged with
    rejected: bool

    def sentence(self) -> str:
        """The one sentence the verdict and the report give when the data reject σ."""
        return (f"the scatter of repeats ({self.dof} degrees of freedom over {self.groups} steps) rejects the "
                f"station's σ (χ² p = {self.p_value:.2g}): σ is taken from the data, {self.ratio:.2f}× the "
                f"model's, with a Student-t factor for {self.dof} degrees of freedom")


def first_step_groups(measurements, axis: str) -> list[list]:
    """The repeat groups (consecutive repeats of one measure, as `group_repeats` forms them) of the
    AxisResults of `axis` where the axis is measured in every repeat, every repeat is a first step,
    and each has a difference and a σ; groups of one are left out (they hold no scatter)."""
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
            out.append(rs)
    return out


def scatter_check(measurements, axis: str) -> ScatterCheck:
    groups = first_step_groups(measurements, axis)
    dof = sum(len(g) - 1 for g in groups)
    if dof == 0:
        return ScatterCheck(axis, 0, 0, None, None, None, False)
    x = 0.0
    for g in groups:
        # the inverse-variance weighted mean: then X is χ²_{n−1} per group also where σ differs in it
        w = [1.0 / r.sigma_g ** 2 for r in g]
        mean = sum(wi * r.difference_g for wi, r in zip(w, g)) / sum(w)
        x += sum(((r.difference_g - mean) / r.sigma_g) ** 2 for r in g)
    p = float(chi2.sf(x, dof))
    return ScatterCheck(axis, dof, len(groups), x, p, math.sqrt(x / dof), p < REJECT_P)


__all__ = ["REJECT_P", "ScatterCheck", "first_step_groups", "scatter_check"]
