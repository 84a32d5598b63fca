"""A parameter given as a pose target, `{solve: FRAME, move: {FRAME: ANGLE, …}, axis: AXIS, target:
ACCEL, at: {FRAME: ANGLE, …}, near: ANGLE}` (docs/dsl.md, "Poses by target"), read into an
ir.PoseTarget; every problem is E125 at its place. Solving needs the station, so it waits for the
check or the run (engine/model/pose_target.py).
"""

from __future__ import annotations

from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Loc, error
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.lang.source_yaml import Span, YMap, yaml_kind

KEYS = ("solve", "move", "axis", "target", "at", "near")
REQUIRED = ("solve", "move", "axis", "target")


def read_pose_target(name: str, m: YMap, span: Span) -> ir.PoseTarget:
    what = f"params.{name}"
    for key in m:
        if key not in KEYS:
            raise error(m.key_loc(key), "E125", f"{what}: unknown key {key!r} of a pose target",
                        u.suggest(str(key), KEYS) or "keys: " + ", ".join(KEYS), len(str(key)))
    for key in REQUIRED:
        if key not in m:
            raise error(span.loc, "E125", f"{what}: missing '{key}:' of a pose target",
                        "e.g. {solve: middle, move: {middle: 2 arcsec}, axis: y, target: 5 ug}")
    frame = _frame(m["solve"], m.value_loc("solve"), f"{what}.solve")
    axis = m["axis"]
    if axis not in AXES:
        raise error(m.value_loc("axis"), "E125", f"{what}.axis: unknown axis {axis!r}; axes are x, y, z",
                    u.suggest(str(axis), AXES), len(str(axis)))
    move = tuple((f, v) for f, v in _angles(m, "move", what, params_allowed=True))
    if not move:
        raise error(m.value_loc("move"), "E125", f"{what}.move: no frame moves", "e.g. {middle: 2 arcsec}")
    at = tuple(_angles(m, "at", what)) if "at" in m else ()
    near = _quantity(m["near"], m.value_span("near"), f"{what}.near", u.ANGLE) if "near" in m else 0.0
    target = _quantity(m["target"], m.value_span("target"), f"{what}.target", u.ACCELERATION) / u.STANDARD_GRAVITY
    return ir.PoseTarget(frame, move, axis, target, at, near, span.loc)


def _frame(value, loc: Loc, what: str) -> str:
    if value not in FRAMES:
        raise error(loc, "E125", f"{what}: unknown frame {value!r}; frames are {', '.join(FRAMES)}",
                    u.suggest(str(value), FRAMES), len(str(value)))
    return value


def _angles(m: YMap, key: str, what: str, params_allowed: bool = False):
    raw = m[key]
    if not isinstance(raw, YMap):
        raise error(m.value_loc(key), "E125", f"{what}.{key}: expected a mapping such as {{middle: 2 arcsec}}, "
                    f"got {yaml_kind(raw)}")
    for frame, value in raw.items():
        _frame(frame, raw.key_loc(frame), f"{what}.{key}")
        if params_allowed and isinstance(value, str) and value.startswith("$") and value[1:].isidentifier():
            yield frame, value  # an angle parameter, looked up when the target is solved
        else:
            yield frame, _quantity(value, raw.value_span(frame), f"{what}.{key}.{frame}", u.ANGLE)


def _quantity(value, span: Span, what: str, dim) -> float:
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise error(span.loc, "E125", f"{what}: expected {u.dim_name(dim)}, got {yaml_kind(value)}")
    try:
        q = u.parse_quantity(value, what=what, likely=dim)
    except u.UnitError as e:
        raise error(span.at_offset(e.offset, str(value)) if isinstance(value, str) else span.loc, "E125", str(e),
                    e.hint, e.length or 1) from None
    if q.dim != dim:
        got = "a number without a unit" if q.dim == u.DIMENSIONLESS and not q.unit else u.dim_name(q.dim)
        raise error(span.loc, "E125", f"{what}: expected {u.dim_name(dim)}, got {got}",
                    f"e.g. {u.EXAMPLE_UNIT.get(dim, '')}")
    return q.value


__all__ = ["read_pose_target", "KEYS"]
