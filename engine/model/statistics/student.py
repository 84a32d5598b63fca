"""The Student-t factor that widens k when σ rests on few degrees of freedom: the reports' verdicts
(reports/analysis/measurements.py `judge`) and the plan's operating characteristic use the one rule."""

from __future__ import annotations

import math


def student_k(k: float, dof: float | None) -> float:
    """The Student-t quantile with the one-sided confidence of a normal k (k = 3: 99.865 %) for `dof`
    degrees of freedom (Abramowitz & Stegun 26.7.5, to 4th order; within ~1 % for dof >= 7).

    A window whose noise is correlated over long stretches leaves blocking few blocks, so its σ is itself
    uncertain; widening k by the t quantile keeps the verdict's confidence what it claims."""
    if dof is None or not math.isfinite(dof) or dof > 1e6:
        return k
    v = max(float(dof), 1.0)
    x = k
    g1 = (x ** 3 + x) / 4
    g2 = (5 * x ** 5 + 16 * x ** 3 + 3 * x) / 96
    g3 = (3 * x ** 7 + 19 * x ** 5 + 17 * x ** 3 - 15 * x) / 384
    g4 = (79 * x ** 9 + 776 * x ** 7 + 1482 * x ** 5 - 1920 * x ** 3 - 945 * x) / 92160
    return x + g1 / v + g2 / v ** 2 + g3 / v ** 3 + g4 / v ** 4
