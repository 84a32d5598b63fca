"""report.html: one self-contained file — styles inline, plots as base64 PNG, no script, nothing fetched.

Every string that comes from the run folder (procedure and station text, step texts, log and fault
messages, labels) goes through `esc` (html.escape with quotes); the document carries a
Content-Security-Policy that forbids scripts and remote loads, so even a missed escape could not run.
"""

from __future__ import annotations

import html as _html

from .analysis import AXES, fmt_g
from .markdown import _sentence, header_rows
from .tables import layout_from_result

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"

STYLE = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:2em auto;max-width:1100px;color:#222;padding:0 1em}
h1{font-size:1.6em;margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ccc;padding-bottom:.2em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #ccc;padding:.25em .5em;text-align:right}
th{background:#f2f2f2}td.l,th.l{text-align:left}.hdr td{text-align:left}
.banner{background:#fde2e1;border:2px solid #c0392b;padding:.8em 1em;margin:1em 0;font-weight:600}
.ok{color:#1e7d32;font-weight:600}.bad{color:#b71c1c;font-weight:600}.unk{color:#8a6d00;font-weight:600}
figure{margin:1em 0;display:inline-block;vertical-align:top}figure img{max-width:100%}img.plot{border:1px solid #6a6a6b}#plot-region img{max-width:900px}figcaption{font-size:.85em;color:#555}
.summary li{margin:.3em 0}pre{background:#f7f7f7;padding:.6em;overflow:auto;font-size:.85em}
"""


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


def _img(fig_b64: str, alt: str, caption: str, ident: str) -> str:
    return (f'<figure id="{esc(ident)}"><img class="plot" alt="{esc(alt)}" src="data:image/png;base64,{fig_b64}">'
            f"<figcaption>{esc(caption)}</figcaption></figure>")


def render(result: dict, run=None, samples=None, an=None, station=None, *, plots: bool = True) -> str:
    h = result["header"]
    title = f"Resolution test report: {h.get('procedure') or 'run'}"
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

    p.append('<h2>Summary</h2><ul class="summary" id="summary">')
    p += [f"<li>{esc(s)}</li>" for s in result["summary"]]
    p.append("</ul>")

    crit = result["criterion"]
    if result["resolution"]:
        p.append("<h2>Resolution per axis</h2>")
        p.append('<table id="resolution"><tr><th>axis</th><th>lower (not resolved)</th><th>upper (resolved)</th>'
                 '<th>resolved</th><th>unresolved</th><th>inconclusive</th><th>untestable</th><th class="l">statement</th></tr>')
        for a, r in result["resolution"].items():
            p.append(f"<tr><td>{esc(a)}</td><td>{esc(fmt_g(r['lower_g']))}</td><td>{esc(fmt_g(r['upper_g']))}</td>"
                     f"<td>{len(r['resolved_g'])}</td><td>{len(r['unresolved_g'])}</td><td>{len(r['inconclusive_g'])}</td>"
                     f"<td>{len(r['untestable_g'])}</td>"
                     f'<td class="l">{esc(r["statement"])}</td></tr>')
        p.append("</table>")
        p.append(f"<p>Criterion (IEEE 1293): output change ≥ {crit['fraction']:.0%} of the expected change, judged on the "
                 f"{crit['k_sigma']:g}σ confidence bound of the difference (k widened for σ of few degrees of freedom); σ by {esc(crit['sigma_method'])}.</p>")

    figs = {}
    if plots and run is not None and an is not None:
        try:
            from . import plots as _plots
        except ImportError as e:  # matplotlib missing: the report is still whole, without figures
            figs = {"_error": f"plots unavailable: {e}"}
        else:
            figs = _plots.all_figures(result, run, samples, an, station)
    if "increments" in figs:
        p.append(_img(figs["increments"], "expected against observed increments",
                      "Observed against expected increment per axis, error bars 3σ; the dashed line is the 50 % criterion.",
                      "plot-increments"))
    elif figs.get("_increments_note"):
        p.append(f'<p id="plot-increments-note">{esc(figs["_increments_note"])}</p>')

    if result["measurements"]:
        p.append("<h2>Measurements</h2>")
        p.append('<table id="measurements"><tr><th>#</th><th>step</th><th>rep</th><th>axis</th><th>before (g)</th>'
                 "<th>after (g)</th><th>difference (g)</th><th>expected (g)</th><th>ratio</th><th>σ (g)</th><th>verdict</th></tr>")
        for m in result["measurements"]:
            for a in AXES:
                if a not in m["axes"]:
                    continue
                ratio = m["ratio"].get(a)
                sig = m["sigma_g"][a]
                p.append(f"<tr><td>{m['id']}</td><td>{esc(m['step'])}</td><td>{m['repeat']}</td><td>{a}</td>"
                         f"<td>{_m(m['before_g'][a])}</td><td>{_m(m['after_g'][a])}</td><td>{_e(m['difference_g'][a])}</td>"
                         f"<td>{_e(m['expected_g'][a])}</td><td>{'—' if ratio is None else f'{ratio:.3f}'}</td>"
                         f"<td>{'—' if sig is None else f'{sig:.2e}'}</td><td>{_verdict(m['verdict'][a])}</td></tr>")
        p.append("</table>")
    notes = [(m["id"], a, n) for m in result["measurements"] for a, n in m["notes"].items()]
    if notes:
        p.append(f"<details><summary>Notes on {len(notes)} measured axis reading(s)</summary><ul>"
                 + "".join(f"<li>#{i} {esc(a)}: {esc(n)}</li>" for i, a, n in notes) + "</ul></details>")

    if result["groups"] and any(len(g["measurements"]) > 1 for g in result["groups"]):
        p.append("<h2>Repeats</h2>")
        p.append('<table id="repeats"><tr><th>step</th><th>axis</th><th>n</th><th>expected</th><th>mean difference</th>'
                 "<th>spread (1σ)</th><th>ratio min–max</th><th>verdict</th></tr>")
        for g in result["groups"]:
            for a, ga in g["per_axis"].items():
                rr = "—" if ga["min_ratio"] is None else f"{ga['min_ratio']:.3f}–{ga['max_ratio']:.3f}"
                p.append(f"<tr><td>{esc(g['step'])}</td><td>{esc(a)}</td><td>{ga['n']}</td><td>{esc(fmt_g(ga['expected_g']))}</td>"
                         f"<td>{esc(fmt_g(ga['mean_difference_g']))}</td><td>{esc(fmt_g(ga['spread_g']))}</td>"
                         f"<td>{rr}</td><td>{_verdict(ga['verdict'])}</td></tr>")
        p.append("</table>")

    layout = layout_from_result(result)
    if layout:
        p.append("<h2>In the paper's layout</h2><p>As the paper's Tables 3–5: per pose the repeats, with the "
                 "difference printed as before − after.</p>")
        for cap, axes, rows in layout:
            p.append(f'<table class="paper"><tr><th class="l" colspan="{1 + 3 * len(axes)}">{esc(cap)}</th></tr><tr><th>serial</th>'
                     + "".join(f"<th>g_{a} before</th><th>g_{a} after</th><th>g_{a} difference</th>" for a in axes) + "</tr>")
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
            cap = figs.get("_captions", {}).get(k, f"Measurement #{mid}")
            p.append(_img(figs[k], f"time series of measurement {mid}", cap, f"plot-{k}"))
        if figs.get("_series_omitted"):
            p.append(f"<p>{esc(figs['_series_omitted'])}</p>")
    if "region" in figs:
        p.append("<h2>Effective-angle map</h2>")
        p.append(_img(figs["region"], "effective-angle map", "Where the move's increments stay within the bound "
                      "(shaded), with the measured poses marked.", "plot-region"))
    elif figs.get("_region_note"):
        p.append("<h2>Effective-angle map</h2>" + f"<p>{esc(figs['_region_note'])}</p>")
    if "timeline" in figs:
        p.append("<h2>Pose timeline</h2>")
        p.append(_img(figs["timeline"], "pose timeline", "Commanded frames over the run (from the journal's move "
                      "commands); measurement windows shaded.", "plot-timeline"))

    if result.get("noise"):
        p.append("<h2>Noise (overlapping Allan deviation)</h2>")
        if "adev" in figs:
            p.append(_img(figs["adev"], "Allan deviation", "Overlapping ADEV of the `noise` hold per axis with its "
                          "68 % intervals, and the fitted model (white, bias instability, random walk).", "plot-adev"))
        p.append('<table id="noise"><tr><th>axis</th><th>white density (µg/√Hz)</th><th>bias instability (µg)</th>'
                 "<th>random walk (µg/√s)</th><th>quantisation (µg·s)</th></tr>")
        for a, n in result["noise"].items():
            cells = "".join("<td>—</td>" if v is None else f"<td>{v * 1e6:.3g}</td>" for v in (
                n["white_density_g_rtHz"], n["bias_instability_g"], n["random_walk_g_rts"], n["quantisation_g_s"]))
            p.append(f"<tr><td>{esc(a)}</td>{cells}</tr>")
        p.append("</table>")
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
    fig_notes = list(figs.get("_notes", [])) + ([figs["_error"]] if figs.get("_error") else [])
    if fig_notes:
        p.append("<h2>Figures not drawn</h2><ul>" + "".join(f"<li>{esc(n)}</li>" for n in fig_notes) + "</ul>")
    if result["notes"]:
        p.append("<h2>Data notes</h2><ul>" + "".join(f"<li>{esc(n)}</li>" for n in result["notes"]) + "</ul>")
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
             + (f" at {s['rate_hz']:.4g} Hz" if s.get("rate_hz") else "") + f". Report generated {esc(h.get('report_generated'))} "
             f"by tiltlab {esc(h.get('report_tiltlab_version'))}; result schema {esc(result['schema'])}/{result['schema_version']}.</p>")
    p.append("</body></html>")
    return "\n".join(p)


def _t(v) -> str:
    return "—" if v is None else f"{float(v):.2f}"
