"""Noise measured, not assumed: the overlapping Allan deviation of a static hold and its noise fit.

A `sample T as noise` window (procedures/noise-allan.yaml) is analysed per axis:

- the overlapping ADEV at octave-spaced τ (allantools.oadev on the output as frequency data);
- its confidence interval at each τ: allantools' Greenhall equivalent degrees of freedom for the
  noise type that dominates the fitted model at that τ, and the χ² interval of that many degrees of
  freedom (allantools.confidence_interval, 68.3 %);
- a fit of σ_A²(τ) = 3Q²/τ² + N²/(2τ) + (0.664·B)² + K²·τ/3 by non-negative least squares on the
  relative residuals, weighted by the degrees of freedom: the white density N (one-sided, as
  `imu.noise.density`), bias instability B, random walk K (as `sim.drift.random_walk`) and the
  quantisation Q, which is kept only where it shows (it carries at least 10 % of σ_A² at the shortest
  τ; otherwise the fit is redone without it and Q is null).

The fitted terms are those of engine/noise.NoiseModel, whose σ of a window difference the checker
and the reports use, so a station can carry the fit as its `imu.noise` (docs/stations.md).
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.base.frozen import record
from tiltlab.engine.model.noise import FLICKER_ADEV, NoiseModel, avar_basis
from tiltlab.engine.model.noise import adev as model_adev

AXES = ("x", "y", "z")
NAME = "noise"  # `sample T as noise` windows are analysed
CI = 0.682689492137  # 1σ two-sided
MIN_SAMPLES = 64
TERMS = ("quantisation", "density", "bias_instability", "random_walk")
ALPHA = {"quantisation": 2, "density": 0, "bias_instability": -1, "random_walk": -2}  # of frequency data


@record
class AxisNoise:
    axis: str
    tau_s: list[float]
    adev_g: list[float]
    adev_lo_g: list[float]
    adev_hi_g: list[float]
    edf: list[float]
    white_density_g_rtHz: float | None
    bias_instability_g: float | None
    random_walk_g_rts: float | None
    quantisation_g_s: float | None
    fit_adev_g: list[float]
    n_samples: int
    rate_hz: float
    t0: float
    t1: float

    @property
    def model(self) -> NoiseModel:
        return NoiseModel(density=self.white_density_g_rtHz or 0.0, bias_instability=self.bias_instability_g or 0.0,
                          random_walk=self.random_walk_g_rts or 0.0, quantisation=self.quantisation_g_s or 0.0)

    def to_json(self) -> dict:
        return {"tau_s": self.tau_s, "adev_g": self.adev_g, "adev_lo_g": self.adev_lo_g,
                "adev_hi_g": self.adev_hi_g, "edf": self.edf,
                "white_density_g_rtHz": self.white_density_g_rtHz, "bias_instability_g": self.bias_instability_g,
                "random_walk_g_rts": self.random_walk_g_rts, "quantisation_g_s": self.quantisation_g_s,
                "fit_adev_g": self.fit_adev_g, "n_samples": self.n_samples, "rate_hz": self.rate_hz,
                "window": {"t0": self.t0, "t1": self.t1}}


def overlapping_adev(x: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(τ, ADEV) at octave-spaced τ up to a quarter of the record (allantools.oadev)."""
    import allantools  # start-up: only for a run with a noise window

    taus, dev, _err, _n = allantools.oadev(np.asarray(x, dtype=float), rate=rate, data_type="freq", taus="octave")
    keep = (taus <= len(x) / rate / 4.0) & np.isfinite(dev) & (dev > 0)
    return np.asarray(taus[keep], float), np.asarray(dev[keep], float)


def fit_terms(taus: np.ndarray, avar: np.ndarray, weights: np.ndarray, use: tuple[str, ...] = TERMS) -> dict[str, float]:
    """Non-negative least squares of σ_A² on the basis of `use`, relative residuals weighted."""
    from scipy.optimize import nnls  # start-up: scipy only for a noise fit

    basis = avar_basis(taus)
    a = np.column_stack([basis[k] / avar * weights for k in use])
    p, _ = nnls(a, weights)
    return {k: math.sqrt(max(v, 0.0)) for k, v in zip(use, p)}


def _model(coef: dict[str, float]) -> NoiseModel:
    return NoiseModel(density=coef.get("density", 0.0), bias_instability=coef.get("bias_instability", 0.0),
                      random_walk=coef.get("random_walk", 0.0), quantisation=coef.get("quantisation", 0.0))


