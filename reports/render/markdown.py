"""report.md: the result record as a document an engineer can read, diff and paste."""

from __future__ import annotations

from tiltlab.reports.analysis import difference
from tiltlab.reports.analysis.measurements import AXES, fmt_g
from tiltlab.reports.render import budget_table, criterion_text
from tiltlab.reports.render.calibration_section import markdown_section, unit_markdown_lines
from tiltlab.reports.render.columns import column_unit
from tiltlab.reports.render.tables import layout_from_result


def _md(text) -> str:
    """Text from procedure/station files inside Markdown: no raw HTML, no table breaks."""
    s = "" if text is None else str(text)
    s = s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace("|", "\\|")
    return " ".join(s.split())


def _e(v) -> str:
    """A small value in g, in scientific notation with enough figures for µg increments."""
    return "—" if v is None else f"{v:+.4e}"


def _sentence(text) -> str:
    """A reason from the journal as a sentence of its own (capitalised, with a full stop)."""
    s = " ".join(str(text or "").split())
    if not s:
        return ""
    s = s[0].upper() + s[1:]
    return s if s[-1] in ".!?" else s + "."


def _m(v) -> str:
    """A window mean in g to 1 ng, so a µg step is visible in the before/after columns."""
    return "—" if v is None else f"{v:+.9f}"


# The Repeats table's columns in g: (the group's key, the header's name); one unit each.
REPEAT_COLUMNS = (("expected_g", "expected"), ("mean_difference_g", "mean difference"), ("spread_g", "spread (1σ)"))


def repeat_units(groups) -> dict:
    """The unit of each Repeats column, from every group's value in it (reports/render/columns.py)."""
    return {k: column_unit([ga[k] for g in groups for ga in g["per_axis"].values()]) for k, _ in REPEAT_COLUMNS}


def ratio_range(lo, hi) -> str:
    """A repeat group's ratios from lowest to highest: `−0.161` when they agree to the printed digits,
    `−0.161 to +0.052` otherwise (a dash between two signed numbers reads as `-0.161–-0.161`)."""
    if lo is None or hi is None:
        return "—"
    a, b = f"{lo:+.3f}".replace("-", "−"), f"{hi:+.3f}".replace("-", "−")
    return a if a == b else f"{a} to {b}"


def status_text(status: str, resumed: bool | None) -> str:
    """The header's status: a resumed run says so there, not only in its Faults section."""
    s = status.upper() if status != "completed" else "completed"
    return s + (" (resumed after an interruption: see Faults)" if resumed else "")


def _sig(v) -> str:
    return "—" if v is None else f"{v:.2e}"


def report_title(result: dict) -> str:
    """What the report is of, from what the run measured: a resolution test (measurements), a
    calibration, a noise run (Allan deviation), or a combination; a run with none of them is a run."""
    kinds = [k for k, present in (("resolution test", result.get("measurements")),
                                  ("calibration", result.get("calibration")),
                                  ("noise (Allan deviation)", result.get("noise")),
                                  ("gyro", result.get("gyro"))) if present]
    what = " and ".join([", ".join(kinds[:-1]), kinds[-1]] if len(kinds) > 2 else kinds) if kinds else "run"
    name = (result.get("header") or {}).get("procedure") or "run"
    return f"{what[0].upper()}{what[1:]} report: {name}"


def timing_text(parts: list[str]) -> str:
    """How each part of the run ran: `virtual time`, or per part when it was resumed."""
    if len(parts) == 1:
        return parts[0]
    if len(set(parts)) == 1:
        which = "both parts: the run and its resume" if len(parts) == 2 else f"all {len(parts)} parts: the run and its resumes"
        return f"{parts[0]} ({which})"
    return ", ".join(f"part {i} {p}" for i, p in enumerate(parts, 1))


