"""A quantised output found from the data, and how far it can move a window's mean.

An output rounded to a step q (the LSB) with too little noise to dither it has a window mean that is
off from the input's by an amount set by where the input sits on the LSB grid: with Gaussian noise of
σ_n per sample, E[Q(x + n)] − x, a periodic function of x bounded by β (engine/model/statistics/rounding.py).
The error does not average down with the dwell and is the same in every repeat at one pose, so
neither σ nor the scatter of repeats at one pose can cover it: a measurement whose windows can be off
by more than its σ is judged `quantised` (inconclusive), never resolved or unresolved from one pose.
Repeats whose starting points a `spread` put evenly over one LSB are judged on their mean instead
(measurements.spread_pooled), over which the error averages out.

The step q is found from the data: the distinct values of the first windows of the axis lie on one
grid (their gaps integer multiples of the smallest) with few values per window. σ_n is the station's
white density, N·√(rate/2), where the model gives one, else the windows' scatter less the rounding's
q²/12 (which for an undithered output leaves almost nothing: the cautious side).
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.base.frozen import record
from tiltlab.engine.model.statistics.rounding import rounding_bound

# Distinct values per window (median over the windows looked at) up to which an output counts as
# quantised: a dithered or continuous output has hundreds or thousands in a window of seconds.
FEW_LEVELS = 16
# Windows looked at per axis: the first ones decide, so a long run costs no more than a short one.
WINDOWS_LOOKED_AT = 8
# Gaps between levels within this fraction of an integer multiple of the smallest count as on one grid.
GRID_TOLERANCE = 1e-3


@record
class QuantCheck:
    axis: str
    lsb_g: float | None  # q, the output step found; None: not quantised
    levels: float  # median distinct values per window looked at
    noise_g: float | None  # σ_n per sample used for β
    bias_g: float | None  # β, the bound of a window mean's error

    @property
    def quantised(self) -> bool:
        return self.lsb_g is not None

    def sentence(self, bound_g: float) -> str:
        return (f"the output is quantised (LSB {self.lsb_g * 1e6:.3g} µg against {self.noise_g * 1e6:.2g} µg of noise "
                f"per sample): where the input sits on the LSB grid can move this estimate by up to "
                f"{bound_g * 1e6:.2g} µg, more than its σ, the same in every repeat; one pose cannot judge the step — "
                "spread the starting points over one LSB, or use steps much larger than the LSB")


def grid_step(levels: np.ndarray) -> float | None:
    """The common step of sorted distinct values, when every gap is a whole multiple of the smallest."""
    if levels.size < 2:
        return None
    gaps = np.diff(levels)
    q = float(gaps.min())
    if q <= 0:
        return None
    m = gaps / q
    return q if bool(np.all(np.abs(m - np.round(m)) <= GRID_TOLERANCE * np.maximum(1.0, m))) else None


def quant_check(measurements, samples, axis: str, model=None, rate: float | None = None) -> QuantCheck:
    """Whether `axis`' output is quantised, from the first windows of the measurements of it."""
    from tiltlab.engine.lang.signals import AXES

    col = AXES.index(axis)
    per_window, values, var = [], [], []
    for m in measurements:
        if axis not in m.planned.axes:
            continue
        for w in (m.before, m.after, m.back):
            if w is None or w.n < 3:
                continue
            x = np.asarray(samples.accel[samples.window(w.t0, w.t1), col], dtype=np.float64)
            u = np.unique(x)
            per_window.append(u.size)
            values.append(u)
            var.append(float(x.var()))
            if len(per_window) >= WINDOWS_LOOKED_AT:
                break
        if len(per_window) >= WINDOWS_LOOKED_AT:
            break
    if not per_window:
        return QuantCheck(axis, None, 0.0, None, None)
    levels = float(np.median(per_window))
    if levels > FEW_LEVELS:
        return QuantCheck(axis, None, levels, None, None)
    q = grid_step(np.unique(np.concatenate(values)))
    if q is None:
        return QuantCheck(axis, None, levels, None, None)
    if model is not None and model.density and rate:
        noise = model.density * math.sqrt(rate / 2.0)
    else:
        noise = math.sqrt(max(float(np.median(var)) - q * q / 12.0, 0.0))
    return QuantCheck(axis, q, levels, noise, rounding_bound(q, noise))


__all__ = ["FEW_LEVELS", "QuantCheck", "grid_step", "quant_check"]
