"""Text edits on one `- measure: …` item of a block-style YAML list: a step inserted before it, a key of
its mapping set. The item is found at the place the checker gives a measure's diagnostics (its
`measure` key); a flow-style item (`- {measure: …}`) gets no edit."""

from __future__ import annotations

import re

from lsprotocol import types as lsp

from tiltlab.engine.app.lsp.positions import units_len


class MeasureItem:
    def __init__(self, lines: list[str], row: int, item_indent: int, key_indent: int):
        self.lines, self.row, self.item_indent, self.key_indent = lines, row, item_indent, key_indent

    @classmethod
    def at(cls, lines: list[str], line: int, column: int) -> "MeasureItem | None":
        """The item whose `measure` key is at (line, column), 1-based."""
        row = line - 1
        if not (0 <= row < len(lines)):
            return None
        text = lines[row]
        head = re.match(r"(\s*)-\s+$", text[:column - 1])
        if head is None or not text[column - 1:].startswith("measure"):
            return None
        return cls(lines, row, len(head.group(1)), column - 1)

    def _key_rows(self):
        """(row, key) of the mapping's keys after the `measure` line, and the last row of the item."""
        keys, last = [], self.row
        for r in range(self.row + 1, len(self.lines)):
            text = self.lines[r]
            if not text.strip():
                continue
            indent = len(text) - len(text.lstrip())
            if indent < self.key_indent or (indent == self.item_indent and text.lstrip().startswith("-")):
                break
            last = r
            m = re.match(r"\s*([\w-]+)\s*:", text)
            if indent == self.key_indent and m:
                keys.append((r, m.group(1)))
        return keys, last

    def insert_step_before(self, statement: str) -> lsp.TextEdit:
        at = lsp.Position(self.row, 0)
        return lsp.TextEdit(lsp.Range(at, at), " " * self.item_indent + f"- {statement}\n")

    def set_key(self, key: str, value: str) -> lsp.TextEdit:
        keys, last = self._key_rows()
        for r, k in keys:
            if k == key:
                text = self.lines[r]
                colon = text.index(":", self.key_indent) + 1
                comment = re.search(r"\s+#", text[colon:])
                end = colon + comment.start() if comment else len(text)
                rng = lsp.Range(lsp.Position(r, units_len(text[:colon])), lsp.Position(r, units_len(text[:end])))
                return lsp.TextEdit(rng, f" {value}")
        at = lsp.Position(last + 1, 0)
        return lsp.TextEdit(lsp.Range(at, at), " " * self.key_indent + f"{key}: {value}\n")