def dominant(coef: dict[str, float], tau: float) -> str:
    basis = avar_basis(np.array([tau]))
    return max(coef, key=lambda k: coef[k] ** 2 * float(basis[k][0]))


def analyse_axis(axis: str, x: np.ndarray, rate: float, t0: float = 0.0, t1: float = 0.0) -> AxisNoise | None:
    import allantools  # start-up: only for a run with a noise window

    n = int(len(x))
    if n < MIN_SAMPLES:
        return None
    taus, dev = overlapping_adev(x, rate)
    if len(taus) < 3:
        return None
    avar = dev ** 2
    # first pass without degrees of freedom, then weight by them for the noise each τ shows
    coef = fit_terms(taus, avar, np.ones_like(taus))
    for _ in range(2):
        edf = np.array([_edf(allantools, ALPHA[dominant(coef, t)], t, rate, n) for t in taus])
        coef = fit_terms(taus, avar, np.sqrt(edf / 2.0))
    q_share = coef["quantisation"] ** 2 * float(avar_basis(taus[:1])["quantisation"][0]) / avar[0]
    if q_share < 0.10:
        coef = fit_terms(taus, avar, np.sqrt(edf / 2.0), use=TERMS[1:])
        coef["quantisation"] = 0.0
        quant = None
    else:
        quant = coef["quantisation"]
    edf = np.array([_edf(allantools, ALPHA[dominant(coef, t)], t, rate, n) for t in taus])
    lo, hi = [], []
    for d, e in zip(dev, edf):
        a, b = allantools.confidence_interval(float(d), float(e), ci=CI)
        lo.append(float(a))
        hi.append(float(b))
    fit = model_adev(_model(coef), taus)
    return AxisNoise(axis, [float(t) for t in taus], [float(d) for d in dev], lo, hi, [float(e) for e in edf],
                     coef["density"], coef["bias_instability"], coef["random_walk"], quant,
                     [float(v) for v in fit], n, float(rate), float(t0), float(t1))


def _edf(allantools, alpha: int, tau: float, rate: float, n: int) -> float:
    m = max(1, int(round(tau * rate)))
    try:
        e = float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n + 1, overlapping=True, modified=False))
    except Exception:  # noqa: BLE001 — outside Greenhall's table: the simple estimate
        e = float(allantools.edf_simple(n + 1, m, alpha))
    return max(e, 1.0) if math.isfinite(e) else 1.0


def analyse_windows(samples, windows: list[dict], rate: float | None) -> dict[str, AxisNoise]:
    """The ADEV analysis of the run's `sample … as noise` windows (the longest one, per axis)."""
    cands = [w for w in windows if w.get("phase") == NAME and w.get("measurement") is None
             and w.get("t0") is not None and w.get("t1") is not None]
    if not cands or not rate:
        return {}
    w = max(cands, key=lambda w: float(w["t1"]) - float(w["t0"]))
    sl = samples.window(float(w["t0"]), float(w["t1"]))
    out = {}
    for k, axis in enumerate(AXES):
        x = np.asarray(samples.accel[sl, k], dtype=np.float64)
        r = analyse_axis(axis, x, rate, float(w["t0"]), float(w["t1"]))
        if r is not None:
            out[axis] = r
    return out


def statement(a: AxisNoise) -> str:
    """One sentence of the summary per axis, from the same numbers as result.json's noise.<axis>."""
    parts = [f"white noise {a.white_density_g_rtHz * 1e6:.3g} µg/√Hz" if a.white_density_g_rtHz is not None else None,
             f"bias instability {a.bias_instability_g * 1e6:.3g} µg" if a.bias_instability_g is not None else None,
             f"random walk {a.random_walk_g_rts * 1e6:.3g} µg/√s" if a.random_walk_g_rts is not None else None,
             f"quantisation {a.quantisation_g_s * 1e6:.3g} µg·s" if a.quantisation_g_s is not None else None]
    low = a.adev_g.index(min(a.adev_g))
    return (f"Noise of the {a.axis} axis (Allan deviation over {a.tau_s[0]:.3g}–{a.tau_s[-1]:.3g} s, "
            f"{a.n_samples} samples): " + ", ".join(p for p in parts if p)
            + f"; the lowest ADEV is {a.adev_g[low] * 1e6:.3g} µg at τ = {a.tau_s[low]:.3g} s "
            f"(bias instability reads as 0.664·B = {FLICKER_ADEV * (a.bias_instability_g or 0) * 1e6:.3g} µg).")
