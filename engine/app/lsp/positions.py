"""Between tiltlab's places (1-based line and column, counted in characters) and the protocol's
(0-based line, character offsets in the code units the client and server agreed on at initialize:
UTF-16 by default, UTF-8 or UTF-32 where the client prefers them)."""

from __future__ import annotations

import re

from lsprotocol import types as lsp

_WORD = re.compile(r"[$A-Za-z_][\w.]*")

# the negotiated encoding; one process serves one client (`tiltlab lsp` on stdio), so one setting
_units = {"encoding": "utf-16"}


def set_encoding(encoding: str) -> None:
    _units["encoding"] = encoding if encoding in ("utf-8", "utf-16", "utf-32") else "utf-16"


def _width(ch: str) -> int:
    enc = _units["encoding"]
    if enc == "utf-32":
        return 1
    if enc == "utf-8":
        return len(ch.encode("utf-8", "surrogatepass"))
    return 2 if ord(ch) > 0xFFFF else 1


def units_len(text: str) -> int:
    """The length of `text` in the negotiated code units (the protocol's default: UTF-16)."""
    enc = _units["encoding"]
    if enc == "utf-32":
        return len(text)
    if enc == "utf-8":
        return len(text.encode("utf-8", "surrogatepass"))
    return len(text.encode("utf-16-le", "surrogatepass")) // 2


def to_position(lines: list[str], line: int, column: int) -> lsp.Position:
    """tiltlab's (line, column), both 1-based, as a protocol Position."""
    row = max(0, line - 1)
    text = lines[row] if row < len(lines) else ""
    return lsp.Position(row, units_len(text[:max(0, column - 1)]))


def to_column(lines: list[str], pos: lsp.Position) -> int:
    """The 0-based character index in its line of a protocol Position."""
    text = lines[pos.line] if pos.line < len(lines) else ""
    units = 0
    for i, ch in enumerate(text):
        if units >= pos.character:
            return i
        units += _width(ch)
    return len(text)


def word_at(lines: list[str], pos: lsp.Position) -> tuple[str, int]:
    """The name (with its `$`) under the cursor and its 0-based start index, or ("", -1)."""
    if pos.line >= len(lines):
        return "", -1
    text, i = lines[pos.line], to_column(lines, pos)
    for m in _WORD.finditer(text):
        if m.start() <= i <= m.end():
            return m.group(0), m.start()
    return "", -1
