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
from tiltlab.reports.analysis.resident import release_rows

# Distinct values per window (median over the windows looked at) up to which an output counts as
# quantised: a dithered or continuous output has hundreds or thousands in a window of seconds.
FEW_LEVELS = 16
# Windows looked at per axis: the first ones decide, so a long run costs no more than a short one.
WINDOWS_LOOKED_AT = 8
# Gaps between levels within this fraction of an integer multiple of the smallest count as on one grid.
GRID_TOLERANCE = 1e-3
# Rows of a window read at a time (the sample file's records of 2^16 rows are 3 MB).
BLOCK_ROWS = 1 << 16
# Distinct values of one window kept for the grid while the windows are read: more and the output is
# near continuous, its values read again only where the windows' median count still says "few".
KEEP_LEVELS = 4096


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


def distinct(x: np.ndarray) -> np.ndarray:
    """np.unique(x) for a 1-D float array, by its sorting method: the sorted distinct values, NaNs as
    one. np.unique first asks numpy.ma whether x is masked, and importing numpy.ma costs more than the
    8-step's whole check of its windows; the two differ at most in the sign of a zero (-0.0 and 0.0
    are one value to both), which no gap between levels can see."""
    s = np.sort(x)
    if s.size == 0:
        return s
    keep = np.empty(s.shape, dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    if np.isnan(s[-1]):  # NaNs sort last: the first one stands for them all, as np.unique's equal_nan
        first = int(np.searchsorted(s, s[-1], side="left"))
        keep[first] = True
        keep[first + 1:] = False
    return s[keep]


def _window_levels(samples, w, col: int, keep: bool):
    """(distinct values of the window's column `col` in BLOCK_ROWS rows at a time, or None unless
    `keep`; how many there are). Each block's pages of the memory-mapped file are given back once read
    (resident.release_rows): read whole, every window looked at stayed resident, its records six times
    the column (a run of hour-long dwells: 35 MB a window). The distinct values are those of the window
    read whole, whatever the blocks."""
    sl = samples.window(w.t0, w.t1)
    arrays = (samples.seq, samples.t, samples.accel, samples.temp)
    parts = []
    for r in range(sl.start, sl.stop, BLOCK_ROWS):
        e = min(r + BLOCK_ROWS, sl.stop)
        parts.append(distinct(np.asarray(samples.accel[r:e, col], dtype=np.float64)))
        release_rows(arrays, r, e)
    u = distinct(np.concatenate(parts)) if len(parts) > 1 else parts[0] if parts else np.empty(0)
    return (u if keep else None), int(u.size)


def _window_var(samples, w, col: int) -> float:
    """The window's variance, from the window read whole as numpy sums it; its pages given back."""
    sl = samples.window(w.t0, w.t1)
    v = float(np.asarray(samples.accel[sl, col], dtype=np.float64).var())
    release_rows((samples.seq, samples.t, samples.accel, samples.temp), sl.start, sl.stop)
    return v


def quant_check(measurements, samples, axis: str, model=None, rate: float | None = None) -> QuantCheck:
    """Whether `axis`' output is quantised, from the first windows of the measurements of it."""
    from tiltlab.engine.lang.signals import AXES

    col = AXES.index(axis)
    windows = []
    for m in measurements:
        if axis not in m.planned.axes:
            continue
        for w in (m.before, m.after, m.back):
            if w is None or w.n < 3:
                continue
            windows.append(w)
            if len(windows) >= WINDOWS_LOOKED_AT:
                break
        if len(windows) >= WINDOWS_LOOKED_AT:
            break
    if not windows:
        return QuantCheck(axis, None, 0.0, None, None)
    # a window's distinct values are kept only while there are few: a continuous output has as many as
    # samples, and is then judged by the counts alone (its values are read again only if they decide)
    per_window, values = [], []
    for w in windows:
        u, count = _window_levels(samples, w, col, keep=values is not None)
        per_window.append(count)
        if values is not None:
            values = values + [u] if count <= KEEP_LEVELS else None
    levels = float(np.median(per_window))
    if levels > FEW_LEVELS:
        return QuantCheck(axis, None, levels, None, None)
    if values is None:
        values = [_window_levels(samples, w, col, keep=True)[0] for w in windows]
    q = grid_step(distinct(np.concatenate(values)))
    if q is None:
        return QuantCheck(axis, None, levels, None, None)
    if model is not None and model.density and rate:
        noise = model.density * math.sqrt(rate / 2.0)
    else:
        var = [_window_var(samples, w, col) for w in windows]
        noise = math.sqrt(max(float(np.median(var)) - q * q / 12.0, 0.0))
    return QuantCheck(axis, q, levels, noise, rounding_bound(q, noise))


__all__ = ["FEW_LEVELS", "QuantCheck", "grid_step", "quant_check"]
