"""How far an output rounded to a step q (its LSB) can move a window's mean, given the noise that dithers it.

With Gaussian noise of σ_n per sample, E[Q(x + n)] − x = Σ_k (q/(πk))·(−1)^k·exp(−2π²k²σ_n²/q²)·sin(2πk x/q):
a periodic function of where the input x sits on the LSB grid. Its terms' magnitudes add up to the bound
β = min(q/2, Σ_k (q/(πk))·exp(−2π²k²σ_n²/q²)): for σ_n ≥ q/2 below 0.3 % of q (the noise dithers it
away), for σ_n → 0 the rounding's own q/2. The error does not average down with the dwell and is the
same in every repeat at one pose; averaged over starting points spread evenly over one LSB it vanishes.
Shared by the checker (W466, from the station's declared `imu.lsb`) and the reports (from the data),
with the rule of a `spread` that puts the repeats' starts evenly over one LSB.
"""

from __future__ import annotations

import math

# How close a `spread` must come to a whole number m of LSBs (m prime to the repeats n, so that the n
# starting points fall evenly on one LSB) for the mean over them to be unbiased: the residual bias is
# about this fraction of the rounding's amplitude.
SPREAD_TOLERANCE = 0.05

# Terms of the series summed (the k-th is damped by exp(−2π²k²σ_n²/q²) and falls as 1/k).
TERMS = 200


def rounding_bound(lsb: float, noise: float) -> float:
    """β, the bound of a window mean's error for an output step `lsb` and `noise` per sample (same unit)."""
    if lsb <= 0:
        return 0.0
    a = 2.0 * math.pi ** 2 * noise ** 2 / (lsb * lsb)
    return min(0.5 * lsb, sum(lsb / (math.pi * k) * math.exp(-a * k * k) for k in range(1, TERMS + 1)))


def spread_lsbs(spread_deg: float, move_deg: float, expected_g: float, lsb: float, repeats: int) -> int | None:
    """The whole number m of LSBs of the output that a `spread` of `spread_deg` along a step of `move_deg`
    (its largest frame's) covers, where the n = `repeats` starting points then fall evenly on one LSB:
    within SPREAD_TOLERANCE of m, and m prime to n. None otherwise. Shared by the checker (is the design
    the one that decides?) and the reports (may the repeats be judged on their mean?)."""
    cover = spread_deg / move_deg * abs(expected_g) / lsb if move_deg else 0.0
    m = round(cover)
    if m < 1 or abs(cover - m) > SPREAD_TOLERANCE * m or math.gcd(m, repeats) != 1:
        return None
    return m


__all__ = ["SPREAD_TOLERANCE", "TERMS", "rounding_bound", "spread_lsbs"]
