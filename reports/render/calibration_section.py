"""The calibration's section of report.md and report.html: the fitted parameters, the fit's line, the
residuals per position and their figure (docs/calibration.md); the numbers are
reports/analysis/calibration.py's.
"""

from __future__ import annotations

import math
from html import escape as esc

import numpy as np

from tiltlab.reports.analysis.calibration import (
    AXES,
    FILE,
    IMUCAL_FILE,
    PARAMETER_UNITS,
    alias_sentence,
    fitted,
    table_groups,
)
from tiltlab.reports.render.canvas import new_figure, png


def parameter_rows(c: dict) -> list[tuple[str, str, str, str, str]]:
    """(group, key, value, σ, unit) for the tables of both report formats."""
    rows = []
    for key, name, unit, scale in PARAMETER_UNITS:
        for k, v in c[key].items():
            s = c["sigma"][key].get(k)
            rows.append((name, k, "—" if v is None else f"{v * scale:+.4f}",
                         "(not fitted)" if s is None and v is not None else ("—" if s is None else f"{s * scale:.4f}"),
                         unit))
    for _, name, unit, scale, values, sigma in table_groups(c):
        for k, v in values.items():
            s = sigma.get(k)
            rows.append((name, k, f"{v * scale:+.4f}", "(not a parameter)" if s is None else f"{s * scale:.4f}", unit))
    return rows


def _fit_line(c: dict) -> str:
    m = c["model"]
    if c.get("chi2") is None:
        return f"No fit: {m.get('error') or 'no data'}."
    p = m.get("p_value")
    ratio = f"{c['chi2'] / c['dof']:.2f}" if c["dof"] else "—"
    line = (f"χ² = {c['chi2']:.2f} on {c['dof']} degrees of freedom (χ²/dof = {ratio}"
            + (f", p = {p:.3g}" if p is not None and math.isfinite(p) else "") + f"); residual RMS "
            f"{c['residual_rms_g'] * 1e6:.3f} µg; σ from the {m.get('sigma_source')}")
    if m.get("sigma_scaled"):
        line += ("; χ² rejects the noise model (p below 0.001: drift or an effect outside the model), so every σ "
                 "is widened by √(χ²/dof)")
    if m.get("error"):
        line += f"; {m['error']}"
    alias = alias_sentence(c)
    return line + "." + (f" {alias}" if alias else "")


def unit_markdown_lines(c: dict) -> list[str]:
    """A unit's fit in its section of report.md (a station with several units): the fit line and the
    parameters' table; the residuals per position are in result.json `duts.<name>.calibration`."""
    out = [f"Calibration `{c['model'].get('scheme')}`: {_fit_line(c)}", "",
           "| parameter | | value | σ | unit |", "|---|---|---:|---:|---|"]
    return out + [f"| {g} | {k} | {v} | {s} | {un} |" for g, k, v, s, un in parameter_rows(c)]


def unit_html_lines(c: dict, ident: str) -> list[str]:
    """A unit's fit in its section of report.html, as unit_markdown_lines; `ident` the table's id."""
    p = [f"<p>Calibration <code>{esc(str(c['model'].get('scheme')))}</code>: {esc(_fit_line(c))}</p>",
         f'<table id="{esc(ident)}"><tr><th class="l">parameter</th><th class="l"></th><th>value</th>'
         "<th>σ</th><th class=\"l\">unit</th></tr>"]
    for g, k, v, s, un in parameter_rows(c):
        p.append(f'<tr><td class="l">{esc(g)}</td><td class="l">{esc(k)}</td><td>{esc(v)}</td><td>{esc(s)}</td>'
                 f'<td class="l">{esc(un)}</td></tr>')
    return p + ["</table>"]


