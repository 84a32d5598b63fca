"""The gyro's rate transfer: bias, scale factor, nonlinearity and asymmetry from measured rate segments.

Each `rotate FRAME at RATE for T as NAME` (docs/dsl.md) leaves a `window` of whole revolutions at the
rate. The gyro axis along the turning frame (|d_i| > 0.99, d the frame's axis in IMU axes at the
step's pose) sees a constant input over it: the table's rate along it plus the earth's rate along it
(constant too, since the axis does not move while the frame turns about it); the earth's rate across
it, and the g-sensitivity to the turning gravity, average out over the whole turns. Per axis:

- the line y = b + k·x over the points (x the input, y the mean output, deg/s), by least squares
  weighted by each mean's σ (the station's `imu.gyro.arw`: σ = N/√T; the window's scatter where the
  station declares none): `bias_dph` = b, `scale_factor_ppm` = (k − 1)·1e6;
- `nonlinearity_ppm`: the largest |residual| from that line, in ppm of the full scale (the largest |x|);
- `asymmetry_ppm`: (k₊ − k₋)/((k₊ + k₋)/2)·1e6 from the line with one slope for each sign of input
  and a shared bias, where both signs have points.

σ: the covariance of each fit; a residual's σ for the nonlinearity (docs/gyro.md, docs/results.md).

An axis without two rate points but with static ones (`sample T as bias` windows at rest, the
tumble of procedures/gyro-bias-tumble.yaml) gets its bias alone: the weighted mean of output − input,
the input the earth's rate along the axis at the window's pose; its scale factor, nonlinearity and
asymmetry are null (the earth's rate is too small an input to give them).
"""

from __future__ import annotations

import math
from dataclasses import field

import numpy as np

from tiltlab.engine.base.frozen import record
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.model.earth import earth_rate_nav
from tiltlab.engine.model.gimbal import dcm

ALONG = 0.99  # |cos| between a gyro axis and the turning frame's axis for the axis to be measured
STATIC = "bias"  # the name of the static windows of a bias tumble (`sample 60 s as bias`)


@record
class RatePoint:
    rate_dps: float  # the input along the axis: the table's rate and the earth's along it
    output_dps: float  # the mean output over the window's whole revolutions
    sigma_dps: float  # σ of that mean
    residual_dps: float = 0.0  # from the fitted line
    name: str = ""
    revolutions: float = 0.0


@record
class GyroAxis:
    axis: str
    bias_dph: float
    scale_factor_ppm: float | None  # None (and the next two): a bias from static windows alone
    nonlinearity_ppm: float | None
    asymmetry_ppm: float | None
    sigma: dict  # the same keys, their σ
    points: list = field(default_factory=list)  # RatePoint, in run order

    def to_json(self) -> dict:
        return {"bias_dph": self.bias_dph, "scale_factor_ppm": self.scale_factor_ppm,
                "nonlinearity_ppm": self.nonlinearity_ppm, "asymmetry_ppm": self.asymmetry_ppm,
                "sigma": dict(self.sigma),
                "points": [{"rate_dps": p.rate_dps, "output_dps": p.output_dps, "residual_dps": p.residual_dps}
                           for p in self.points]}


def frame_axis(geom, pose, k: int) -> np.ndarray:
    """The unit axis frame k turns about, in IMU axes at `pose`: ω of a unit rate of that frame,
    from dC/dt = −[ω×]·C (central difference; exact to ~1e-12)."""
    h = 1e-6
    pose = np.asarray(pose, dtype=float)
    dp = np.zeros(3)
    dp[k] = h
    c = dcm(geom, pose)
    w = -((dcm(geom, pose + dp) - dcm(geom, pose - dp)) / (2 * h)) @ c.T
    return np.array([w[2, 1], w[0, 2], w[1, 0]])


def _rate_segments(run) -> list[dict]:
    """The measured rate segments' windows with the frame, its rate (rad/s) and the step's pose."""
    rotates: dict = {}  # step -> [(t, args)] of its `rotate` commands: a loop's segments share a step
    pose_of: dict = {}
    for ev in run.events:
        kind = ev.get("event")
        if kind == "step_start":
            pose_of[ev.get("step")] = ev.get("pose_deg") or {}
        elif kind == "command" and ev.get("command") == "rotate":
            rotates.setdefault(ev.get("step"), []).append((float(ev.get("t", 0.0)), ev.get("args") or {}))
    out = []
    for w in run.windows:
        if w.get("measurement") is not None or w.get("t0") is None or w.get("t1") is None:
            continue
        before = [a for t, a in rotates.get(w.get("step"), []) if t <= float(w["t0"])]
        args = before[-1] if before else None
        if not args or args.get("sampled_as") != w.get("phase"):  # a measured segment's own window only
            continue
        pose = pose_of.get(w.get("step"), {})
        out.append({"window": w, "frame": FRAMES.index(args["frame"]), "rate": math.radians(float(args["rate_deg_s"])),
                    "pose": np.radians([float(pose.get(f, 0.0)) for f in FRAMES])})
    return out


def _static_windows(run) -> list[dict]:
    """`sample … as bias` windows with the pose their step ended at (where the table sampled)."""
    pose_of = {ev.get("step"): ev.get("pose_deg") or {} for ev in run.events if ev.get("event") == "step_end"}
    out = []
    for w in run.windows:
        if w.get("phase") != STATIC or w.get("measurement") is not None or w.get("t0") is None or w.get("t1") is None:
            continue
        pose = pose_of.get(w.get("step"))
        if pose is None:
            continue
        out.append({"window": w, "pose": np.radians([float(pose.get(f, 0.0)) for f in FRAMES])})
    return out


