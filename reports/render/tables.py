"""The paper's Tables 3–5 layout (before rotation, after rotation, difference per axis; rows grouped by
pose; serial numbers per repeat), made from analysed measurements — the same `axis_from_means` step
that a run folder's windows go through.

The paper (Zhang et al. 2020, DOI 10.1109/ACCESS.2020.2979757) prints "Difference" as before − after,
a positive number for its setup; tiltlab's `difference_g` is after − before, the increment in the
sense of the model (eq. (7)–(9)). `paper_sign=True` prints the paper's sign.
"""

from __future__ import annotations

from tiltlab.engine.base.frozen import record
from tiltlab.reports.analysis.measurements import (
    AXES,
    AxisResult,
    Criterion,
    axis_from_means,
)


@record
class TableRow:
    serial: int
    cells: dict[str, AxisResult]  # per axis


@record
class TableBlock:
    caption: str  # e.g. "α = 1.5698, β = 0.0002"; "" for a table without pose groups
    rows: list[TableRow]


def from_means(rows: list[dict], axes: tuple[str, ...], *, expected_g: dict | None = None,
               criterion: Criterion = Criterion(), pose_caption=None) -> list[TableBlock]:
    """Blocks of a Table 3–5 layout from rows of `{pose, repeat, <axis>: (before, after)}`.

    `pose` is any hashable that identifies the pose (rows with the same pose, in order, form a block);
    `pose_caption(pose) -> str` writes its caption. Without samples σ is unknown, so verdicts use the
    point estimate (and say so).
    """
    blocks: list[TableBlock] = []
    last = object()
    for row in rows:
        pose = row.get("pose")
        if pose != last or not blocks:
            blocks.append(TableBlock(pose_caption(pose) if (pose_caption and pose is not None) else "", []))
            last = pose
        cells = {}
        for a in axes:
            before, after = row[a]
            e = (expected_g or {}).get(a)
            cells[a] = axis_from_means(a, True, before, after, e, None, criterion)
        blocks[-1].rows.append(TableRow(int(row["repeat"]), cells))
    return blocks


def render_text(blocks: list[TableBlock], axes: tuple[str, ...], *, paper_sign: bool = False,
                digits: int = 6) -> str:
    """Plain-text table in the paper's layout; values in g with `digits` decimals as the paper prints."""
    head = ["Serial"] + [f"g_{a}A {c}" for a in axes for c in ("before", "after", "difference")]
    lines = ["\t".join(head)]
    for b in blocks:
        if b.caption:
            lines.append(b.caption)
        for r in b.rows:
            cells = [str(r.serial)]
            for a in axes:
                c = r.cells[a]
                d = c.difference_g
                if d is not None and paper_sign:
                    d = -d
                cells += [_f(c.before_g, digits), _f(c.after_g, digits), _f(d, digits)]
            lines.append("\t".join(cells))
    return "\n".join(lines) + "\n"


def _f(v, digits: int) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def layout_from_result(result: dict) -> list[tuple[str, list[str], list[tuple[int, dict]]]]:
    """The paper's layout from a result.json dict, for report.md and report.html: one block per repeat
    group with repeats — (caption, axes, [(serial, {axis: (before, after, −difference)})]). The
    difference column is result.json's `difference_g` with the paper's sign (before − after, or in the
    before-after-back design (w₁·before + w₂·back) − after: reports/analysis/difference.py)."""
    by_id = {m["id"]: m for m in result["measurements"]}
    out = []
    for g in result["groups"]:
        if len(g["measurements"]) < 2:
            continue
        axes = [a for a in AXES if a in g["axes"]]
        cap = ", ".join(f"{f} = {float(v):.6g}°" for f, v in g["pose_deg"].items())
        if g.get("label"):
            cap = f"{g['label']} ({cap})"
        rows = []
        for i in g["measurements"]:
            m = by_id[i]
            cells = {}
            for a in axes:
                d = m["difference_g"][a]
                cells[a] = (m["before_g"][a], m["after_g"][a], None if d is None else -d)
            rows.append((m["repeat"], cells))
        out.append((cap, axes, rows))
    return out
