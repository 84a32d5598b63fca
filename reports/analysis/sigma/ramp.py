"""A linear drift of the whole run (a thermal ramp) found from the windows' own slopes.

A ramp of the bias at s g/s shifts every before/after difference by s·(m_after − m_before), the same
in every repeat: neither the scatter of repeats (reports/analysis/sigma/repeats.py) nor a window's σ
sees a bias that does not scatter. Each static window's least-squares slope sees it, though, and a run
holds many windows: per axis the mean slope ŝ of all of them, with its standard error from their
scatter (se = sd/√n, which includes whatever noise and slower drift moves a window's slope), is
significant when |ŝ| > k·se with k the Student-t quantile of the verdict's confidence (k_sigma = 3)
for n − 1 degrees of freedom. Then every estimate Σ c_i·mean_i is corrected by −ŝ·G, G = Σ c_i·m_i
(m_i the windows' centres), and its variance gains (G·se)². The before-after-back design has G = 0:
its weights already cancel a linear drift, and nothing changes.
"""

from __future__ import annotations

import math

from tiltlab.engine.base.frozen import record


@record
class RampCheck:
    axis: str
    windows: int  # static windows whose slopes were pooled
    slope_g_per_s: float | None  # ŝ
    se_g_per_s: float | None
    k: float | None  # the threshold factor used
    detected: bool

    def gain_s(self, spans, weights) -> float:
        """G = Σ c_i·m_i of an estimate (s): how much of a slope of 1 g/s it shows."""
        return sum(c * 0.5 * (a + b) for (a, b), c in zip(spans, weights))

    def sentence(self) -> str:
        return (f"the windows' slopes over the run show a linear drift of {self.slope_g_per_s * 3.6e9:.3g} µg/h "
                f"(± {self.se_g_per_s * 3.6e9:.2g} µg/h, {self.windows} windows): the difference is corrected "
                "for it and σ includes its uncertainty")


def ramp_check(measurements, axis: str, k_sigma: float, student_k) -> RampCheck:
    """The pooled slope of `axis` over the windows of the measurements that measure it."""
    slopes = []
    for m in measurements:
        if axis not in m.planned.axes:
            continue
        for w in (m.before, m.after, m.back):
            if w is not None and w.drift_g_per_s.get(axis) is not None and w.n >= 3:
                slopes.append(float(w.drift_g_per_s[axis]))
    n = len(slopes)
    if n < 3:
        return RampCheck(axis, n, None, None, None, False)
    mean = sum(slopes) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in slopes) / (n - 1))
    se = sd / math.sqrt(n)
    k = student_k(k_sigma, n - 1)
    return RampCheck(axis, n, mean, se, k, se > 0 and abs(mean) > k * se)


__all__ = ["RampCheck", "ramp_check"]
