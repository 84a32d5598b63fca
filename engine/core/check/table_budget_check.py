"""The dry run's budget of the table's errors (W465): for each measurement on a station that declares
`table.errors`, the expected increment's standard uncertainty u(e) per measured axis (engine/model/
budget.py, the numbers the report will give), and a warning when the table's terms dominate the noise.

W465 is given for a measured axis when u(e) is above the noise σ of the estimate (the table, not the
sensor, then sets how well the step is known: below ten times the step repeatability a step's increment
is uncertain by more than 14 % of itself), or when k·u(e) reaches half of |e| (the report's verdict
could not call the step resolved even for a perfect sensor). docs/checking.md, W465.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.model import criteria
from tiltlab.engine.model.table_errors.budget import budget
from tiltlab.engine.model.gimbal import AXES, FRAMES

ARCSEC = math.pi / 180.0 / 3600.0


def predict(checker, m) -> None:
    """Fill m.expected_sigma_g and m.budget_dominant (measured axes) from the station's declared errors."""
    geom = checker.geom
    if geom.errors is None or not geom.errors.declared:
        return
    pose = np.array(m.pose_rad)
    move = np.array([math.radians(m.planned.move_deg.get(f, 0.0)) for f in FRAMES])
    b = budget(geom, pose, move)
    for j, a in enumerate(AXES):
        if a in m.planned.axes:
            m.expected_sigma_g[a] = float(b.combined_g[0, j])
            m.budget_dominant[a] = b.dominant(0, j) or ""


def warn(checker, s, m, where: str) -> None:
    """W465 for the measured axes whose expected increment the table's errors make too uncertain."""
    if not m.expected_sigma_g:
        return
    k = checker.k_sigma
    share = criteria.margin(criteria.FRACTION)
    weak = []
    for a in m.planned.axes:
        u, e = m.expected_sigma_g.get(a, 0.0), abs(m.planned.expected_g[a])
        if m.status.get(a) != "ok" or not u:
            continue
        sigma = m.sigma_axes_g.get(a, m.sigma_g)
        if u > sigma or k * u >= share * e:
            weak.append((a, u, e, sigma))
    if not weak or checker.again(s.loc, "warning", "W465"):
        return
    parts = "; ".join(f"{a}: u(e) = {u:.2e} g ({100 * u / e:.2g} % of |e| = {e:.2e} g) against the noise σ = "
                      f"{sigma:.2e} g, dominant term {m.budget_dominant.get(a) or 'the table'}"
                      for a, u, e, sigma in weak)
    rep = checker.station.table_errors.step_repeatability_rad
    steps = [(f, abs(math.radians(m.planned.move_deg.get(f, 0.0))), rep[i]) for i, f in enumerate(FRAMES)]
    small = [f"the {f} step of {d / ARCSEC:.3g}″ is {d / r:.3g}× its step repeatability {r / ARCSEC:.3g}″"
             for f, d, r in steps if d and r and d < 10 * r]
    checker.add(s.loc, "warning", "W465",
                f"{where}: the table's declared errors dominate the expected increment's uncertainty: {parts}"
                + (f" ({', '.join(small)}, below ten times)" if small else ""),
                "a larger step (at least ten times the step repeatability), a pose where the dominant term "
                "matters less, or a better-known table (smaller u in table.errors); the report would widen the "
                "ratio's bounds by it (docs/model.md, \"The uncertainty budget\")")
