"""Diagnostics: what is wrong, where (file, line, column), and how to fix it.

Every user-facing error of tiltlab is a Diagnostic. Nothing raises a bare exception at a user: the CLI
catches `DiagnosticError`, prints each diagnostic in compiler style and exits 1.
"""

from __future__ import annotations

from dataclasses import asdict, field

from tiltlab.engine.base.frozen import frozen


@frozen
class Loc:
    """A place in a source file; line and column are 1-based, as editors show them."""

    file: str
    line: int = 1
    column: int = 1

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


@frozen
class Diagnostic:
    severity: str  # "error" | "warning" | "note"
    code: str  # stable identifier, documented in docs/checking.md (E### errors, W### warnings)
    message: str
    file: str
    line: int
    column: int
    hint: str | None = None
    source_line: str | None = field(default=None, compare=False)
    length: int = field(default=1, compare=False)
    # False for a file that may not be what it was named as (a station: that is not a YAML mapping):
    # its lines are never echoed, so a diagnostic cannot leak a file such as /etc/shadow
    quote: bool = field(default=True, compare=False)

    @classmethod
    def at(cls, loc: Loc | None, severity: str, code: str, message: str, hint: str | None = None,
           length: int = 1, source_line: str | None = None, quote: bool = True) -> "Diagnostic":
        if loc is None:
            loc = Loc("<unknown>", 1, 1)
        return cls(severity, code, message, loc.file, loc.line, loc.column, hint, source_line, length, quote)

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("source_line")
        d.pop("length")
        d.pop("quote")
        if d["hint"] is None:
            d.pop("hint")
        return d

    def render(self, source_lines: list[str] | None = None) -> str:
        """Compiler style: `file:line:col: error[E101]: message`, the source line, a caret, a hint."""
        out = [f"{self.file}:{self.line}:{self.column}: {self.severity}[{self.code}]: {self.message}"]
        text = self.source_line if self.quote else None
        if text is None and self.quote and source_lines is not None and 1 <= self.line <= len(source_lines):
            text = source_lines[self.line - 1]
        if text is not None:
            text = text.rstrip("\n")
            if len(text) > 160:  # very long lines: show a window around the column
                start = max(0, self.column - 80)
                shown = text[start:start + 160]
                caret_col = self.column - start
            else:
                shown, caret_col = text, self.column
            shown = "".join(ch if ch.isprintable() or ch == "\t" else "?" for ch in shown)
            out.append(f"  {self.line:>4} | {shown}")
            out.append("       | " + " " * max(0, caret_col - 1) + "^" + "~" * max(0, min(self.length, 60) - 1))
        if self.hint:
            out.append(f"       = hint: {self.hint}")
        return "\n".join(out)


class DiagnosticError(Exception):
    """Raised with one or more diagnostics; the CLI prints them and exits 1."""

    def __init__(self, diagnostics: list[Diagnostic] | Diagnostic):
        if isinstance(diagnostics, Diagnostic):
            diagnostics = [diagnostics]
        self.diagnostics = list(diagnostics)
        super().__init__("; ".join(f"{d.file}:{d.line}:{d.column}: {d.message}" for d in self.diagnostics))


def error(loc: Loc | None, code: str, message: str, hint: str | None = None, length: int = 1) -> DiagnosticError:
    return DiagnosticError(Diagnostic.at(loc, "error", code, message, hint, length))
