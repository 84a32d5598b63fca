"""A step's statement as the terminal prints it: `$name` followed by the parameter's value
(`step inner by $step (60 arcsec)`) and angles written in radians also in degrees
(`move middle to 1.587840463127 rad (90.976557°)`), so the operator reads what the table does
without the procedure file beside them."""

from __future__ import annotations

import math
import re

_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_RAD = re.compile(r"(?<![\w.])([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*rad\b(?!/)")


def step_text(text: str, proc) -> str:
    """`text` with each `$name` of the procedure's parameters followed by its value, and each
    `N rad` by its degrees."""
    params = {p.name: p for p in getattr(proc, "params", ())}

    def param(m):
        p = params.get(m.group(1))
        return m.group(0) if p is None else f"{m.group(0)} ({p.value})"

    def rad(m):
        return f"{m.group(0)} ({math.degrees(float(m.group(1))):.6f}°)"

    return _RAD.sub(rad, _PARAM.sub(param, text))