def header_rows(h: dict, status: str) -> list[tuple[str, str]]:
    drivers = h.get("drivers") or {}
    if isinstance(drivers, dict):
        dtext = ", ".join(
            f"{k}: {v.get('name', '?')}" + (f" (version {v['version']})" if v.get("version") not in (None, "") else "")
            if isinstance(v, dict) else f"{k}: {v}"
            for k, v in drivers.items())
    else:
        dtext = str(drivers)
    rows = [
        # whose unit and who ran it first: what a report is filed under
        ("Unit", h.get("unit") or (", ".join(f"{n}: {sn}" for n, sn in h["units"].items()) if h.get("units")
                                   else "not recorded")),
        ("Operator", h.get("operator") or "not recorded"),
        ("Procedure", f"{h.get('procedure') or '?'}" + (f" — {h['title']}" if h.get("title") else "")),
        ("Procedure file", f"{h.get('procedure_file') or 'procedure.yaml'}"),
        ("Procedure SHA-256", f"{h.get('procedure_sha256') or '?'}"
         + (" (copy in the run folder does NOT match)" if h.get("procedure_copy_matches") is False else "")),
        ("Station", f"{h.get('station') or '?'}" + (f" — {h['station_title']}" if h.get("station_title") else "")
         # said once: a station's title often says it already
         + (" (simulated)" if h.get("simulated") and "simulated" not in str(h.get("station_title") or "").lower() else "")),
        ("tiltlab version", f"{h.get('tiltlab_version') or '?'} (report by {h.get('report_tiltlab_version')})"),
        ("Drivers", dtext or "?"),
    ]
    # A seed means something only on a simulated station; on hardware it would mislead.
    if h.get("simulated") or (h.get("simulated") is None and h.get("seed") is not None):
        rows.append(("Seed", str(h.get("seed"))))
    rows += [
        ("Start", f"{h.get('start_wall') or '?'}"),
        ("End", f"{h.get('end_wall') or '?'}"
         + (f" ({(h['end_t'] - h['start_t']):.1f} s of station time)" if h.get("end_t") is not None and h.get("start_t") is not None else "")),
        ("Status", status_text(status, h.get("resumed"))),
    ]
    if h.get("timing_parts"):
        rows.append(("Timing", timing_text(h["timing_parts"])))
    if h.get("params_given"):
        from tiltlab.engine.lang.param_override import given_text

        rows.insert(3, ("Parameters given", given_text(h["params_given"])))
    return rows


def noise_section(result: dict) -> list[str]:
    """The Allan-deviation table of a `sample … as noise` hold (result.json's noise.<axis>)."""
    noise = result.get("noise") or {}
    if not noise:
        return []
    out = ["", "## Noise (overlapping Allan deviation of the `noise` hold)", "",
           "| axis | white density (µg/√Hz) | bias instability (µg) | random walk (µg/√s) | quantisation (µg·s) "
           "| Gauss–Markov (µg; T s) | τ (s) |",
           "|---|---|---|---|---|---|---|"]
    def u(v, scale=1e6):
        return "—" if v is None else f"{v * scale:.3g}"
    for a, n in noise.items():
        out.append(f"| {a} | {u(n['white_density_g_rtHz'])} | {u(n['bias_instability_g'])} | "
                   f"{u(n['random_walk_g_rts'])} | {u(n['quantisation_g_s'])} | {_gm_cell(n)} "
                   f"| {n['tau_s'][0]:.3g}–{n['tau_s'][-1]:.3g} |")
    out += ["", "ADEV per τ (µg; 68 % interval):", ""]
    for a, n in noise.items():
        cells = ", ".join(f"{t:.3g} s: {d * 1e6:.3g} [{lo * 1e6:.3g}, {hi * 1e6:.3g}]"
                          for t, d, lo, hi in zip(n["tau_s"], n["adev_g"], n["adev_lo_g"], n["adev_hi_g"]))
        out.append(f"- {a}: {cells}")
    return out


# -- the gyro (result.json gyro.<axis>, docs/results.md "Gyro rate transfer"); report.html uses the same rows
GYRO_TITLE = "Gyro rate transfer"
GYRO_KEYS = (("bias_dph", "bias", "deg/h", "{:.4g}"), ("scale_factor_ppm", "scale factor error", "ppm", "{:.4g}"),
             ("nonlinearity_ppm", "nonlinearity (of full scale)", "ppm", "{:.3g}"),
             ("asymmetry_ppm", "asymmetry", "ppm", "{:.3g}"))


def _gyro_v(fmt: str, v) -> str:
    return "—" if v is None else fmt.format(v)


def gyro_rows(result: dict) -> list[list[str]]:
    """[axis, then value ± σ per estimate] for each axis."""
    out = []
    for a, g in (result.get("gyro") or {}).items():
        s = g.get("sigma") or {}
        out.append([a] + [f"{_gyro_v(f, g.get(k))} ± {_gyro_v(f, s.get(k))}" if g.get(k) is not None else "—"
                          for k, _, _, f in GYRO_KEYS])
    return out


def gyro_point_rows(g: dict) -> list[list[str]]:
    return [[f"{p['rate_dps']:.4f}", f"{p['output_dps']:.6f}", f"{p['residual_dps'] * 3600:.3f}"]
            for p in g.get("points") or []]


