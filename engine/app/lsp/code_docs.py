"""The documentation of a diagnostic code, from docs/checking.md (one entry per code, `**E410 — …**`).

The reference is read where the source tree has it; an installed copy without docs/ says where the
reference lives instead of quoting it."""

from __future__ import annotations

import functools
import re
from pathlib import Path

CHECKING_MD = Path(__file__).resolve().parents[3] / "docs" / "checking.md"
CODE = re.compile(r"\b[EW]\d{3}\b")
_ENTRY = re.compile(r"^\*\*([EW]\d{3})(?:[^*]*)\*\*")


@functools.lru_cache(maxsize=1)
def entries(path: Path = CHECKING_MD) -> dict[str, str]:
    """code -> its entry's Markdown text, for every entry in the reference."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return {}
    out: dict[str, str] = {}
    code, lines = None, []
    for line in text.splitlines():
        m = _ENTRY.match(line)
        if m or line.startswith("#"):
            if code:
                out.setdefault(code, "\n".join(lines).strip())
            code, lines = (m.group(1), [line]) if m else (None, [])
        elif code:
            lines.append(line)
    if code:
        out.setdefault(code, "\n".join(lines).strip())
    return out


def documentation(code: str) -> str:
    found = entries().get(code)
    if found:
        return found
    return f"**{code}**: see docs/checking.md, \"Diagnostic codes\""
