"""The unit history report (`tiltlab history --unit SN`): one self-contained HTML file with a table of
the unit's runs and trend plots of its figures across them (docs/history.md).

Like report.html it carries no script and fetches nothing: styles inline, plots as base64 PNG,
every string from the index escaped.
"""

from __future__ import annotations

from datetime import datetime

from tiltlab.engine.record.history import bracket, calibration_values
from tiltlab.reports.render.canvas import new_figure, png
from tiltlab.reports.render.html import CSP, STYLE, esc

AXIS_COLOURS = {"x": "#1f77b4", "y": "#2ca02c", "z": "#d62728"}


def _when(rec) -> datetime | None:
    try:
        return datetime.fromisoformat((rec.started_at or "").replace("Z", "+00:00"))
    except ValueError:
        return None


def resolution_points(records) -> dict[str, list[tuple[int, datetime, float | None, float | None]]]:
    """Per axis, (run number, start time, lower_g, upper_g) of each run whose bracket has an end."""
    out: dict[str, list] = {}
    for i, rec in enumerate(records, start=1):
        when = _when(rec)
        for a in rec.axes:
            if when is not None and (a.lower_g is not None or a.upper_g is not None):
                out.setdefault(a.axis, []).append((i, when, a.lower_g, a.upper_g))
    return out


def resolution_figure(records) -> str | None:
    """Each run's bracket (lower, upper] per axis as a vertical bar at its start time."""
    pts = resolution_points(records)
    if not pts:
        return None
    fig = new_figure((9, 4), dpi=100, layout="constrained")
    ax = fig.subplots()
    for axis in sorted(pts):
        rows = pts[axis]
        colour = AXIS_COLOURS.get(axis, "#555")
        xs = [w for _, w, _, _ in rows]
        ups = [None if hi is None else hi * 1e6 for _, _, _, hi in rows]
        los = [None if lo is None else lo * 1e6 for _, _, lo, _ in rows]
        for x, lo, hi in zip(xs, los, ups):
            if lo is not None and hi is not None:
                ax.plot([x, x], [lo, hi], color=colour, lw=4, alpha=0.45, solid_capstyle="butt")
        ax.plot([x for x, v in zip(xs, ups) if v is not None], [v for v in ups if v is not None],
                "v-", color=colour, label=f"{axis}: upper end (resolution ≤)")
        ax.plot([x for x, v in zip(xs, los) if v is not None], [v for v in los if v is not None],
                "^--", color=colour, alpha=0.8, label=f"{axis}: lower end (resolution >)")
    ax.set_ylabel("resolution bracket (µg)")
    ax.set_xlabel("run start (UTC)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncols=2)
    fig.autofmt_xdate()
    return png(fig)


def calibration_figure(records, values) -> str | None:
    """One small panel per calibration parameter (at most 12), its value in each run."""
    series: dict[str, list[tuple[datetime, float]]] = {}
    for rec in records:
        when = _when(rec)
        if when is None:
            continue
        for k, v in values(rec.calibration).items():
            series.setdefault(k, []).append((when, v))
    if not series:
        return None
    keys = sorted(series)[:12]
    cols = min(3, len(keys))
    rows = (len(keys) + cols - 1) // cols
    fig = new_figure((3.3 * cols, 2.4 * rows), dpi=100, layout="constrained")
    axs = fig.subplots(rows, cols, squeeze=False)
    for ax, key in zip(axs.flat, keys):
        pts = series[key]
        ax.plot([w for w, _ in pts], [v for _, v in pts], "o-", color="#444")
        ax.set_title(key, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.tick_params(axis="x", rotation=30)
        ax.grid(alpha=0.3)
    for ax in list(axs.flat)[len(keys):]:
        ax.set_visible(False)
    return png(fig)


def render_history(unit: str, records, *, plots: bool = True) -> str:
    p = ['<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
         f'<meta http-equiv="Content-Security-Policy" content="{CSP}">',
         f"<title>unit {esc(unit)}: history</title><style>{STYLE}</style></head><body>",
         f"<h1>Unit {esc(unit)}: its figures across {len(records)} run(s)</h1>"]
    axes = sorted({a.axis for r in records for a in r.axes})
    cal_keys = sorted({k for r in records for k in calibration_values(r.calibration)})
    p.append('<h2>Runs</h2><table id="runs"><tr><th>#</th><th class="l">started (UTC)</th><th class="l">procedure</th>'
             '<th class="l">station</th><th class="l">operator</th><th class="l">status</th>'
             + "".join(f"<th>{esc(a)} bracket (µg)</th>" for a in axes)
             + "".join(f"<th>{esc(k)}</th>" for k in cal_keys) + '<th class="l">folder</th></tr>')
    for i, r in enumerate(records, start=1):
        by_axis = {a.axis: a for a in r.axes}
        cal = calibration_values(r.calibration)
        cls = {"completed": "ok", "aborted": "unk"}.get(r.status, "bad")
        p.append(f"<tr><td>{i}</td><td class=\"l\">{esc((r.started_at or '')[:19].replace('T', ' '))}</td>"
                 f"<td class=\"l\">{esc(r.procedure)}</td><td class=\"l\">{esc(r.station)}</td>"
                 f"<td class=\"l\">{esc(r.operator)}</td><td class=\"l\"><span class=\"{cls}\">{esc(r.status)}</span></td>"
                 + "".join(f"<td>{esc(bracket(by_axis[a]) if a in by_axis else '—')}</td>" for a in axes)
                 + "".join(f"<td>{esc(f'{cal[k]:.6g}') if k in cal else '—'}</td>" for k in cal_keys)
                 + f"<td class=\"l\">{esc(r.run_dir)}</td></tr>")
    p.append("</table>")
    if plots:
        fig = resolution_figure(records)
        p.append("<h2>Resolution</h2>")
        if fig:
            p.append(f'<figure id="plot-resolution-trend"><img class="plot" alt="resolution brackets per run" '
                     f'src="data:image/png;base64,{fig}"><figcaption>Each run\'s bracket: the resolution lies above '
                     f"the lower end and at or below the upper end (docs/results.md).</figcaption></figure>")
        else:
            p.append("<p>No run of this unit gave a resolution bracket.</p>")
        cal_fig = calibration_figure(records, calibration_values)
        if cal_fig:
            p.append(f'<h2>Calibration</h2><figure id="plot-calibration-trend"><img class="plot" '
                     f'alt="calibration parameters per run" src="data:image/png;base64,{cal_fig}">'
                     f"<figcaption>The calibration parameters of result.json, per run.</figcaption></figure>")
    p.append("</body></html>\n")
    return "".join(p)