GYRO_HEAD = ["axis"] + [f"{name} ({unit})" for _, name, unit, _ in GYRO_KEYS]
GYRO_POINT_HEAD = ["input (deg/s)", "output (deg/s)", "residual (deg/h)"]
GYRO_NOTE = ("Each point is a measured rate segment's mean over its whole revolutions (or a static `bias` window); "
             "its input is the table's rate along the axis plus the earth's rate along it (docs/gyro.md).")


def gyro_section(result: dict) -> list[str]:
    """The rate transfer's (or bias tumble's) estimates with their σ, then each axis's points."""
    gyro = result.get("gyro") or {}
    if not gyro:
        return []
    out = ["", f"## {GYRO_TITLE}", "", GYRO_NOTE, "",
           "| " + " | ".join(GYRO_HEAD) + " |", "|" + "---|" * len(GYRO_HEAD)]
    out += ["| " + " | ".join(r) + " |" for r in gyro_rows(result)]
    for a, g in gyro.items():
        out += ["", f"Points, gyro {a}:", "", "| " + " | ".join(GYRO_POINT_HEAD) + " |", "|---|---|---|"]
        out += ["| " + " | ".join(r) + " |" for r in gyro_point_rows(g)]
    return out


def resolution_lines(resolution: dict) -> list[str]:
    """The bracket per axis, a table and each axis's statement."""
    out = ["| axis | lower (not resolved) | upper (resolved) | resolved steps | unresolved steps | inconclusive | untestable |",
           "|---|---|---|---|---|---|---|"]
    for a, r in resolution.items():
        out.append(f"| {a} | {fmt_g(r['lower_g'])} | {fmt_g(r['upper_g'])} | {len(r['resolved_g'])} | "
                   f"{len(r['unresolved_g'])} | {len(r['inconclusive_g'])} | {len(r['untestable_g'])} |")
    return out + [""] + [f"- {a}: {_md(r['statement'])}" for a, r in resolution.items()]


