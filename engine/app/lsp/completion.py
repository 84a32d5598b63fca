"""Completion from the text before the cursor: statements, frame and axis names, the procedure's
parameters (`$step`), units of the dimension the place expects, measure options and their values."""

from __future__ import annotations

import re

from lsprotocol import types as lsp

from tiltlab.engine.app.lsp.analysis import Analysis
from tiltlab.engine.app.lsp.positions import to_column
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.parser import (
    BLOCK_KEYS,
    DESIGNS,
    MEASURE_KEYS,
    PARAM_DIMS,
    TOP_KEYS,
)
from tiltlab.engine.lang.signals import AXES, FRAMES, SIGNALS

STATEMENTS = ("move", "home", "start imu", "stop imu", "wait", "wait until", "settle", "sample", "set", "log",
              "assert", "expect")
STEP_KEYS = ("measure:", *(f"{k}:" for k in BLOCK_KEYS), "calibrate:")
RATE_UNITS = ("deg/s", "rad/s", "arcmin/s", "arcsec/s")

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_UNIT_AFTER = re.compile(rf"(?:^|[\s(\[{{,:])({_NUMBER})\s+([A-Za-z%µμ°]*)$")


def complete(a: Analysis, pos: lsp.Position) -> list[lsp.CompletionItem]:
    line = a.lines[pos.line] if pos.line < len(a.lines) else ""
    before = line[:to_column(a.lines, pos)]
    m = re.search(r"\$(\w*)$", before)
    if m:
        return _params(a, pos, len(m.group(0)))
    m = re.search(r"\b(table|imu|clock)\.\w*$", before)
    if m:
        return [_item(name, lsp.CompletionItemKind.Variable, "live signal") for name in SIGNALS
                if name.startswith(m.group(1) + ".")]
    m = _UNIT_AFTER.search(before)
    if m:
        return _units(_expected_dim(before[:m.start(1)]))
    if re.search(r"axes:\s*\[[^\]]*$", before):
        return [_item(ax, lsp.CompletionItemKind.EnumMember, "IMU axis") for ax in AXES]
    if re.search(r"design:\s*[\w-]*$", before):
        return [_item(d, lsp.CompletionItemKind.EnumMember, "measure design") for d in DESIGNS]
    if re.search(r"approach:\s*\w*$", before):
        return [_item(v, lsp.CompletionItemKind.Value, "approach") for v in ("true", "false")]
    if re.search(r"\b(?:move|step)\s+\w*$", before) or re.search(r"\b(?:move|step)\b.*,\s*\w*$", before):
        return [_item(f, lsp.CompletionItemKind.EnumMember, "table frame") for f in FRAMES]
    if re.fullmatch(r"\s*-\s+[\"']?\w*", before):
        return ([_item(s, lsp.CompletionItemKind.Keyword, "statement") for s in STATEMENTS]
                + [_item(k, lsp.CompletionItemKind.Property, "step block") for k in STEP_KEYS])
    m = re.fullmatch(r"(\s+)\w*", before)
    if m:
        owner = _owner(a.lines, pos.line, len(m.group(1)))
        if owner == "measure":
            return [_item(f"{k}:", lsp.CompletionItemKind.Property, "measure option") for k in MEASURE_KEYS[1:]]
        if owner in BLOCK_KEYS:
            return [_item(f"{k}:", lsp.CompletionItemKind.Property, f"{owner} block") for k in BLOCK_KEYS[owner][1:]]
        return []
    if re.fullmatch(r"\w*", before):
        return [_item(f"{k}:", lsp.CompletionItemKind.Property, "procedure key") for k in TOP_KEYS]
    return []


def _item(label: str, kind, detail: str) -> lsp.CompletionItem:
    return lsp.CompletionItem(label=label, kind=kind, detail=detail)


def _params(a: Analysis, pos: lsp.Position, typed: int) -> list[lsp.CompletionItem]:
    if a.proc is None:
        return []
    start = lsp.Position(pos.line, max(0, pos.character - typed))
    out = []
    for p in a.proc.params:
        value = p.value
        detail = f"{value} ({value.dimension})" if hasattr(value, "dimension") else repr(value)
        out.append(lsp.CompletionItem(label=f"${p.name}", kind=lsp.CompletionItemKind.Variable, detail=detail,
                                      filter_text=f"${p.name}",
                                      text_edit=lsp.TextEdit(lsp.Range(start, pos), f"${p.name}")))
    return out


def _expected_dim(before: str):
    """The dimension the number before the cursor must have, from the words before it (None: any)."""
    if re.search(r"\b(?:to|by)\s*$", before):
        return u.ANGLE
    if re.search(r"\bat\s*$", before):
        return u.ANGULAR_RATE
    if re.search(r"\b(?:wait|settle|timeout)\s*$", before):
        return u.TIME
    m = re.search(r"(\w+):\s*$", before)
    if m:
        return {"dwell": u.TIME, "settle": u.TIME, **PARAM_DIMS}.get(m.group(1))
    return None


def _units(dim) -> list[lsp.CompletionItem]:
    if dim == u.ANGULAR_RATE:
        return [_item(name, lsp.CompletionItemKind.Unit, "angular rate") for name in RATE_UNITS]
    return [_item(name, lsp.CompletionItemKind.Unit, u.dim_name(d)) for name, (_, d) in u.UNITS.items()
            if dim is None or d == dim]


def _owner(lines: list[str], row: int, indent: int) -> str | None:
    """The key that opens the step item a line of `indent` continues (`measure`, `repeat`, …)."""
    for i in range(row - 1, -1, -1):
        text = lines[i]
        if not text.strip() or text.lstrip().startswith("#"):
            continue
        m = re.match(r"(\s*)-\s+([\w-]+)\s*:", text)
        if m and len(m.group(1)) + 2 == indent:
            return m.group(2)
        if len(text) - len(text.lstrip()) < indent:
            return None
    return None
