"""The planned procedure as a file a person reads and edits: YAML and the DSL, with comments that say
why each number is what it is (docs/planning.md)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field


@dataclass
class MeasureText:
    """One `measure` of the plan and the comments beside its numbers."""

    pose: dict  # frame -> rad, every frame (the scanned one's angle sets the rung)
    pose_note: str
    moved: tuple  # frames stepped by $step
    axes: tuple
    repeats: int
    dwell_s: int
    design: str
    label: str
    notes: list = field(default_factory=list)  # comment lines above the measure
    dwell_note: str = ""
    step: str = "$step"  # the step's text: the parameter, or a group's own when it needs another
    stop_when_decided: float | None = None  # the sequential test's P
    stop_note: str = ""


@dataclass
class PlanText:
    name: str
    title: str
    station: str  # relative to the procedure file
    step_arcsec: float
    bound_g: float
    header: list  # comment lines (without '# ')
    step_note: str
    bound_note: str
    groups: list  # [(comment lines, [MeasureText])]


def _g(v: float) -> str:
    return f"{v * 1e6:.6g} ug"


def render(p: PlanText) -> str:
    out = [f"# {line}".rstrip() for line in p.header]
    out += [
        "tiltlab: 1",
        f"procedure: {p.name}",
        f"title: {json.dumps(p.title, ensure_ascii=False)}",  # quoted: a title may hold ': '
        f"station: {p.station}",
        f"# step: {p.step_note}",
        f"# bound: {p.bound_note}",
        f"params: {{step: {p.step_arcsec:g} arcsec, bound: {_g(p.bound_g)}}}",
        'interlocks: ["not table.fault"]',
        "steps:",
        "  - start imu",
        "  - home                                  # every frame at 0: the poses below turn one frame from there",
    ]
    for notes, measures in p.groups:
        out += [f"  # {line}".rstrip() for line in notes]
        for m in measures:
            # every frame named: a measure without `return` leaves its frames a step further on
            where = ", ".join(f"{f} to {a:.12f} rad" if a else f"{f} to 0 deg" for f, a in m.pose.items())
            deg = ", ".join(f"{math.degrees(a):.6f}" for a in m.pose.values() if a)
            out.append(f"  - move {where}    # {deg} deg: {m.pose_note}")
            out += [f"  # {line}".rstrip() for line in m.notes]
            out.append("  - measure: step " + ", ".join(f"{f} by {m.step}" for f in m.moved))
            out.append(f"    axes: [{', '.join(m.axes)}]")
            out.append(f"    repeat: {m.repeats}")
            out.append(f"    dwell: {m.dwell_s} s" + (f"    # {m.dwell_note}" if m.dwell_note else ""))
            if m.stop_when_decided is not None:
                out.append(f"    stop_when_decided: {m.stop_when_decided:g}" + (f"    # {m.stop_note}" if m.stop_note else ""))
            out.append("    approach: true")
            out.append(f"    design: {m.design}")
            if m.design == "before-after" and m.repeats > 1:
                out.append("    return: true    # every repeat at this pose, so at this rung")
            out.append(f"    label: {m.label}")
    out += ["  - home", "  - stop imu", ""]
    return "\n".join(out)
