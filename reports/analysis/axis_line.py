"""The result of one axis in one line, for the report's summary and the terminal's closing summary.

Built from result.json's own records (`resolution.<axis>` and the repeat groups), so the line says
exactly what result.json says: the bracket where there is one, else the reason there is none. The
full sentence of the analysis (`resolution.<axis>.statement`) stays in the per-axis table; this line
is the short form a reader takes in at a glance.
"""

from __future__ import annotations

from tiltlab.reports.analysis.measurements import AXES, short_statement

# Why a group could not take part in a bracket, as a phrase after "its N step(s)".
_WHY = {
    "degenerate": "had a second-order (near-zero) increment at its pose",
    "below-noise": "{was} below the noise of its dwell",
    "inconclusive": "{was} inconclusive (interval across the 50 % line)",
    "mixed": "had repeats that disagreed",
    "no-data": "had too few samples in a window",
}


def group_verdicts(result: dict, axis: str) -> list[str]:
    """The repeat groups' verdicts of one axis, in run order."""
    return [g["per_axis"][axis]["verdict"] for g in result.get("groups") or []
            if axis in (g.get("axes") or []) and axis in (g.get("per_axis") or {})]


def axis_line(result: dict, axis: str) -> str:
    """`y: 10 µg < resolution ≤ 20 µg`, `x: no resolution: its 1 step had a second-order …`, or
    `z: not measured`."""
    r = (result.get("resolution") or {}).get(axis)
    if r is None:
        return f"{axis}: not measured"
    line = short_statement(axis, r)  # the bracket's wording lives with the statement (reports/analysis/measurements.py)
    if line is not None:
        return line
    verdicts = group_verdicts(result, axis)
    counts: dict[str, int] = {}
    for v in verdicts:
        counts[v] = counts.get(v, 0) + 1
    n = len(verdicts)
    if n == 0:
        return f"{axis}: no resolution: no step of it was evaluated"
    def why(v: str, k: int) -> str:
        return _WHY.get(v, "had the verdict " + v).format(was="was" if k == 1 else "were")

    # one kind of reason: "its 3 steps were …"; several: "its 3 steps: 2 were …; 1 had …"
    if len(counts) == 1:
        (v, k), = counts.items()
        return f"{axis}: no resolution: {'its step' if n == 1 else f'its {n} steps'} {why(v, k)}"
    parts = [f"{k} {why(v, k)}" for v, k in counts.items()]
    return f"{axis}: no resolution: of its {n} steps, " + "; ".join(parts)


def axis_lines(result: dict, axes=AXES) -> list[str]:
    """One line per axis that was measured; an axis no step measured is left out (a procedure on y
    alone has nothing to say about x and z)."""
    return [axis_line(result, a) for a in axes if a in (result.get("resolution") or {})]


__all__ = ["axis_line", "axis_lines", "group_verdicts"]