def measurement_lines(measurements: list) -> list[str]:
    """One row per measurement and measured axis."""
    back = difference.any_back(measurements)  # the back window's column where a measure has one
    out = ["| # | step | rep | axis | before (g) | after (g) | " + ("back (g) | " if back else "")
           + f"{difference.label(measurements)} (g) | expected (g) | ratio | σ (g) | verdict |",
           "|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if back else "")]
    for m in measurements:
        for a in AXES:
            if a not in m["axes"]:
                continue
            ratio = m["ratio"].get(a)
            back_cell = f"{_m((m.get('back_g') or {}).get(a))} | " if back else ""
            out.append(
                f"| {m['id']} | {m['step']} | {m['repeat']} | {a} | {_m(m['before_g'][a])} | {_m(m['after_g'][a])} | "
                f"{back_cell}{_e(m['difference_g'][a])} | {_e(m['expected_g'][a])} | {'—' if ratio is None else f'{ratio:.3f}'} | "
                f"{_sig(m['sigma_g'][a])} | {m['verdict'][a]} |")
    return out


def units_section(result: dict) -> list[str]:
    """A run on a station with several units (result.json `duts`): a section per unit, its summary,
    its bracket per axis and its measurements, each judged on its own samples and increments."""
    duts = result.get("duts") or {}
    if not duts:
        return []
    out = ["", "## Units on the table", "",
           f"{len(duts)} units were measured on the same moves; each is judged on its own samples, through "
           "its own mounting, dead band and noise. The sections after this one are the first unit's."]
    for name, d in duts.items():
        out += ["", f"### Unit {_md(name)} ({_md(d['unit'])})", ""]
        out += [f"- {_md(s)}" for s in d["summary"]]
        if d["resolution"]:
            out += [""] + resolution_lines(d["resolution"])
        if d["measurements"]:
            out += [""] + measurement_lines(d["measurements"])
        if d.get("calibration"):
            out += [""] + unit_markdown_lines(d["calibration"])
    return out


def render(result: dict) -> str:
    h = result["header"]
    out = [f"# {_md(report_title(result))}", ""]
    if result["status"] != "completed":
        out += [f"> **This run did not complete (status: {result['status']}).** "
                f"{_md(_sentence(result.get('reason')))} Only the measurements finished before the end are evaluated.", ""]
    out += ["| | |", "|---|---|"]
    out += [f"| {k} | {_md(v)} |" for k, v in header_rows(h, result["status"])]
    out += ["", "## Summary", ""]
    out += [f"- {_md(s)}" for s in result["summary"]]
    out += units_section(result)
    if result["measurements"]:
        out += ["", "## The criterion"]
        for t in criterion_text.plain(result):  # a paragraph each
            out += ["", _md(t)]
        out += ["", "The statistics behind it:", ""]
        out += [f"- {f}: {_md(what)}" for _, f, what in criterion_text.FORMULAS]
        out += ["", _md(criterion_text.constants(result))]
    if result["resolution"]:
        out += ["", "## Resolution per axis", ""] + resolution_lines(result["resolution"])
    if result["measurements"]:
        out += ["", "## Measurements", ""] + measurement_lines(result["measurements"])
    out += budget_table.markdown_lines(result)
    if result["groups"] and any(len(g["measurements"]) > 1 for g in result["groups"]):
        units = repeat_units(result["groups"])
        out += ["", "## Repeats", "", "| step | axis | n | " + " | ".join(f"{name} ({units[k].unit})" for k, name in REPEAT_COLUMNS)
                + " | ratio (lowest to highest) | verdict |", "|---|---|---|---|---|---|---|---|"]
        for g in result["groups"]:
            for a, ga in g["per_axis"].items():
                rr = ratio_range(ga["min_ratio"], ga["max_ratio"])
                out.append(f"| {g['step']} | {a} | {ga['n']} | " + " | ".join(units[k].cell(ga[k]) for k, _ in REPEAT_COLUMNS)
                           + f" | {rr} | {ga['verdict']} |")
    layout = layout_from_result(result)
    if layout:
        out += ["", "## In the paper's layout (Tables 3–5)", "",
                f"The paper prints the difference with the opposite sign of the tables above, as "
                f"{difference.paper_label(result['measurements'])[len('difference '):]}; its columns say so.", ""]
        paper = difference.paper_label(result["measurements"])
        for cap, axes, rows in layout:
            out += [f"**{_md(cap)}**", "",
                    "| serial | " + " | ".join(f"g_{a} before | g_{a} after | g_{a} {paper}"
                                               for a in axes) + " |",
                    "|---|" + "---|---|---|" * len(axes)]
            for serial, cells in rows:
                out.append(f"| {serial} | " + " | ".join(" | ".join(_m(v) for v in cells[a]) for a in axes) + " |")
            out.append("")
    notes = [(m["id"], a, n) for m in result["measurements"] for a, n in m["notes"].items()]
    if notes:
        out += ["", "### Notes on measurements", ""]
        out += [f"- #{i} {a}: {_md(n)}" for i, a, n in notes]
    if result.get("sampled_windows"):
        out += ["", "## Sampled windows (`sample … as NAME`)", "",
                "| step | name | t0 (s) | t1 (s) | n | x mean (g) | y mean (g) | z mean (g) | σ x, y, z (g) |",
                "|---|---|---|---|---|---|---|---|---|"]
        for w in result["sampled_windows"]:
            sg = ", ".join(_sig(w["sigma_g"].get(a)) for a in AXES)
            out.append(f"| {w['step']} | {_md(w['name'])} | {w['t0']:.3f} | {w['t1']:.3f} | {w['n']} | "
                       + " | ".join(_m(w["mean_g"].get(a)) for a in AXES) + f" | {sg} |")
    out += noise_section(result)
    out += gyro_section(result)
    if result["incomplete_measurements"]:
        out += ["", "## Cut off", ""]
        out += [f"- step {w['step']}, measurement {w['measurement']}, repeat {w['repeat']}: {w['phase']} window "
                f"{w['t0']}–{w['t1']} s recorded, measurement not finished" for w in result["incomplete_measurements"]]
    if result["faults"]:
        out += ["", "## Faults", ""]
        out += [f"- t = {f.get('t')} s, step {f.get('step')}: {_md(f.get('reason'))} (source: {_md(f.get('source'))})"
                for f in result["faults"]]
    if result["checks"]:
        out += ["", "## Checks", ""]
        out += [f"- line {c.get('line')}: {'passed' if c.get('passed') else 'FAILED'} — {_md(c.get('text'))}"
                + (f" ({_md(c.get('message'))})" if c.get("message") else "") for c in result["checks"]]
    out += markdown_section(result)
    if result["notes"]:
        out += ["", "## Data notes", ""] + [f"- {_md(n)}" for n in result["notes"]]
    s = result["samples"]
    out += ["", f"Samples: {s['count']} read from {s['source'] or 'nowhere'}"
            + (f" at {s['rate_hz']:.4g} Hz" if s.get("rate_hz") else "") + "."
            + (f" {s['not_written']} sample(s) received were NOT written." if s.get("not_written") else ""), ""]
    return "\n".join(out)


def _gm_cell(n: dict) -> str:
    """The Gauss–Markov term of a noise fit (docs/results.md): σ and T, or — where it was not favoured."""
    sigma, tau = n.get("gauss_markov_sigma_g"), n.get("gauss_markov_tau_s")
    return "—" if sigma is None or tau is None else f"{sigma * 1e6:.3g}; {tau:.3g}"
