"""The χ² distribution's upper tail: the calibration's fit test and the reports' test of σ by the
scatter of repeats."""

from __future__ import annotations

import math


def chi2_sf(x: float, dof: int) -> float:
    """P(χ²_dof > x), the upper tail, for a whole number of degrees of freedom.

    For integer dof the regularized upper incomplete gamma Q(dof/2, x/2) is a finite sum (plus erfc
    for odd dof), so neither the model nor the reports need scipy.stats (its import alone outweighs a short
    run); each term is formed in logs, so neither a large x nor a large dof overflows.
    tests/model/test_chi2.py holds it to scipy's gammaincc.
    """
    if dof <= 0 or not math.isfinite(x):
        return math.nan
    if x <= 0.0:
        return 1.0
    h = x / 2.0
    if dof % 2 == 0:  # Q(m, h) = e^-h Σ_{i<m} h^i / i!
        terms = (-h + i * math.log(h) - math.lgamma(i + 1.0) for i in range(dof // 2))
        return min(1.0, math.fsum(math.exp(t) for t in terms))
    # Q(m + 1/2, h) = erfc(√h) + e^-h Σ_{1<=i<=m} h^(i-1/2) / Γ(i + 1/2)
    terms = (-h + (i - 0.5) * math.log(h) - math.lgamma(i + 0.5) for i in range(1, (dof - 1) // 2 + 1))
    return min(1.0, math.erfc(math.sqrt(h)) + math.fsum(math.exp(t) for t in terms))


def chi2_isf(p: float, dof: int) -> float:
    """The x with P(χ²_dof > x) = p, 0 < p < 1: chi2_sf inverted by bisection (it is monotone in x)."""
    if not (0.0 < p < 1.0) or dof <= 0:
        raise ValueError(f"chi2_isf needs 0 < p < 1 and dof ≥ 1, not p = {p}, dof = {dof}")
    lo, hi = 0.0, float(dof) + 10.0
    while chi2_sf(hi, dof) > p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_sf(mid, dof) > p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return 0.5 * (lo + hi)
