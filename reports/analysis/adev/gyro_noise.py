"""The gyro axes of a noise hold: the Allan analysis of allan.py on the gyro's columns, in a gyro's units.

A `sample T as noise` hold on a station with a gyro triad (docs/gyro.md) records the gyro's output in
deg/s beside the accelerations (samples.rec v2). Its ADEV is taken as the accelerations' is (the same
streamed blocks, fit, intervals and bootstrap: allan.analyse_adev, with deg/s in place of g), and the
fitted terms are given as IEEE Std 952 names them:

- angle random walk N (deg/√h): ADEV = N/√τ, so that a T-second mean has σ = N/√T as `imu.gyro.arw`;
  allan.py's white density D is one-sided (ADEV = D/√(2τ)), so N = D/√2, in deg/√s times √3600;
- bias instability B (deg/h): the flicker floor 0.664·B, allan.py's B times 3600;
- rate random walk K (deg/h/√h): ADEV = K·√(τ/3), allan.py's K in (deg/s)/√s times 3600·√3600;
- angle quantisation Q (deg): ADEV = √3·Q/τ, as fitted (null where it does not show);
- the Gauss–Markov term where the information criterion favoured it (then B is null), σ in deg/h.
"""

from __future__ import annotations

import math

from tiltlab.engine.base.frozen import record
from tiltlab.engine.model.noise import FLICKER_ADEV
from tiltlab.reports.analysis.allan import AxisNoise, analyse_windows

DPH = 3600.0  # deg/h per deg/s
RTH = 60.0  # √s per √h
# result.json's name, allan.py's name and the factor from allan.py's (deg/s-based) value to it
TERMS = (("angle_random_walk_deg_rth", "white_density_g_rtHz", RTH / math.sqrt(2.0)),
         ("bias_instability_dph", "bias_instability_g", DPH),
         ("rate_random_walk_dph_rth", "random_walk_g_rts", DPH * RTH),
         ("quantisation_deg", "quantisation_g_s", 1.0),
         ("gauss_markov_sigma_dph", "gauss_markov_sigma_g", DPH),
         ("gauss_markov_tau_s", "gauss_markov_tau_s", 1.0))


@record
class GyroNoise:
    axis: str
    fit: AxisNoise  # the analysis in deg/s (allan.py's g-named fields hold deg/s here)

    def value(self, name: str) -> float | None:
        _, src, k = next(t for t in TERMS if t[0] == name)
        v = getattr(self.fit, src)
        return None if v is None else v * k

    def to_json(self) -> dict:
        f = self.fit
        out = {"tau_s": f.tau_s, "adev_dph": _scaled(f.adev_g), "adev_lo_dph": _scaled(f.adev_lo_g),
               "adev_hi_dph": _scaled(f.adev_hi_g), "edf": f.edf}
        for name, src, k in TERMS:
            out[name] = self.value(name)
            lo, hi = f.interval.get(src, (None, None)) if out[name] is not None else (None, None)
            out[f"{name}_lo"] = None if lo is None else lo * k
            out[f"{name}_hi"] = None if hi is None else hi * k
        out.update({"aic": dict(f.aic), "fit_adev_dph": _scaled(f.fit_adev_g), "n_samples": f.n_samples,
                    "rate_hz": f.rate_hz, "window": {"t0": f.t0, "t1": f.t1}})
        return out


def _scaled(values: list[float]) -> list[float]:
    return [v * DPH for v in values]


def analyse_gyro_noise(samples, windows: list[dict], rate: float | None) -> dict[str, GyroNoise]:
    """Per gyro axis, the Allan analysis of the run's longest `sample … as noise` window; {} where the
    samples carry no gyro."""
    if samples.gyro is None:
        return {}
    return {a: GyroNoise(a, n) for a, n in analyse_windows(samples, windows, rate, samples.gyro).items()}


def statement(g: GyroNoise) -> str:
    """One sentence of the summary per gyro axis, from the numbers of result.json's gyro_noise.<axis>."""
    f = g.fit
    terms = (("angle random walk", "angle_random_walk_deg_rth", "deg/√h"),
             ("bias instability", "bias_instability_dph", "deg/h"),
             ("rate random walk", "rate_random_walk_dph_rth", "deg/h/√h"),
             ("angle quantisation", "quantisation_deg", "deg"))
    parts = [f"{label} {g.value(name):.3g} {unit}" for label, name, unit in terms if g.value(name) is not None]
    if g.value("gauss_markov_sigma_dph") is not None:
        parts.append(f"Gauss–Markov drift {g.value('gauss_markov_sigma_dph'):.3g} deg/h with correlation time "
                     f"{f.gauss_markov_tau_s:.3g} s")
    low = f.adev_g.index(min(f.adev_g))
    return (f"Gyro noise of the {g.axis} axis (Allan deviation over {f.tau_s[0]:.3g}–{f.tau_s[-1]:.3g} s, "
            f"{f.n_samples} samples): " + ", ".join(parts)
            + f"; the lowest ADEV is {f.adev_g[low] * DPH:.3g} deg/h at τ = {f.tau_s[low]:.3g} s "
            f"(bias instability reads as 0.664·B = {FLICKER_ADEV * (g.value('bias_instability_dph') or 0):.3g} deg/h).")
