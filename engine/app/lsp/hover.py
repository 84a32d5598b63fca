"""Hover: what the dry run knows at a place of the file.

On a statement: the pose, each axis's expected increment with its σ and the verdict the report would
give (the checker's own judgment and the reports' below-noise rule), the effective range of each moved
frame at that pose, and the step's estimated time. On `$name`: the parameter's value with its units.
On a diagnostic (or a code such as W451 written in the file): the code's documentation.
"""

from __future__ import annotations

import math
import re

from lsprotocol import types as lsp

from tiltlab.engine.app.lsp import code_docs
from tiltlab.engine.app.lsp.analysis import Analysis
from tiltlab.engine.app.lsp.diagnostics import span
from tiltlab.engine.app.lsp.positions import to_column, word_at
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.model import criteria

MAX_REPEATS_SHOWN = 3
BASE_UNIT = {u.ANGLE: "rad", u.TIME: "s", u.ACCELERATION: "m/s²", u.ANGULAR_RATE: "rad/s", u.FREQUENCY: "Hz",
             u.TEMPERATURE: "degC", u.LENGTH: "m"}  # the canonical units Quantity.value is in
K_SIGMA = 3.0  # the check's default --k-sigma: the server checks as `tiltlab check FILE` does


def hover(a: Analysis, pos: lsp.Position) -> lsp.Hover | None:
    parts = []
    word, start = word_at(a.lines, pos)
    if word.startswith("$") and a.proc is not None:
        text = param_text(a, word[1:])
        if text:
            parts.append(text)
    col = to_column(a.lines, pos)
    line_text = a.lines[pos.line] if pos.line < len(a.lines) else ""
    for m in code_docs.CODE.finditer(line_text):
        if m.start() <= col <= m.end():
            parts.append(code_docs.documentation(m.group(0)))
    for d in a.diagnostics:
        if d.file == a.path and d.line == pos.line + 1 and span(d, a.lines)[0] <= col + 1 <= span(d, a.lines)[1]:
            doc = code_docs.documentation(d.code)
            if doc not in parts:
                parts.append(doc)
    if not word.startswith("$") and a.result is not None:
        text = statement_text(a, pos.line + 1)
        if text:
            parts.append(text)
    if not parts:
        return None
    return lsp.Hover(lsp.MarkupContent(lsp.MarkupKind.Markdown, "\n\n---\n\n".join(parts)))


def param_text(a: Analysis, name: str) -> str | None:
    p = a.proc.param(name)
    if p is None:
        return None
    written = _written_value(a.lines, p)
    value = p.value
    if hasattr(value, "dimension"):
        base = BASE_UNIT.get(value.dim)
        canonical = f"{value.value:.6g} {base}" if base else f"{value}"
        if value.dim == u.ACCELERATION:
            canonical += f" = {u.in_g(value):.6g} g"
        shown = f"`{written or value}` = {canonical} ({value.dimension})"
    else:
        shown = f"`{written if written else value!r}`"
    return f"**${name}** = {shown}; defined at line {p.loc.line}"


def _written_value(lines: list[str], p) -> str | None:
    if not (1 <= p.loc.line <= len(lines)):
        return None
    rest = lines[p.loc.line - 1][p.loc.column - 1:]
    m = re.match(rf"{re.escape(p.name)}\s*:\s*(\"[^\"]*\"|'[^']*'|[^,}}#]*)", rest)
    return m.group(1).strip() if m else None


def _steps_span(a: Analysis, line: int):
    """The top-level step whose item covers `line` (1-based), or None."""
    steps = [s for s in a.proc.steps if s.loc.file == a.path]
    found = None
    for s in steps:
        if s.loc.line <= line:
            found = s
    return found


def statement_text(a: Analysis, line: int) -> str | None:
    r = a.result
    step = _steps_span(a, line)
    measures = [m for m in r.measurements if m.planned.line == line and (m.file in ("", a.path))]
    if step is None and not measures:
        return None
    out = []
    if step is not None:
        end = r.step_times.get(step.index)
        begin = r.step_times.get(step.index - 1, 0.0) if step.index > 1 else 0.0
        head = f"**step {step.index}** `{step.text}`"
        if end is not None:
            head += f": estimated {_duration(end - begin)} (from {_clock(begin)} to {_clock(end)})"
        out.append(head)
        pose = r.step_poses.get(step.index)
        if pose:
            out.append("pose after the step: " + _pose(pose))
    for m in measures[:MAX_REPEATS_SHOWN]:
        out.append(measurement_text(a, m))
    if len(measures) > MAX_REPEATS_SHOWN:
        out.append(f"(and {len(measures) - MAX_REPEATS_SHOWN} more repeats or iterations of this measure)")
    return "\n\n".join(out)


