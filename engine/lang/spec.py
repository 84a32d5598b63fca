"""A procedure's `spec:`: the resolution the unit must meet, one limit for every measured axis
(`spec: {resolution: 12.5 ug}`) or one per axis (`spec: {resolution: {x: 10 ug, y: 12.5 ug}}`).

The parser reads it from the procedure file and the reports from the run folder's copy of it, with
this one reader, so the limit a verdict is judged against is the one `tiltlab check` accepted. Every
problem is E124 at its place. The verdict itself is the reports' (reports/analysis/spec_verdict.py).
"""

from __future__ import annotations

from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, error
from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.lang.source_yaml import Span, YMap, yaml_kind

SPEC_KEYS = ("resolution",)
ALL_AXES = "*"  # the key of a limit given once for every measured axis


def read_spec(raw, span: Span) -> tuple[tuple[str, float], ...]:
    """((axis or "*", limit in g), …) of a `spec:` value; () for none. Raises DiagnosticError."""
    if raw is None:
        return ()
    if not isinstance(raw, YMap):
        raise error(span.loc, "E124", f"spec: expected a mapping such as {{resolution: 12.5 ug}}, got {yaml_kind(raw)}")
    errors = []
    for key in raw:
        if key not in SPEC_KEYS:
            errors.append(Diagnostic.at(raw.key_loc(key), "error", "E124", f"spec: unknown key {key!r}",
                                        "spec: {resolution: LIMIT} or {resolution: {x: LIMIT, y: LIMIT}}",
                                        len(str(key))))
    if errors:
        raise DiagnosticError(errors)
    if "resolution" not in raw:
        return ()
    value, vspan = raw["resolution"], raw.value_span("resolution")
    if isinstance(value, YMap):
        if not value:
            raise error(vspan.loc, "E124", "spec.resolution: no axis given", "e.g. {x: 10 ug, y: 12.5 ug}")
        out = []
        for axis, limit in value.items():
            if axis not in AXES:
                raise error(value.key_loc(axis), "E124", f"spec.resolution: unknown axis {axis!r}; axes are x, y, z",
                            u.suggest(str(axis), AXES), len(str(axis)))
            out.append((axis, _limit(limit, value.value_span(axis), f"spec.resolution.{axis}")))
        return tuple(out)
    return ((ALL_AXES, _limit(value, vspan, "spec.resolution")),)


def _limit(value, span: Span, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise error(span.loc, "E124", f"{what}: expected an acceleration such as 12.5 ug, got {yaml_kind(value)}")
    try:
        q = u.parse_quantity(value, what=what, likely=u.ACCELERATION)
    except u.UnitError as e:
        raise error(span.at_offset(e.offset, str(value)) if isinstance(value, str) else span.loc, "E124", str(e),
                    e.hint, e.length or 1) from None
    if q.dim == u.DIMENSIONLESS and not q.unit:
        raise error(span.loc, "E124", f"{what}: missing unit; expected acceleration", "e.g. 12.5 ug")
    if q.dim != u.ACCELERATION:
        raise error(span.loc, "E124", f"{what}: expected acceleration, got {u.dim_name(q.dim)}", "e.g. 12.5 ug")
    if not q.value > 0:
        raise error(span.loc, "E124", f"{what} must be positive")
    return q.value / u.STANDARD_GRAVITY


def limits_for(spec: tuple[tuple[str, float], ...], measured: list[str]) -> dict[str, float]:
    """{axis: limit in g}: a limit for every measured axis given once applies to each of them; a
    per-axis limit applies to its axis whether it was measured or not (then nothing decides it)."""
    out: dict[str, float] = {}
    for axis, limit in spec:
        for a in (measured if axis == ALL_AXES else [axis]):
            out[a] = limit
    return {a: out[a] for a in AXES if a in out}


__all__ = ["read_spec", "limits_for", "SPEC_KEYS", "ALL_AXES"]
