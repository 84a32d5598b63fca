"""A step's statement as the terminal prints it: `$name` followed by the parameter's value
(`step inner by $step (60 arcsec)`) and angles written in radians also in degrees
(`move middle to 1.587840463127 rad (90.976557°)`), a parameter given by its target by what it
solves for (`move middle to $xy_5ug (5 µg on y)`), so the operator reads what the table does without
the procedure file beside them."""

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
        if p is None:
            return m.group(0)
        target = getattr(p.value, "target_g", None)  # a pose target (ir.PoseTarget): what it solves for
        value = p.value if target is None else f"{target * 1e6:.4g} µg on {p.value.axis}"
        return f"{m.group(0)} ({value})"

    def rad(m):
        return f"{m.group(0)} ({math.degrees(float(m.group(1))):.6f}°)"

    return _RAD.sub(rad, _PARAM.sub(param, text))