def markdown_section(result: dict) -> list[str]:
    c = result.get("calibration")
    if not c:
        return []
    m = c["model"]
    out = ["", "## Calibration", "",
           f"Scheme `{m.get('scheme')}`, fit [{', '.join(m.get('fit') or [])}], model `{m.get('equation')}` "
           f"(a the input in g, in the station's `{m.get('output')}` convention). {_fit_line(c)}", "",
           "| parameter | | value | σ | unit |", "|---|---|---:|---:|---|"]
    out += [f"| {g} | {k} | {v} | {s} | {un} |" for g, k, v, s, un in parameter_rows(c)]
    out += ["", "Residuals per position (mean − model, µg):", "",
            "| # | position | outer | middle | inner | n | x | y | z |", "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for p in c["positions"]:
        pose = p.get("pose_deg") or {}
        res = p["residual_g"]
        out.append(f"| {p['index']} | {p.get('label')} | " + " | ".join(f"{float(pose.get(f, 0.0)):.3f}°"
                   for f in ("outer", "middle", "inner")) + f" | {p['n']} | "
                   + " | ".join("—" if res[a] is None else f"{res[a] * 1e6:+.3f}" for a in AXES) + " |")
    out += ["", f"The run folder's `{FILE}` holds these parameters (a station applies them with "
            f"`imu.calibration: {FILE}`); `{IMUCAL_FILE}` is the same calibration in imucal's format (without K2)."]
    return out


def residuals_figure(c: dict) -> str | None:
    """Residual per position and axis with ±σ of the position's mean, as a base64 PNG."""
    pos = c["positions"]
    if not pos or not fitted(c):
        return None
    fig = new_figure((11.5, 4.5), dpi=100)  # the reports' figure width (docs/decisions.md)
    ax = fig.subplots()
    idx = np.arange(1, len(pos) + 1)
    for k, (a, color) in enumerate(zip(AXES, ("tab:red", "tab:green", "tab:blue"))):
        r = np.array([np.nan if p["residual_g"][a] is None else p["residual_g"][a] * 1e6 for p in pos])
        s = np.array([np.nan if p["sigma_g"][a] is None else p["sigma_g"][a] * 1e6 for p in pos])
        ax.errorbar(idx + (k - 1) * 0.2, r, yerr=s, fmt="o", ms=3.5, capsize=2, color=color, label=f"axis {a}")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_ylabel("residual (µg)")
    ax.set_xticks(idx)
    ax.set_xticklabels([f"{p['index']} {p.get('label') or ''}" for p in pos], rotation=90, fontsize=8)
    ax.set_xlim(0.4, len(pos) + 0.6)
    # the legend above the axes, off the data; the caption is the HTML's
    ax.legend(ncol=3, fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout()
    return png(fig)


def html_section(result: dict, *, plots: bool = True) -> list[str]:
    c = result.get("calibration")
    if not c:
        return []
    m = c["model"]
    p = ['<h2 id="calibration">Calibration</h2>',
         f"<p>Scheme <code>{esc(str(m.get('scheme')))}</code>, fit [{esc(', '.join(m.get('fit') or []))}], model "
         f"<code>{esc(str(m.get('equation')))}</code> (a the input in g, in the station's "
         f"<code>{esc(str(m.get('output')))}</code> convention). {esc(_fit_line(c))}</p>",
         '<table id="calibration-parameters"><tr><th class="l">parameter</th><th class="l"></th><th>value</th>'
         "<th>σ</th><th class=\"l\">unit</th></tr>"]
    for g, k, v, s, un in parameter_rows(c):
        p.append(f'<tr><td class="l">{esc(g)}</td><td class="l">{esc(k)}</td><td>{esc(v)}</td><td>{esc(s)}</td>'
                 f'<td class="l">{esc(un)}</td></tr>')
    p.append("</table>")
    if plots:
        try:
            fig = residuals_figure(c)
        except Exception as e:  # noqa: BLE001 - a figure that fails leaves the tables
            fig = None
            p.append(f"<p>calibration figure not drawn: {esc(str(e))}</p>")
        if fig:
            p.append(f'<figure id="plot-calibration"><img class="plot" alt="calibration residuals per position" '
                     f'src="data:image/png;base64,{fig}"><figcaption>Calibration residuals ({esc(str(m.get("scheme")))}): '
                     "the mean − model of each axis at each position, with ±1σ of the position's mean."
                     "</figcaption></figure>")
    p.append('<table id="calibration-residuals"><tr><th>#</th><th class="l">position</th><th>outer</th><th>middle</th>'
             "<th>inner</th><th>n</th><th>x (µg)</th><th>y (µg)</th><th>z (µg)</th></tr>")
    for q in c["positions"]:
        pose = q.get("pose_deg") or {}
        res = q["residual_g"]
        p.append(f"<tr><td>{q['index']}</td><td class=\"l\">{esc(str(q.get('label')))}</td>"
                 + "".join(f"<td>{float(pose.get(f, 0.0)):.3f}°</td>" for f in ("outer", "middle", "inner"))
                 + f"<td>{q['n']}</td>" + "".join(f"<td>{'—' if res[a] is None else f'{res[a] * 1e6:+.3f}'}</td>"
                                                  for a in AXES) + "</tr>")
    p.append("</table>")
    return p
