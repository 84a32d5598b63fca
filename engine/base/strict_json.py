"""Strict JSON for what tiltlab prints: `json.dumps` writes NaN and infinities as `NaN`/`Infinity`,
which no JSON parser accepts. A number that is not finite is written as `null` (docs/checking.md), and
`allow_nan=False` makes any that slips past this a loud error rather than invalid output."""

from __future__ import annotations

import json
import math


def finite(obj):
    """`obj` with every non-finite float replaced by None (dicts, lists and tuples walked)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


def dumps(obj, **kwargs) -> str:
    return json.dumps(finite(obj), allow_nan=False, **kwargs)
