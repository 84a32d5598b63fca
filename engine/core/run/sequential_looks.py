"""The runtime's look into an after window with a sequential test (engine/model/statistics/sequential.py): at
each look the difference of the window's running mean from the before window's mean, against the
noise model's σ of that difference for the windows as long as they are at the look."""

from __future__ import annotations

from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model import noise
from tiltlab.engine.model.statistics import sequential


def verdicts(noise_models: dict, plan: sequential.SequentialPlan, before_span, before_mean,
             after_span, after_mean) -> dict[str, str | None]:
    """Measured axis -> resolved | unresolved | None (not decided at this look)."""
    wins = noise.windows_from_spans([tuple(before_span), tuple(after_span)], [-1.0, 1.0])
    out: dict[str, str | None] = {}
    for axis, expected in plan.expected_g:
        i = AXES.index(axis)
        sigma = noise.sigma(noise_models[axis], wins)
        out[axis] = sequential.decide(float(after_mean[i] - before_mean[i]), expected, sigma, plan.z, plan.fraction)
    return out


def journal_fields(plan: sequential.SequentialPlan, dwell_s: float, look: int, decided: dict) -> dict:
    """The measurement event's `sequential` (docs/run-folder.md)."""
    return {"confidence": plan.confidence, "looks": len(plan.looks_s), "look": look, "z": plan.z,
            "dwell_s": dwell_s, "error_rate": plan.error_rate, "decided": dict(decided)}
