"""The specification's verdict per axis: does the measured resolution meet the procedure's `spec:`?

The resolution lies in the bracket (lower_g, upper_g] of result.json's `resolution.<axis>`: it PASSES
when the bracket's upper end is within the limit (resolution ≤ upper ≤ limit), FAILS when its lower
end is at or above it (resolution > lower ≥ limit), and is UNDECIDED otherwise (the limit inside the
bracket, or no end that decides it: the staircase wants a rung on the other side of the limit).
"""

from __future__ import annotations

from pathlib import Path

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.source_yaml import YMap, load_text
from tiltlab.engine.lang.spec import limits_for, read_spec
from tiltlab.reports.analysis.measurements import fmt_g

PASS, FAIL, UNDECIDED = "pass", "fail", "undecided"


def verdict(limit_g: float, lower_g: float | None, upper_g: float | None) -> str:
    if upper_g is not None and upper_g <= limit_g:
        return PASS
    if lower_g is not None and lower_g >= limit_g:
        return FAIL
    return UNDECIDED


def spec_limits(procedure_copy: Path, measured: list[str]) -> dict[str, float]:
    """{axis: limit in g} of the run folder's procedure.yaml ({} without a spec, or for a copy that
    no longer reads: the run was checked before it ran, and the report must still be made)."""
    try:
        doc = load_text(procedure_copy.read_text(encoding="utf-8", errors="replace"), str(procedure_copy))
        if not isinstance(doc, YMap):
            return {}
        return limits_for(read_spec(doc.get("spec"), doc.value_span("spec")), measured)
    except (OSError, DiagnosticError):
        return {}


def spec_records(limits: dict[str, float], resolution: dict[str, dict]) -> dict[str, dict]:
    """result.json's `spec`: {axis: {limit_g, verdict}}; an axis no measure judged is undecided."""
    out = {}
    for axis, limit in limits.items():
        r = resolution.get(axis) or {}
        out[axis] = {"limit_g": limit, "verdict": verdict(limit, r.get("lower_g"), r.get("upper_g"))}
    return out


def spec_line(spec: dict[str, dict], resolution: dict[str, dict]) -> str | None:
    """`spec: x PASS (resolution ≤ 11 µg, limit 12.5 µg); y UNDECIDED (…)`, the first line of the
    summaries; None without a spec."""
    if not spec:
        return None
    parts = []
    for axis, s in spec.items():
        r = resolution.get(axis)
        limit = f"limit {fmt_g(s['limit_g'])}"
        if r is None:
            why = "not measured"
        elif s["verdict"] == PASS:
            why = f"resolution ≤ {fmt_g(r['upper_g'])}"
        elif s["verdict"] == FAIL:
            why = f"resolution > {fmt_g(r['lower_g'])}"
        elif r.get("lower_g") is not None and r.get("upper_g") is not None:
            why = f"{fmt_g(r['lower_g'])} < resolution ≤ {fmt_g(r['upper_g'])}"
        elif r.get("upper_g") is not None:
            why = f"resolution ≤ {fmt_g(r['upper_g'])}, no step failed below it"
        elif r.get("lower_g") is not None:
            why = f"resolution > {fmt_g(r['lower_g'])}, no step passed above it"
        else:
            why = "no resolution bracket"
        parts.append(f"{axis} {s['verdict'].upper()} ({why}, {limit})")
    return "spec: " + "; ".join(parts)


__all__ = ["verdict", "spec_limits", "spec_records", "spec_line", "PASS", "FAIL", "UNDECIDED"]
