"""Go to definition: from `$name` to the parameter's key in `params:`, from `station:` to the station file."""

from __future__ import annotations

import re
from pathlib import Path

from lsprotocol import types as lsp

from tiltlab.engine.app.lsp.diagnostics import uri_of
from tiltlab.engine.app.lsp.positions import to_position, word_at

_STATION = re.compile(r"^station\s*:\s*[\"']?([^\"'#]+?)[\"']?\s*(?:#.*)?$")


def definition(a, pos: lsp.Position, uri: str) -> lsp.Location | None:
    """`uri`: the document's, as the client spells it."""
    line = a.lines[pos.line] if pos.line < len(a.lines) else ""
    m = _STATION.match(line)
    if m:
        target = Path(a.path).parent / m.group(1).strip()
        if target.is_file():
            start = lsp.Position(0, 0)
            return lsp.Location(uri_of(str(target)), lsp.Range(start, start))
        return None
    word, _ = word_at(a.lines, pos)
    if word.startswith("$") and a.proc is not None:
        p = a.proc.param(word[1:].split(".")[0])
        if p is not None:
            start = to_position(a.lines, p.loc.line, p.loc.column)
            end = lsp.Position(start.line, start.character + len(p.name))
            return lsp.Location(uri, lsp.Range(start, end))
    return None