def measurement_text(a: Analysis, m) -> str:
    rep = f", repeat {m.planned.repeat}/{m.repeats}" if m.repeats > 1 else ""
    loop = (" (" + ", ".join(f"{k} {v}" if k == "repeat" else f"{k} = {v}" for k, v in m.loop) + ")") if m.loop else ""
    move = ", ".join(f"{f} {v * 3600:+.4g}″" for f, v in m.planned.move_deg.items() if f in m.moved)
    lines = [f"**measure{rep}{loop}** at {_clock(m.t_s)}: pose {_pose(dict(zip(FRAMES, m.pose_rad)))}; move {move}; "
             f"dwell {m.dwell_s:g} s, design {m.planned.design}; bound {m.bound_g:.3g} g",
             "", "| axis | expected increment | σ | prediction |", "|---|---|---|---|"]
    for ax in AXES:
        sigma = m.sigma_axes_g.get(ax, m.sigma_g) if ax in m.planned.axes else None
        lines.append(f"| {ax} | {m.planned.expected_g[ax]:+.3e} g | "
                     f"{f'{sigma:.2e} g' if sigma else '—'} | {prediction(m, ax, sigma)} |")
    ranges = effective_ranges(a, m)
    if ranges:
        lines.append("")
        lines.extend(ranges)
    return "\n".join(lines)


def prediction(m, axis: str, sigma: float | None) -> str:
    """The verdict the check predicts: its status (E410, W451), then the reports' below-noise rule (W452)."""
    if axis not in m.planned.axes:
        return "not measured"
    status = m.status.get(axis)
    if status == "exceeds":
        return "exceeds the bound (E410)"
    if status == "degenerate":
        return "degenerate: below the floor (W451)"
    if sigma and not criteria.decidable(m.planned.expected_g[axis], sigma, K_SIGMA, criteria.FRACTION):
        return "below the noise: the report cannot judge it (W452)"
    return "decidable by the 50 % criterion"


def effective_ranges(a: Analysis, m) -> list[str]:
    """The effective range of each moved frame at the measure's pose, the other frames held."""
    if a.station is None or not m.moved:
        return []
    from tiltlab.engine.model import (
        region,  # the range solve only when a measure is hovered
    )

    pose = m.pose_rad
    moved = m.move_rad
    move = [moved.get(f, 0.0) for f in FRAMES]
    out = []
    for f in m.moved:
        try:
            iv = region.effective_intervals(a.station.geometry, pose, move, list(m.planned.axes), m.bound_g, f)
        except Exception:  # advisory, as the checker's own use of the solver (E410's message)
            continue
        if iv:
            shown = ", ".join(f"[{math.degrees(lo):.4f}°, {math.degrees(hi):.4f}°]" for lo, hi in iv[:4])
            more = f" and {len(iv) - 4} more" if len(iv) > 4 else ""
            out.append(f"effective range of {f} at this pose (axes {','.join(m.planned.axes)}, |Δf| ≤ {m.bound_g:.3g} g): "
                       f"{shown}{more}")
        else:
            out.append(f"effective range of {f} at this pose: none (no {f} angle keeps every measured axis "
                       "within the bound)")
    return out


def _pose(pose: dict[str, float]) -> str:
    return ", ".join(f"{f} {math.degrees(v):.6g}°" for f, v in pose.items())


def _duration(t: float) -> str:
    if not math.isfinite(t):
        return "forever"
    return f"{t:.3g} s" if t < 120 else f"{t / 60:.3g} min"


def _clock(t: float) -> str:
    if not (math.isfinite(t) and t < 1e9):
        return f"{t:.3g} s"
    t = int(round(t))
    return f"{t // 3600:d}:{t % 3600 // 60:02d}:{t % 60:02d}"
