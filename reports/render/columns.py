"""One unit per table column: the unit of the column's largest value, in its header, and plain numbers
in its cells, so that a reader compares a column's rows without reading each one's unit."""

from __future__ import annotations

import math

from tiltlab.engine.base.frozen import record

_UNITS = (("ng", 1e9, 1e-8), ("µg", 1e6, 1e-3), ("mg", 1e3, 1.0), ("g", 1.0, math.inf))  # below the limit


@record
class ColumnUnit:
    unit: str
    scale: float  # from g
    decimals: int

    def cell(self, v: float | None) -> str:
        return "—" if v is None else f"{v * self.scale:+.{self.decimals}f}"


MAX_DECIMALS = 6


def column_unit(values) -> ColumnUnit:
    """The unit fmt_g would give the column's largest |value|, with the decimals that give its smallest
    non-zero one four significant figures (at most six decimals: a second-order 0.1 ng beside 20 µg
    reads as +0.000000 there, and its own unit would make the column two)."""
    finite = [abs(v) for v in values if v is not None and math.isfinite(v) and v != 0]
    top = max(finite, default=0.0)
    unit, scale = next((u, s) for u, s, limit in _UNITS if top < limit)
    digits = [3 - math.floor(math.log10(v * scale)) for v in (top, min(finite, default=0.0)) if v > 0]
    return ColumnUnit(unit, scale, min(MAX_DECIMALS, max([0, *digits])) if digits else 4)


__all__ = ["ColumnUnit", "column_unit"]
