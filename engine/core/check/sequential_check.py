"""The check's prediction of a measure with `stop_when_decided` (engine/model/statistics/sequential.py): the
longest station time is the whole after window (the clock takes it), the expected one the window's
mean length under the noise model, for a sensor whose output changes by what the station's dead band
leaves of the step (engine/model/deadband.py: a first step |e| − r/2, a continuation |e|, a reversal
|e| − r; r the station's imu.resolution, none declared: the full step)."""

from __future__ import annotations

import numpy as np

from tiltlab.engine.model import noise
from tiltlab.engine.model.statistics import sequential
from tiltlab.engine.model.noise import Win

_LOSS = {"first-step": 0.5, "continuation": 0.0, "reversal": 1.0}  # of r, by the step's dead-band history


def true_ratio(expected_g: float, history: str | None, resolution_g: float | None) -> float:
    """The output change the station's dead band predicts, as a fraction of the expected increment."""
    if not resolution_g or not expected_g:
        return 1.0
    return max(0.0, abs(expected_g) - _LOSS.get(history or "first-step", 0.5) * resolution_g) / abs(expected_g)


def predict(station, spec, dead_s: float) -> dict:
    """The measurement's `sequential` in the check's JSON (docs/checking.md): the looks' stop
    probabilities and the after window's expected length."""
    plan = spec.sequential
    first = None
    for i, (axis, expected) in enumerate(plan.expected_g):
        before = Win(0.0, spec.dwell, -1.0)
        sig = [noise.sigma(station.noise_models[axis], (before, Win(spec.dwell + dead_s, tau, 1.0)))
               for tau in plan.looks_s]
        ratio = true_ratio(expected, spec.history.get(axis), station.imu_resolution)
        # each axis's own noise: independent paths (seed i); the measure stops when all have decided
        f, _ = sequential.simulate(expected, sig, plan.z, ratio, plan.fraction, seed=i)
        first = f if first is None else np.maximum(first, f)
    K = len(plan.looks_s)
    p = [float(np.mean(first == k)) for k in range(K)]
    expected_s = sum(pk * tau for pk, tau in zip(p, plan.looks_s))
    return {"confidence": plan.confidence, "looks": K, "z": plan.z, "error_rate": plan.error_rate,
            "p_stop": p, "dwell_s": spec.dwell, "expected_after_s": expected_s}