def _wls(a: np.ndarray, y: np.ndarray, s: np.ndarray):
    """Weighted least squares: (coefficients, covariance, residuals)."""
    aw = a / s[:, None]
    cov = np.linalg.inv(aw.T @ aw)
    coef = cov @ (aw.T @ (y / s))
    return coef, cov, y - a @ coef


def analyse_gyro(run, samples, station) -> dict[str, GyroAxis]:
    """Per gyro axis measured by at least two rate segments (module docstring); {} without gyro data."""
    if station is None or station.gyro is None or samples.gyro is None or station.latitude is None:
        return {}
    geom = station.geometry
    arw_dps = math.degrees(station.gyro.arw)
    earth = earth_rate_nav(station.latitude)
    per_axis: dict[int, list[RatePoint]] = {}
    for seg in _rate_segments(run):
        w = seg["window"]
        t0, t1 = float(w["t0"]), float(w["t1"])
        sl = samples.window(t0, t1)
        g = np.asarray(samples.gyro[sl], dtype=float)
        if g.shape[0] < 2:
            continue
        d = frame_axis(geom, seg["pose"], seg["frame"])
        e = dcm(geom, seg["pose"]) @ earth
        duration = t1 - t0
        for i in range(3):
            if abs(d[i]) < ALONG:
                continue
            col = g[:, i]
            sigma = arw_dps / math.sqrt(duration) if arw_dps > 0 else float(col.std(ddof=1) / math.sqrt(col.shape[0]))
            x = math.degrees(seg["rate"] * d[i] + e[i])
            per_axis.setdefault(i, []).append(RatePoint(x, float(col.mean()), sigma, name=str(w.get("phase", "")),
                                                        revolutions=abs(seg["rate"]) * duration / (2 * math.pi)))
    static: dict[int, list[RatePoint]] = {}
    for seg in _static_windows(run):
        w = seg["window"]
        t0, t1 = float(w["t0"]), float(w["t1"])
        g = np.asarray(samples.gyro[samples.window(t0, t1)], dtype=float)
        if g.shape[0] < 2:
            continue
        e = dcm(geom, seg["pose"]) @ earth
        for i in range(3):
            col = g[:, i]
            sigma = arw_dps / math.sqrt(t1 - t0) if arw_dps > 0 else float(col.std(ddof=1) / math.sqrt(col.shape[0]))
            static.setdefault(i, []).append(RatePoint(math.degrees(e[i]), float(col.mean()), sigma, name=STATIC))
    out = {AXES[i]: fit_axis(AXES[i], pts) for i, pts in sorted(per_axis.items()) if len(pts) >= 2}
    for i, pts in sorted(static.items()):
        if AXES[i] not in out:
            out[AXES[i]] = fit_bias(AXES[i], pts)
    return dict(sorted(out.items()))


def fit_bias(axis: str, points: list[RatePoint]) -> GyroAxis:
    """The bias alone from static points: the weighted mean of output − input (module docstring)."""
    d = np.array([p.output_dps - p.rate_dps for p in points])
    wt = 1.0 / np.array([p.sigma_dps for p in points]) ** 2
    b = float((wt * d).sum() / wt.sum())
    for p, r in zip(points, d - b):
        p.residual_dps = float(r)
    sigma = {"bias_dph": float(math.sqrt(1.0 / wt.sum()) * 3600), "scale_factor_ppm": None,
             "nonlinearity_ppm": None, "asymmetry_ppm": None}
    return GyroAxis(axis, b * 3600, None, None, None, sigma, list(points))


def fit_axis(axis: str, points: list[RatePoint]) -> GyroAxis:
    x = np.array([p.rate_dps for p in points])
    y = np.array([p.output_dps for p in points])
    s = np.array([p.sigma_dps for p in points])
    coef, cov, res = _wls(np.column_stack([np.ones_like(x), x]), y, s)
    full = float(np.abs(x).max())
    k = int(np.argmax(np.abs(res)))
    nonlin = float(abs(res[k]) / full * 1e6)
    # σ of that residual: its diagonal of (I − H)·Σ with H the weighted fit's hat matrix
    a = np.column_stack([np.ones_like(x), x])
    h = a @ cov @ a.T
    sig_res = math.sqrt(max(s[k] ** 2 - h[k, k], 0.0))
    asym, sig_asym = None, None
    pos, neg = x > 0, x < 0
    if pos.any() and neg.any() and len(points) >= 3:
        c2, cov2, _ = _wls(np.column_stack([np.ones_like(x), np.where(pos, x, 0.0), np.where(neg, x, 0.0)]), y, s)
        kp, kn = c2[1], c2[2]
        mean = (kp + kn) / 2
        asym = float((kp - kn) / mean * 1e6)
        # d asym / d(kp, kn) = (kn, −kp)/mean² · 1e6 (from 2(kp − kn)/(kp + kn))
        grad = np.array([kn, -kp]) / mean ** 2 * 1e6
        sig_asym = float(math.sqrt(grad @ cov2[1:, 1:] @ grad))
    for p, r in zip(points, res):
        p.residual_dps = float(r)
    sigma = {"bias_dph": float(math.sqrt(cov[0, 0]) * 3600), "scale_factor_ppm": float(math.sqrt(cov[1, 1]) * 1e6),
             "nonlinearity_ppm": float(sig_res / full * 1e6), "asymmetry_ppm": sig_asym}
    return GyroAxis(axis, float(coef[0] * 3600), float((coef[1] - 1.0) * 1e6), nonlin, asym, sigma, list(points))
