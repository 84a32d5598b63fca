"""tiltlab's Diagnostic objects as the protocol's: the same code, message and place; the hint as
related information (and in `data`, for the code actions)."""

from __future__ import annotations

import re
from pathlib import Path

from lsprotocol import types as lsp

from tiltlab.engine.app.lsp.positions import to_position

_TOKEN = re.compile(r"[\w$.-]+")
SEVERITY = {"error": lsp.DiagnosticSeverity.Error, "warning": lsp.DiagnosticSeverity.Warning,
            "note": lsp.DiagnosticSeverity.Information}


def uri_of(path: str) -> str:
    return Path(path).resolve().as_uri()


def span(d, lines: list[str]) -> tuple[int, int]:
    """The 1-based columns [start, end) a diagnostic covers: its length, or for a place (length 1) the
    word that begins there, so that an editor can underline it."""
    row = lines[d.line - 1] if 1 <= d.line <= len(lines) else ""
    length = d.length
    if length <= 1:
        m = _TOKEN.match(row, max(0, d.column - 1))
        length = len(m.group(0)) if m else 1
    return d.column, min(d.column + max(1, length), len(row) + 1)


def convert(d, uri: str, lines: list[str]) -> lsp.Diagnostic:
    """One Diagnostic; `lines` are the text of its file (for the columns in the negotiated units)."""
    start = to_position(lines, d.line, d.column)
    end = to_position(lines, d.line, span(d, lines)[1])
    if (end.line, end.character) <= (start.line, start.character):
        end = lsp.Position(start.line, start.character + 1)
    rng = lsp.Range(start, end)
    related = [lsp.DiagnosticRelatedInformation(lsp.Location(uri, rng), d.hint)] if d.hint else None
    return lsp.Diagnostic(range=rng, message=d.message, severity=SEVERITY.get(d.severity, lsp.DiagnosticSeverity.Error),
                          code=d.code, source="tiltlab", related_information=related,
                          data={"hint": d.hint} if d.hint else None)


def by_file(diagnostics, path: str, lines: list[str], own: str) -> dict[str, list[lsp.Diagnostic]]:
    """uri -> the protocol diagnostics of one check of `path` (the client's `own` uri), with `lines` its
    text. A diagnostic of another file (the station of a procedure) goes to that file; one of no known
    file to `path`. The check's order is kept within each file."""
    files: dict[str, list[str]] = {}
    out: dict[str, list[lsp.Diagnostic]] = {own: []}
    for d in diagnostics:
        if d.file == path or d.file.startswith("<"):
            out[own].append(convert(d, own, lines))
            continue
        uri = uri_of(d.file)
        if d.file not in files:
            files[d.file] = _lines_of(d.file) if d.quote else []
        out.setdefault(uri, []).append(convert(d, uri, files[d.file]))
    return out


def _lines_of(path: str) -> list[str]:
    """A station's lines, for the UTF-16 columns; only a *.yaml/*.yml regular file is read (as the CLI's
    print_diagnostics)."""
    import os
    import stat

    if not path.lower().endswith((".yaml", ".yml")):
        return []
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return []
        with open(path, encoding="utf-8", errors="replace") as f:
            return f.read().splitlines()
    except OSError:
        return []
