"""report.html: one self-contained file — styles inline, plots as base64 PNG, no script, nothing fetched.

Every string that comes from the run folder (procedure and station text, step texts, log and fault
messages, labels) goes through `esc` (html.escape with quotes); the document carries a
Content-Security-Policy that forbids scripts and remote loads, so even a missed escape could not run.
"""

from __future__ import annotations

import html as _html
import re

from tiltlab.reports.analysis.axis_line import axis_lines
from tiltlab.reports.analysis import difference
from tiltlab.reports.analysis.measurements import AXES, fmt_g
from tiltlab.reports.render import budget_table, criterion_text
from tiltlab.reports.render.calibration_section import html_section, unit_html_lines
from tiltlab.reports.render.markdown import (
    REPEAT_COLUMNS,
    GYRO_HEAD,
    GYRO_NOTE,
    GYRO_POINT_HEAD,
    GYRO_TITLE,
    _sentence,
    gyro_point_rows,
    gyro_rows,
    header_rows,
    ratio_range,
    repeat_units,
    report_title,
)
from tiltlab.reports.render.tables import layout_from_result

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"

STYLE = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:2em auto;max-width:1200px;color:#222;padding:0 16px;box-sizing:border-box}
h1{font-size:1.6em;margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ccc;padding-bottom:.2em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #ccc;padding:.25em .5em;text-align:right}
th{background:#f2f2f2}td.l,th.l{text-align:left}.hdr td{text-align:left}
.banner{background:#fde2e1;border:2px solid #c0392b;padding:.8em 1em;margin:1em 0;font-weight:600}
.ok{color:#1e7d32;font-weight:600}.bad{color:#b71c1c;font-weight:600}.unk{color:#8a6d00;font-weight:600}
figure{margin:1em 0;display:block}figure img{max-width:100%;height:auto;display:block}img.plot{border:1px solid #6a6a6b}
figcaption{font-size:.95em;color:#444;margin-top:.3em;max-width:1150px}
.summary li{margin:.3em 0}ul.axis-results{font-size:1.15em;font-weight:600;list-style:none;padding-left:0}
pre{background:#f7f7f7;padding:.6em;overflow:auto;font-size:.85em}
details.stats{margin:.5em 0 1em}details.stats li{margin:.5em 0}math{font-size:1.1em}
"""


def figures(result, run, samples, an, station):
    """The report's figures started (plots.start_figures): `.finish()` gives them, `.close()` drops them.
    Without matplotlib each figure is a note instead (canvas.draw), and the report is still whole."""
    # the figures' code and pool only where report.html is drawn (trend.py uses this module too)
    from tiltlab.reports.render import plots  # start-up: report.html only

    try:
        return plots.start_figures(result, run, samples, an, station)
    except Exception as e:  # noqa: BLE001 — raised where report.html is made, after result.json and report.md
        return _Failed(e)


class _Failed:
    def __init__(self, e):
        self.e = e

    def finish(self):
        raise self.e

    def close(self) -> None:
        pass


def esc(text) -> str:
    return _html.escape("" if text is None else str(text), quote=True)


def _e(v) -> str:
    return "—" if v is None else f"{v:+.4e}"


def _m(v) -> str:
    """A window mean in g to 1 ng, so a µg step is visible in the before/after columns."""
    return "—" if v is None else f"{v:+.9f}"


def _verdict(v: str) -> str:
    cls = {"resolved": "ok", "unresolved": "bad"}.get(v, "unk")
    return f'<span class="{cls}">{esc(v)}</span>'


def _img(fig_b64: str, alt: str, caption: str, ident: str, text_px: float | None = None) -> str:
    """A figure with its one caption; `text_px` (its smallest text, px at the PNG's own size, which the
    page shows unscaled on a 1280 px screen) is kept as data-min-text-px for the layout test."""
    size = f' data-min-text-px="{text_px:.1f}"' if text_px is not None else ""
    return (f'<figure id="{esc(ident)}"><img class="plot" alt="{esc(alt)}"{size} src="data:image/png;base64,{fig_b64}">'
            f"<figcaption>{code_spans(esc(caption))}</figcaption></figure>")


def code_spans(escaped: str) -> str:
    """`name` of a caption's (escaped) text as <code>name</code>: the page shows no Markdown backticks."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", escaped)


def resolution_table(resolution: dict, ident: str) -> str:
    p = [f'<table id="{esc(ident)}"><tr><th>axis</th><th>lower (not resolved)</th><th>upper (resolved)</th>'
         '<th>resolved</th><th>unresolved</th><th>inconclusive</th><th>untestable</th><th class="l">why</th></tr>']
    for a, r in resolution.items():
        p.append(f"<tr><td>{esc(a)}</td><td>{esc(fmt_g(r['lower_g']))}</td><td>{esc(fmt_g(r['upper_g']))}</td>"
                 f"<td>{len(r['resolved_g'])}</td><td>{len(r['unresolved_g'])}</td><td>{len(r['inconclusive_g'])}</td>"
                 f"<td>{len(r['untestable_g'])}</td>"
                 f'<td class="l">{esc(r["statement"])}</td></tr>')
    return "".join(p) + "</table>"


def measurement_table(measurements: list, ident: str) -> str:
    back = difference.any_back(measurements)  # the back window's column where a measure has one
    p = [f'<table id="{esc(ident)}"><tr><th>#</th><th>step</th><th>rep</th><th>axis</th><th>before (g)</th>'
         "<th>after (g)</th>" + ("<th>back (g)</th>" if back else "")
         + f"<th>{esc(difference.label(measurements))} (g)</th><th>expected (g)</th><th>ratio</th>"
         "<th>σ (g)</th><th>verdict</th></tr>"]
    for m in measurements:
        for a in AXES:
            if a not in m["axes"]:
                continue
            ratio = m["ratio"].get(a)
            sig = m["sigma_g"][a]
            p.append(f"<tr><td>{m['id']}</td><td>{esc(m['step'])}</td><td>{m['repeat']}</td><td>{a}</td>"
                     f"<td>{_m(m['before_g'][a])}</td><td>{_m(m['after_g'][a])}</td>"
                     + (f"<td>{_m((m.get('back_g') or {}).get(a))}</td>" if back else "")
                     + f"<td>{_e(m['difference_g'][a])}</td>"
                     f"<td>{_e(m['expected_g'][a])}</td><td>{'—' if ratio is None else f'{ratio:.3f}'}</td>"
                     f"<td>{'—' if sig is None else f'{sig:.2e}'}</td><td>{_verdict(m['verdict'][a])}</td></tr>")
    return "".join(p) + "</table>"


def units_html_section(result: dict) -> list[str]:
    """A run on a station with several units (result.json `duts`): a section per unit (as report.md's)."""
    duts = result.get("duts") or {}
    if not duts:
        return []
    p = ['<h2 id="units">Units on the table</h2>',
         f"<p>{len(duts)} units were measured on the same moves; each is judged on its own samples, through its "
         "own mounting, dead band and noise. The sections after this one are the first unit's.</p>"]
    for name, d in duts.items():
        ident = f"unit-{name}"
        p.append(f'<h3 id="{esc(ident)}">Unit {esc(name)} ({esc(d["unit"])})</h3>')
        if d["summary"]:
            p.append('<ul class="summary">' + "".join(f"<li>{esc(ln)}</li>" for ln in d["summary"]) + "</ul>")
        if d["resolution"]:
            p.append(resolution_table(d["resolution"], f"{ident}-resolution"))
        if d["measurements"]:
            p.append(measurement_table(d["measurements"], f"{ident}-measurements"))
        if d.get("calibration"):
            p += unit_html_lines(d["calibration"], f"{ident}-calibration")
    return p


def render(result: dict, run=None, samples=None, an=None, station=None, *, plots: bool = True, figs=None) -> str:
    """report.html; `figs` are plots.all_figures' (write_all starts drawing them before result.json),
    else they are drawn here."""
    h = result["header"]
    title = report_title(result)
    p = []
    p.append("<!DOCTYPE html>")
    p.append('<html lang="en"><head><meta charset="utf-8">')
    p.append(f'<meta http-equiv="Content-Security-Policy" content="{CSP}">')
    p.append('<meta name="viewport" content="width=device-width, initial-scale=1">')
    p.append(f"<title>{esc(title)}</title><style>{STYLE}</style></head><body>")
    p.append(f"<h1>{esc(title)}</h1>")
    if result["status"] != "completed":
        p.append(f'<div class="banner" id="status-banner">This run did not complete (status: {esc(result["status"])}). '
                 f'{esc(_sentence(result.get("reason")))} Only the measurements finished before the end are evaluated.</div>')
    p.append('<table class="hdr" id="header">')
    for k, v in header_rows(h, result["status"]):
        p.append(f'<tr><th class="l">{esc(k)}</th><td>{esc(v)}</td></tr>')
    p.append("</table>")

    if not plots:
        figs = {}
    elif figs is not None:
        pass
    elif run is None or an is None:
        figs = {}
    else:
        pending = figures(result, run, samples, an, station)
        try:
            figs = pending.finish()
        finally:
            pending.close()
    captions = figs.get("_captions", {})
    px = figs.get("_font_px", {})

    # The result per axis first, in one line each; then the rest of the summary, each sentence once.
    p.append('<h2>Summary</h2><div id="summary">')
    lines = list(result["summary"])
    verdict = [ln for ln in lines[:1] if ln.startswith("spec: ")]  # the specification's verdict above all
    if verdict:
        p.append('<ul class="axis-results" id="spec-verdict">' + f"<li>{esc(verdict[0])}</li></ul>")
    lines = lines[len(verdict):]
    per_axis = [ln for ln in axis_lines(result) if ln in lines]
    if per_axis:
        p.append('<ul class="axis-results" id="axis-results">' + "".join(f"<li>{esc(ln)}</li>" for ln in per_axis)
                 + "</ul>")
    rest = [ln for ln in lines if ln not in per_axis]
    if rest:
        p.append('<ul class="summary">' + "".join(f"<li>{esc(ln)}</li>" for ln in rest) + "</ul>")
    p.append("</div>")

    p += units_html_section(result)

    # the figure that carries the verdict: first, full width
    if "increments" in figs:
        p.append(_img(figs["increments"], "expected against observed increments",
                      f"Observed against expected increment of each measured step, per axis; error bars "
                      f"{result['criterion']['k_sigma']:g}σ. A step is resolved where its bar stays above the dashed "
                      f"{result['criterion']['fraction']:.0%} line.", "plot-increments", px.get("increments")))
    elif figs.get("_increments_note"):
        p.append(f'<p id="plot-increments-note">{esc(figs["_increments_note"])}</p>')

    if result["measurements"]:
        p.append('<h2>The criterion</h2><div id="criterion">')
        p += [f"<p>{esc(t)}</p>" for t in criterion_text.plain(result)]
        p.append('<details class="stats" id="criterion-statistics"><summary>The statistics behind it</summary><ul>')
        p += [f'<li><math display="inline"><mrow>{mathml}</mrow></math> — {esc(what)}</li>'
              for mathml, _, what in criterion_text.FORMULAS]
        p.append(f"</ul><p>{esc(criterion_text.constants(result))}</p></details></div>")

    if result["resolution"]:
        p.append("<h2>Resolution per axis</h2>")
        p.append(resolution_table(result["resolution"], "resolution"))

    if result["measurements"]:
        p.append("<h2>Measurements</h2>")
        p.append(measurement_table(result["measurements"], "measurements"))
        p += budget_table.html_parts(result)
    notes = [(m["id"], a, n) for m in result["measurements"] for a, n in m["notes"].items()]
    if notes:
        p.append(f"<details><summary>Notes on {len(notes)} measured axis reading(s)</summary><ul>"
                 + "".join(f"<li>#{i} {esc(a)}: {esc(n)}</li>" for i, a, n in notes) + "</ul></details>")

    if result["groups"] and any(len(g["measurements"]) > 1 for g in result["groups"]):
        p.append("<h2>Repeats</h2>")
        units = repeat_units(result["groups"])
        p.append('<table id="repeats"><tr><th>step</th><th>axis</th><th>n</th>'
                 + "".join(f"<th>{esc(name)} ({units[k].unit})</th>" for k, name in REPEAT_COLUMNS)
                 + "<th>ratio (lowest to highest)</th><th>verdict</th></tr>")
        for g in result["groups"]:
            for a, ga in g["per_axis"].items():
                rr = ratio_range(ga["min_ratio"], ga["max_ratio"])
                p.append(f"<tr><td>{esc(g['step'])}</td><td>{esc(a)}</td><td>{ga['n']}</td>"
                         + "".join(f"<td>{units[k].cell(ga[k])}</td>" for k, _ in REPEAT_COLUMNS)
                         + f"<td>{rr}</td><td>{_verdict(ga['verdict'])}</td></tr>")
        p.append("</table>")

    layout = layout_from_result(result)
    if layout:
        paper = difference.paper_label(result["measurements"])
        p.append("<h2>In the paper's layout</h2><p>As the paper's Tables 3–5: per pose the repeats. The paper "
                 f"prints the difference with the opposite sign of the tables above, as {esc(paper[len('difference '):])}; "
                 "its columns say so.</p>")
        for cap, axes, rows in layout:
            p.append(f'<table class="paper"><tr><th class="l" colspan="{1 + 3 * len(axes)}">{esc(cap)}</th></tr><tr><th>serial</th>'
                     + "".join(f"<th>g_{a} before</th><th>g_{a} after</th><th>g_{a} {esc(paper)}</th>"
                               for a in axes) + "</tr>")
            for serial, cells in rows:
                p.append(f"<tr><td>{serial}</td>" + "".join("".join(f"<td>{_m(v)}</td>" for v in cells[a]) for a in axes) + "</tr>")
            p.append("</table>")

    series = [k for k in figs if k.startswith("series-")]
    if series:
        p.append("<h2>Time series</h2>")
        p.append("<p>Raw output (grey), the primary smoothing sequence (green, dashed: first-order exponential "
                 "smoothing) and the before/after window means (red), as in Fig. 4 and 5 of the paper; the before "
                 "window is shaded red, the after window blue, the move and its settling lie between them. Where the "
                 "step is far below the raw noise the scale follows the smoothing and the raw output is left out "
                 "(the panel says so).</p>")
        for k in series:
            mid = k.split("-", 1)[1]
            p.append(_img(figs[k], f"time series of measurement {mid}", captions.get(k, f"Measurement #{mid}."),
                          f"plot-{k}", px.get(k)))
        if figs.get("_series_omitted"):
            p.append(f"<p>{esc(figs['_series_omitted'])}</p>")
    if "timeline" in figs:
        p.append("<h2>Pose timeline</h2>")
        p.append(_img(figs["timeline"], "pose timeline", "The angle commanded to each frame over the run (from the "
                      "journal's move commands)" + (", with the before windows shaded red and the after windows blue."
                                                   if result["measurements"] else "."),
                      "plot-timeline", px.get("timeline")))

    if result.get("noise"):
        p.append("<h2>Noise (overlapping Allan deviation)</h2>")
        if "adev" in figs:
            p.append(_img(figs["adev"], "Allan deviation", "Overlapping ADEV of the `noise` hold per axis with its "
                          "68 % intervals, and the fitted model (white, bias instability, random walk, a Gauss–Markov "
                          "drift where fitted).", "plot-adev",
                          px.get("adev")))
        p.append('<table id="noise"><tr><th>axis</th><th>white density (µg/√Hz)</th><th>bias instability (µg)</th>'
                 "<th>random walk (µg/√s)</th><th>quantisation (µg·s)</th><th>Gauss–Markov (µg)</th>"
                 "<th>its T (s)</th></tr>")
        for a, n in result["noise"].items():
            cells = "".join("<td>—</td>" if v is None else f"<td>{v * 1e6:.3g}</td>" for v in (
                n["white_density_g_rtHz"], n["bias_instability_g"], n["random_walk_g_rts"], n["quantisation_g_s"],
                n.get("gauss_markov_sigma_g")))
            tau = n.get("gauss_markov_tau_s")
            cells += "<td>—</td>" if tau is None else f"<td>{tau:.3g}</td>"
            p.append(f"<tr><td>{esc(a)}</td>{cells}</tr>")
        p.append("</table>")
    p += html_section(result, plots=plots)
    p += gyro_html_section(result, figs)
    if result.get("sampled_windows"):
        p.append('<h2>Sampled windows</h2><table id="sampled"><tr><th>step</th><th class="l">name</th><th>t0 (s)</th>'
                 "<th>t1 (s)</th><th>n</th><th>x mean (g)</th><th>y mean (g)</th><th>z mean (g)</th><th>σ x, y, z (g)</th></tr>")
        for w in result["sampled_windows"]:
            sg = ", ".join("—" if w["sigma_g"].get(a) is None else f"{w['sigma_g'][a]:.2e}" for a in AXES)
            p.append(f"<tr><td>{esc(w['step'])}</td><td class=\"l\">{esc(w['name'])}</td><td>{w['t0']:.3f}</td>"
                     f"<td>{w['t1']:.3f}</td><td>{w['n']}</td>" + "".join(f"<td>{_m(w['mean_g'].get(a))}</td>" for a in AXES)
                     + f"<td>{esc(sg)}</td></tr>")
        p.append("</table>")
    if result["incomplete_measurements"]:
        p.append("<h2>Cut off</h2><ul>")
        p += [f"<li>step {esc(w['step'])}, measurement {esc(w['measurement'])}, repeat {esc(w['repeat'])}: "
              f"{esc(w['phase'])} window {esc(w['t0'])}–{esc(w['t1'])} s recorded, measurement not finished</li>"
              for w in result["incomplete_measurements"]]
        p.append("</ul>")
    if result["faults"]:
        p.append("<h2>Faults</h2><ul>")
        p += [f"<li>t = {esc(f.get('t'))} s, step {esc(f.get('step'))}: {esc(f.get('reason'))} "
              f"(source: {esc(f.get('source'))})</li>" for f in result["faults"]]
        p.append("</ul>")
    if result["checks"]:
        p.append("<h2>Checks</h2><ul>")
        p += [f"<li>line {esc(c.get('line'))}: {'passed' if c.get('passed') else 'FAILED'} — {esc(c.get('text'))}"
              + (f" ({esc(c.get('message'))})" if c.get("message") else "") + "</li>" for c in result["checks"]]
        p.append("</ul>")
    if run is not None:
        steps = run.steps
        if steps:
            p.append('<h2>Steps</h2><table id="steps"><tr><th>step</th><th>line</th><th class="l">statement</th>'
                     "<th>start (s)</th><th>end (s)</th><th>done</th></tr>")
            for s in steps:
                p.append(f"<tr><td>{esc(s['step'])}</td><td>{esc(s['line'])}</td><td class=\"l\">{esc(s['text'])}</td>"
                         f"<td>{esc(_t(s['t0']))}</td><td>{esc(_t(s['t1']))}</td><td>{'yes' if s['completed'] else 'no'}</td></tr>")
            p.append("</table>")
        if run.logs:
            p.append("<h2>Log</h2><ul>")
            p += [f"<li>t = {esc(_t(e.get('t')))} s, line {esc(e.get('line'))}: {esc(e.get('message'))}</li>" for e in run.logs]
            p.append("</ul>")
    fig_notes = list(figs.get("_notes", []))
    if fig_notes:
        p.append("<h2>Figures not drawn</h2><ul>" + "".join(f"<li>{esc(n)}</li>" for n in fig_notes) + "</ul>")
    if result["notes"]:
        p.append("<h2>Data notes</h2><ul>" + "".join(f"<li>{esc(n)}</li>" for n in result["notes"]) + "</ul>")
    maps = sorted((k for k in figs if k.startswith("region-")), key=lambda k: int(k.split("-")[1]))
    if maps or figs.get("_region_notes"):
        p.append('<h2 id="appendix-maps">Appendix: effective-angle maps</h2>')
        for k in maps:
            p.append(_img(figs[k], "effective-angle map", captions.get(k, ""), f"plot-{k}", px.get(k)))
        p += [f"<p>{esc(n)}</p>" for n in figs.get("_region_notes", [])]
    if run is not None:
        src = (run.path / "procedure.yaml")
        try:
            text = src.read_text(encoding="utf-8", errors="replace")
        except OSError:
            text = None
        if text is not None:
            p.append(f"<h2>Procedure file</h2><pre id=\"procedure-source\">{esc(text)}</pre>")
    s = result["samples"]
    p.append(f"<p>Samples: {s['count']} read from {esc(s['source'] or 'nowhere')}"
             + (f" at {s['rate_hz']:.4g} Hz" if s.get("rate_hz") else "") + "."
             + (f" <strong>{s['not_written']} sample(s) received were NOT written.</strong>" if s.get("not_written") else "")
             + f" Report generated {esc(h.get('report_generated'))} "
             f"by tiltlab {esc(h.get('report_tiltlab_version'))}; result schema {esc(result['schema'])}/{result['schema_version']}.</p>")
    p.append("</body></html>")
    return "\n".join(p)


def _t(v) -> str:
    return "—" if v is None else f"{float(v):.2f}"


def gyro_html_section(result: dict, figs: dict | None = None) -> list[str]:
    gyro = result.get("gyro") or {}
    if not gyro:
        return []
    p = [f'<h2 id="gyro">{GYRO_TITLE}</h2>', f"<p>{esc(GYRO_NOTE)}</p>"]
    figs = figs or {}
    if "gyro" in figs:
        p.append(_img(figs["gyro"], "Gyro rate-transfer residuals", "Residual of each rate point from its axis's "
                      "fitted line (`residual_dps`, drawn in deg/h) against the input rate: the line's bias and scale "
                      "factor taken out, what is left is the nonlinearity and the asymmetry.", "plot-gyro",
                      (figs.get("_font_px") or {}).get("gyro")))
    p.append('<table id="gyro-estimates"><tr>' + "".join(f"<th>{esc(h)}</th>" for h in GYRO_HEAD) + "</tr>")
    p += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in gyro_rows(result)]
    p.append("</table>")
    for a, g in gyro.items():
        p.append(f'<table id="gyro-points-{esc(a)}"><caption>Points, gyro {esc(a)}</caption><tr>'
                 + "".join(f"<th>{esc(h)}</th>" for h in GYRO_POINT_HEAD) + "</tr>")
        p += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in gyro_point_rows(g)]
        p.append("</table>")
    return p
