"""W466: the station declares an output step (`imu.lsb`) that its noise cannot dither, and a measure
cannot decide a step on it.

A window mean of an output rounded to q is off by up to β (engine/model/statistics/rounding.py, from q and the
white noise per sample N·√(rate/2)) depending on where the input sits on the LSB grid; a difference of
two windows by up to 2β, the same in every repeat at one pose. Where 2β exceeds the σ of the
difference, the report calls each such measurement `quantised` (reports/analysis/sigma/quantised.py) and no
plain design decides. What does: first-step repeats whose starting points spread evenly over one LSB
(`repeat: n`, `approach: true`, `spread:` one LSB along the step), judged on their mean
(reports/analysis/measurements.py `spread_pooled`), or steps much larger than the LSB. The warning sits
at the first measure that needs it; its hint names the spread (LSB·|step|/|expected increment|) and the
station time the fix adds (noise_trust.repeats_cost_s on the check's timeline).
"""

from __future__ import annotations

import math

from tiltlab.engine.core.check.noise_trust import (
    REPEATS_FOR_SIGMA,
    duration_words,
    repeat_groups,
    repeats_cost_s,
)
from tiltlab.engine.model.statistics.rounding import rounding_bound, spread_lsbs


def _spread_works(group, axis: str, lsb: float) -> bool:
    """Whether the group's repeats are the design that decides: first steps, a `spread` that puts
    their starts evenly over one LSB (rounding.spread_lsbs, the reports' rule)."""
    p = group[0].planned
    n = len(group)
    if n < 2 or p.spread_deg is None or any(m.planned.history.get(axis) != "first-step" for m in group):
        return False
    move = max(abs(v) for v in p.move_deg.values())
    return spread_lsbs(p.spread_deg, move, p.expected_g.get(axis, 0.0), lsb, n) is not None


def spread_angle_rad(m, lsb: float) -> float | None:
    """One LSB of the output along the measure's step, as an angle: LSB·|step|/|expected increment| on
    the measured axis that moves most."""
    p = m.planned
    e = max((abs(p.expected_g.get(a, 0.0)) for a in p.axes), default=0.0)
    move = max((abs(v) for v in p.move_deg.values()), default=0.0)
    return math.radians(move) * lsb / e if e and move else None


def warning(station, measurements):
    """(measurement, message, hint) of W466 at the first measure a declared LSB leaves undecidable, or None."""
    lsb = station.imu_lsb
    if not lsb or not measurements:
        return None
    needs, first, worst = [], None, None
    for g in repeat_groups(measurements):
        m = g[0]
        for a in m.planned.axes:
            noise = station.noise_models[a].density * math.sqrt(station.imu_rate / 2.0)
            beta = rounding_bound(lsb, noise)
            sigma = m.sigma_axes_g.get(a) or m.sigma_g
            if 2.0 * beta > sigma and not _spread_works(g, a, lsb):
                needs.append(m)
                if first is None:
                    first, worst = m, (a, noise, beta, sigma)
                break
    if first is None:
        return None
    a, noise, beta, sigma = worst
    n = max(REPEATS_FOR_SIGMA, first.repeats)
    angle = spread_angle_rad(first, lsb)
    spread = f"`spread: {angle * 1e6:.3g} urad`" if angle else "`spread:` one LSB along the step"
    # the starts' moves are folded into the approach's excursions: the repeats and approaches cost the time
    cost = repeats_cost_s(needs, n, design="before-after")  # a `spread` keeps before-after
    message = (f"the station declares an output step of {lsb * 1e6:.3g} µg (imu.lsb, LSB) against {noise * 1e6:.2g} µg "
               f"of noise per sample ({a}): where the input sits on the LSB grid moves a window mean by up to "
               f"{beta * 1e6:.2g} µg, a difference by up to {2 * beta * 1e6:.2g} µg against its σ of {sigma * 1e6:.2g} µg, "
               f"the same in every repeat at one pose; the report calls such a step quantised and {len(needs)} "
               f"measure{'s' if len(needs) != 1 else ''} cannot decide one")
    hint = (f"spread the starting points over one LSB: `repeat: {n}`, `approach: true` and {spread} on the measure "
            f"(one LSB along its step; the report then judges the mean of the repeats, σ from their scatter; about "
            f"{duration_words(abs(cost))} {'more' if cost >= 0 else 'less'} station time), or steps much larger than the LSB, where {2 * beta * 1e6:.2g} µg "
            "is a small part of the step")
    return first, message, hint


__all__ = ["spread_angle_rad", "warning"]
