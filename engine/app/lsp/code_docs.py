"""The documentation of a diagnostic code, from docs/checking.md (one entry per code, `**E410 — …**`).

The package carries the reference as checking.md beside this module: in the repository a link to
docs/checking.md (one text to keep true), in an installed copy the file itself, which the wheel's
build copies from the link; a copy without it says where the reference lives instead of quoting it."""

from __future__ import annotations

import functools
import re
from pathlib import Path

CHECKING_MD = Path(__file__).with_name("checking.md")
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
