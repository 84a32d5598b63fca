"""Code actions: the fix a diagnostic's hint names, as an edit of the file. Where the checker's hint
gives a pose from the effective range (`middle to 2.955559 deg`), a `move` to it before the measure,
with the `dwell:` (and `design:`) the hint gives with it; where it says `approach: true`, that key.
A hint that names no fix (a search with tiltlab region, a larger bound) gets no action."""

from __future__ import annotations

import re

from lsprotocol import types as lsp

from tiltlab.engine.app.lsp.measure_edits import MeasureItem
from tiltlab.engine.app.lsp.positions import to_column

_POSE = re.compile(r"\b(outer|middle|inner) to ([-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?) deg\b")
_WITH = re.compile(r"give this measure (?:`design: ([\w-]+)` and )?`dwell: ([^`]+)`")
_APPROACH = "`approach: true`"


def fixes(hint: str) -> list[tuple[str, list[tuple[str, str]]]]:
    """(statement to insert before the measure or "", [(key, value) to set]) per fix the hint names."""
    keys = []
    m = _WITH.search(hint)
    if m:
        if m.group(1):
            keys.append(("design", m.group(1)))
        keys.append(("dwell", m.group(2)))
    poses = _POSE.findall(hint.split(";")[0])  # the first clause names the poses; later ones say why
    out = [(f"move {f} to {v} deg", keys) for f, v in poses]
    if _APPROACH in hint:
        out.append(("", [("approach", "true")]))
    return out


def actions(uri: str, lines: list[str], diagnostics: list[lsp.Diagnostic]) -> list[lsp.CodeAction]:
    out = []
    for d in diagnostics:
        hint = (d.data or {}).get("hint") if isinstance(d.data, dict) else None
        if not hint:
            continue
        item = MeasureItem.at(lines, d.range.start.line + 1, to_column(lines, d.range.start) + 1)
        if item is None:
            continue
        for statement, keys in fixes(hint):
            edits = [item.insert_step_before(statement)] if statement else []
            edits += [item.set_key(k, v) for k, v in keys]
            said = [f"`{statement}` before the measure"] if statement else []
            said += [f"`{k}: {v}`" for k, v in keys]
            out.append(lsp.CodeAction(title=f"{d.code}: " + " and ".join(said), kind=lsp.CodeActionKind.QuickFix,
                                      diagnostics=[d], edit=lsp.WorkspaceEdit(changes={uri: edits})))
    return out
