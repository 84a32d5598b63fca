"""result.json: one versioned record of a run's outcome that report.md and report.html are rendered from
(schema in docs/results.md).
"""

from __future__ import annotations

import hashlib
import math
import os
from datetime import datetime, timezone
from pathlib import Path

from tiltlab.engine import __version__
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.source_yaml import load_text
from tiltlab.reports.analysis.adev.gyro_noise import statement as gyro_noise_statement
from tiltlab.reports.analysis.allan import statement as noise_statement
from tiltlab.reports.analysis.axis_line import axis_lines
from tiltlab.reports.analysis.difference import WITH_BACK
from tiltlab.reports.analysis.journal import Run
from tiltlab.reports.analysis.measurements import (
    AXES,
    Analysis,
    MeasurementResult,
    fmt_g,
)
from tiltlab.reports.analysis.run import run_is_simulated, run_station_or_none
from tiltlab.reports.analysis.spec_verdict import spec_limits, spec_line, spec_records

SCHEMA = "tiltlab-result"
SCHEMA_VERSION = 1


def operator_name(option: str | None, run: Run | None = None) -> str | None:
    """The operator: the option, else the one the run recorded (who ran it), else TILTLAB_OPERATOR,
    else USER/USERNAME."""
    if option:
        return option
    if run is not None and run.start.get("operator"):
        return str(run.start["operator"])
    return os.environ.get("TILTLAB_OPERATOR") or os.environ.get("USER") or os.environ.get("USERNAME") or None


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _yaml_head(path: Path) -> dict:
    """Top-level scalars of a procedure or station file, without running the DSL parser (the report
    must be made even for a procedure that no longer parses)."""
    try:  # the same safe loader as check and run: no aliases, so no bomb and no cycle (docs/dsl.md)
        doc = load_text(path.read_text(encoding="utf-8", errors="replace"), str(path))
    except (OSError, DiagnosticError):
        return {}
    if not isinstance(doc, dict):
        return {}
    return doc


def header(run: Run, operator: str | None = None) -> dict:
    s = run.start
    proc = _yaml_head(run.path / "procedure.yaml")
    station = _yaml_head(run.path / "station.yaml")
    sha = _sha256(run.path / "procedure.yaml")
    journal_sha = s.get("procedure_sha256")
    first, last = run.events[0], run.events[-1]
    imu = station.get("imu") if isinstance(station.get("imu"), dict) else {}
    return {
        "procedure": s.get("procedure") or proc.get("procedure"),
        "title": proc.get("title"),
        "procedure_file": s.get("procedure_file"),
        "procedure_sha256": journal_sha or sha,
        "procedure_copy_matches": (sha == journal_sha) if (sha and journal_sha) else None,
        "station": s.get("station") or station.get("station"),
        "station_title": station.get("title"),
        "station_file": s.get("station_file"),
        "station_sha256": _sha256(run.path / "station.yaml"),
        "simulated": _simulated(run, s, station),
        "seed": s.get("seed"),
        "realtime": s.get("realtime"),
        "tiltlab_version": s.get("tiltlab_version"),
        "report_tiltlab_version": _version(),
        "drivers": s.get("drivers"),
        "imu_resolution_configured": imu.get("resolution") if isinstance(imu, dict) else None,
        "start_wall": first.get("wall"),
        "end_wall": last.get("wall"),
        "start_t": first.get("t"),
        "end_t": last.get("t"),
        "operator": operator_name(operator, run),
        "unit": s.get("unit"),
        # a station with several units (run_start's `units`): each unit's serial by its name
        **({"units": {n: (u or {}).get("unit") for n, u in s["units"].items()}}
           if isinstance(s.get("units"), dict) else {}),
        "timing_parts": ["real time" if p.get("realtime") else "virtual time" for p in run.starts],
        "params_given": run.starts[0].get("params_given") or {},
        "resumed": len(run.starts) > 1 or bool(s.get("resumed_from")),
        "report_generated": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def _simulated(run: Run, start: dict, station: dict) -> bool | None:
    return run_is_simulated(run, run_station_or_none(run.path))


def _version() -> str:
    return __version__


def _num(v):
    if v is None:
        return None
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _window(w) -> dict | None:
    if w is None:
        return None
    return {"t0": w.t0, "t1": w.t1, "n": w.n, "expected_n": w.expected_n, "missing": w.missing,
            "mean_g": w.mean_g, "sigma_g": w.sigma_g, "block": w.block, "drift_g_per_s": w.drift_g_per_s}


def _sigma_check(c) -> dict:
    """repeat_sigma.ScatterCheck: the test of σ by the scatter of first-step repeats and null differences."""
    return {"dof": c.dof, "groups": c.groups, "chi2": _num(c.chi2), "p_value": _num(c.p_value),
            "ratio": _num(c.ratio), "rejected": c.rejected, "null_pairs": c.null_pairs}


def measurement_record(m: MeasurementResult) -> dict:
    res, p = m.results, m.planned
    measured = [a for a in AXES if a in p.axes]
    return {
        "id": p.id, "step": p.step, "line": p.line, "label": p.label, "repeat": p.repeat,
        "axes": list(p.axes), "pose_deg": p.pose_deg, "move_deg": p.move_deg,
        "before_g": {a: _num(res[a].before_g) for a in AXES},
        "after_g": {a: _num(res[a].after_g) for a in AXES},
        "difference_g": {a: _num(res[a].difference_g) for a in AXES},
        "expected_g": {a: _num(res[a].expected_g) for a in AXES},
        "expected_sigma_g": {a: _num(res[a].expected_sigma_g) for a in AXES},
        "budget": m.budget,
        "ratio": {a: _num(res[a].ratio) for a in AXES},
        "sigma_g": {a: _num(res[a].sigma_g) for a in AXES},
        "sigma_model_g": {a: _num(res[a].sigma_model_g) for a in AXES},
        "sigma_windows_g": {a: _num(res[a].sigma_windows_g) for a in AXES},
        "sigma_source": {a: res[a].sigma_source for a in measured},
        "design": p.design, "weights": m.weights,
        "back_g": {a: _num(res[a].back_g) for a in AXES} if m.back is not None else None,
        "history": p.history,
        "ratio_bounds": {a: [_num(res[a].ratio_low), _num(res[a].ratio_high)] for a in measured},
        "k_used": {a: _num(res[a].k_used) for a in measured},
        "verdict": {a: res[a].verdict for a in measured},
        "resolved": {a: res[a].resolved for a in measured},
        "notes": {a: res[a].note for a in AXES if res[a].note},
        "windows": {"before": _window(m.before), "after": _window(m.after),
                    **({"back": _window(m.back)} if m.back is not None else {})},
    }


def build_result(run: Run, an: Analysis, operator: str | None = None, lead: list[str] = ()) -> dict:
    """result.json's record. `lead`: the figures of a `calibrate:` (reports/analysis/calibration.py),
    which open the summary as a noise hold's do when the run measured no step."""
    hdr = header(run, operator)
    status = run.status
    end = run.end
    measured_axes = [a for a in AXES if a in an.resolution]
    result = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "status": status,
        "reason": (end or {}).get("reason") if end else "the journal has no run_end: the run was interrupted or is still running",
        "last_completed_step": (end or {}).get("last_completed_step") if end else _last_completed(run),
        "header": hdr,
        "criterion": {
            "fraction": an.criterion.fraction, "k_sigma": an.criterion.k_sigma,
            "rule": "resolved if (d - k*sigma) >= fraction*|expected|, unresolved if (d + k*sigma) < fraction*|expected|, "
                    "else inconclusive; d = difference projected on the sign of expected",
            "sigma_method": "the station's noise model (imu.noise): sigma^2 = integral of S(f)|H(f)|^2 over the estimate's windows (engine/model/noise.py); "
                            "cross-checked by the windows (automated blocking, Flyvbjerg-Petersen 1989, Jonsson 2018, floored by an AR(1) fit), "
                            "whose sigma is used instead when it exceeds the model's by more than 1.5x (noted), or when the station has no noise model; "
                            "a linear drift of the run found from the windows' slopes is corrected for (ramp); "
                            "the scatter of first-step repeats and the null differences (consecutive windows with no move between them) test sigma by chi^2 and, where they reject it, scale it (sigma_check, sigma_source = repeats)",
            "k_widening": "k_sigma becomes the Student-t quantile of the same one-sided confidence for the blocks' degrees of freedom (Welch-Satterthwaite over the two windows), "
                          "or for the repeats' pooled degrees of freedom where they set sigma",
            "degenerate_g": an.criterion.degenerate_g,
            "min_coverage": an.criterion.min_coverage,
        },
        "samples": {"count": an.n_samples, "rate_hz": an.sample_rate, "source": an.samples_source,
                    "journal_count": (end or {}).get("samples") if end else None,
                    "not_written": int((end or {}).get("samples_not_written") or 0) if end else None,
                    "imu_counters": run.counters},
        "measurements": [measurement_record(m) for m in an.measurements],
        "groups": [_group(g) for g in an.groups],
        "resolution_g": {a: _num(an.resolution[a].upper_g) for a in measured_axes},
        "resolution": {a: _resolution(an.resolution[a]) for a in measured_axes},
        "incomplete_measurements": an.incomplete,
        "sampled_windows": [{"step": w["step"], "name": w["name"], **_window(w["stats"])} for w in an.sampled],
        "noise": {a: n.to_json() for a, n in an.noise.items()},
        "gyro": {a: g.to_json() for a, g in an.gyro.items()},
        "gyro_noise": {a: g.to_json() for a, g in an.gyro_noise.items()},
        "sigma_check": {a: _sigma_check(c) for a, c in an.sigma_checks.items()},
        "quantised": {a: {"lsb_g": _num(c.lsb_g), "levels": c.levels, "noise_g": _num(c.noise_g), "bias_g": _num(c.bias_g)}
                      for a, c in an.quant_checks.items()},
        "ramp": {a: {"windows": c.windows, "slope_g_per_s": _num(c.slope_g_per_s), "se_g_per_s": _num(c.se_g_per_s),
                     "k": _num(c.k), "detected": c.detected} for a, c in an.ramp_checks.items()},
        "faults": [{k: v for k, v in f.items() if k != "event"} for f in run.faults],
        "checks": [{k: v for k, v in c.items() if k != "event"} for c in run.checks],
        "superseded_measurements": superseded_measurements(run),
        "notes": an.notes + _counter_notes(run.counters) + [m["note"] for m in superseded_measurements(run)],
    }
    # The result per axis in one line first (from the records above, as the terminal prints it); the
    # full sentence of each axis is in `resolution.<axis>.statement`, said there and not again here.
    result["spec"] = spec_records(spec_limits(run.path / "procedure.yaml", measured_axes), result["resolution"])
    noise = [noise_statement(an.noise[a]) for a in AXES if a in an.noise]
    noise += [gyro_noise_statement(an.gyro_noise[a]) for a in AXES if a in an.gyro_noise]
    said = spec_line(result["spec"], result["resolution"])
    # What the run measured first: the spec's verdict and the resolution per axis, or, where no step
    # was measured, the calibration's and the noise hold's own figures; a partial run says so first.
    figures = ([said] if said else []) + axis_lines(result) + (list(lead) + noise if not an.measurements else [])
    rest = summary_lines(status, run, an, bool(lead or noise))
    rest += [ln for ln in list(lead) + noise if ln not in figures]
    result["summary"] = figures + rest if status == "completed" else rest[:1] + figures + rest[1:]
    return result
    return result


def superseded_measurements(run: Run) -> list[dict]:
    """The measurements discarded with a step a resume ran again (their numbers are skipped): id,
    step and the sentence that says so, for the terminal and both reports."""
    ids = {int(i) for st in run.starts for i in (st.get("superseded_measurements") or [])}
    out = []
    for ev in run.measurements:
        if ev.get("id") is not None and int(ev["id"]) in ids:
            i, step = int(ev["id"]), ev.get("step")
            out.append({"id": i, "step": step,
                        "note": f"measurement #{i} (step {step}) was discarded with its step, which the interruption "
                                f"cut short; the resume ran step {step} again, so #{i} is not among the measurements"})
    return out


def _counter_notes(counters: dict | None) -> list[str]:
    if not counters:
        return []
    lost = {k: v for k, v in counters.items() if isinstance(v, (int, float)) and v}
    if not lost:
        return []
    return ["The IMU link lost data during the run: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in lost.items())
            + " (cumulative counters from the journal); windows with missing samples say so."]


def _last_completed(run: Run):
    done = [s["step"] for s in run.steps if s.get("completed")]
    return done[-1] if done else None


def _group(g) -> dict:
    return {
        "step": g.step, "line": g.line, "label": g.label, "pose_deg": g.pose_deg, "move_deg": g.move_deg,
        "axes": g.axes, "measurements": g.measurement_ids,
        "per_axis": {a: {"n": ga.n, "expected_g": _num(ga.expected_g), "mean_difference_g": _num(ga.mean_difference_g),
                         "spread_g": _num(ga.spread_g), "sigma_mean_g": _num(ga.sigma_mean_g),
                         "mean_ratio": _num(ga.mean_ratio), "min_ratio": _num(ga.min_ratio),
                         "max_ratio": _num(ga.max_ratio), "verdict": ga.verdict,
                         **({"pooled": {"sigma_g": _num(ga.pooled_sigma_g), "dof": ga.pooled_dof, "note": ga.note}}
                            if ga.pooled_dof is not None else {})}
                     for a, ga in g.per_axis.items() if a in g.axes},
    }


def _resolution(r) -> dict:
    return {"lower_g": _num(r.lower_g), "upper_g": _num(r.upper_g), "resolved_g": r.resolved_g,
            "unresolved_g": r.unresolved_g, "inconclusive_g": r.inconclusive_g, "mixed_g": r.mixed_g, "untestable_g": r.untestable_g,
            "quantised_g": r.quantised_g, "lsb_g": _num(r.lsb_g), "pooled_g": r.pooled_g, "monotone": r.monotone,
            "configured_g": r.true_g, "brackets_configured": r.brackets_true, "statement": r.statement}


def summary_lines(status: str, run: Run, an: Analysis, figures: bool = False) -> list[str]:
    """The summary after the figures. `figures`: the run has a calibration's or a noise hold's, which
    are its result where it measured no step (no "0 measurements" for it)."""
    out = []
    if status == "completed":
        if an.measurements:
            out.append(f"The run completed: {len(an.measurements)} measurement(s) analysed.")
        elif figures:
            out.append("The run completed; it has no measure step, so its result is the figures above.")
        else:
            out.append("The run completed: 0 measurement(s) analysed. The procedure has no measure step, "
                       "so no resolution is given.")
    else:
        why = (run.end or {}).get("reason") or (run.faults[-1].get("reason") if run.faults else None)
        last = (run.end or {}).get("last_completed_step") if run.end else _last_completed(run)
        out.append(f"The run did NOT complete (status: {status}" + (f"; {why}" if why else "") + "). "
                   f"The figures below cover the {len(an.measurements)} measurement(s) completed before it"
                   + (f" (last completed step: {last})." if last is not None else "."))
        if an.incomplete:
            out.append(f"{len({(w['step'], w['measurement'], w['repeat']) for w in an.incomplete})} measurement(s) "
                       "were cut off and are not evaluated.")
    lost = int((run.end or {}).get("samples_not_written") or 0)
    if lost:  # the figures are of what is on disk: say the record is short of what was received
        out.append(f"The run's record is NOT complete: {lost} sample(s) received were NOT written "
                   "(the sample file refused them; see Faults).")
    out += check_lines(run.checks)
    out += design_lines(an)
    nres = sum(1 for m in an.measurements for a in m.planned.axes if m.results[a].verdict == "resolved")
    ntot = sum(1 for m in an.measurements for a in m.planned.axes)
    if ntot:
        # "0 of 3 met" alone reads as three failures: say how many could not test the criterion (the
        # per-axis lines above the count say why, so it is not said twice)
        untestable = sum(1 for m in an.measurements for a in m.planned.axes
                         if m.results[a].verdict in ("degenerate", "below-noise", "no-data"))
        out.append(f"{nres} of {ntot} measured axis readings met the {an.criterion.fraction * 100:g} % criterion at the "
                   f"{an.criterion.k_sigma:g}σ confidence bound"
                   + (f"; {'all' if untestable == ntot else untestable} of them could not test it." if untestable else "."))
    return out


def design_lines(an: Analysis) -> list[str]:
    """What the estimates are and what the dead band's history made of them (from the measurements)."""
    out = []
    back = [m for m in an.measurements if m.planned.design == "before-after-back"]
    if back:
        out.append(f"{_plural(len(back), 'measurement')} used the before-after-back design: the difference is "
                   f"{WITH_BACK}, the reference interpolated to the after window, which cancels "
                   "a linear drift; σ is that of the three windows' estimate.")
    odd = [(m, a, m.planned.history[a]) for m in an.measurements for a in m.planned.axes
           if m.planned.history.get(a) in ("continuation", "reversal")]
    if odd:
        kinds = sorted({k for _, _, k in odd})
        out.append(f"{_plural(len(odd), 'measured axis reading')} followed {' or '.join('a ' + k for k in kinds)} of "
                   "the last motion on the dead band (see the notes): "
                   + ("they do not test the resolution they name." if len(odd) > 1 else
                      "it does not test the resolution it names."))
    return out


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def check_lines(checks: list[dict]) -> list[str]:
    """The procedure's `expect` and `assert` outcomes as sentences for the summary: a customer reads
    "1 of 2 expectations failed: line 11, y should be positive" there, not in a table further down.
    A check evaluated several times (in a loop or repeat) counts each time; a failure is named once
    per line with how often it failed."""
    out = []
    for hard, word in ((False, "expectation"), (True, "assertion")):
        evs = [c for c in checks if bool(c.get("hard")) is hard]
        if not evs:
            continue
        failed = [c for c in evs if not c.get("passed")]
        if not failed:
            out.append(f"All {_plural(len(evs), word)} held." if len(evs) > 1 else f"The {word} held.")
            continue
        seen: dict[tuple, int] = {}
        for c in failed:
            what = str(c.get("message") or "").strip() or f"{c.get('text') or '?'} was false"
            seen[(c.get("line"), what)] = seen.get((c.get("line"), what), 0) + 1
        named = "; ".join(f"line {line}, {what}" + (f" ({n} times)" if n > 1 else "")
                          for (line, what), n in seen.items())
        s = (f"The {word} failed: {named}." if len(evs) == 1
             else f"{len(failed)} of {_plural(len(evs), word)} failed: {named}.")
        if hard:
            s += " The failed assertion stopped the run."
        out.append(s)
    return out


__all__ = ["build_result", "check_lines", "header", "operator_name", "fmt_g", "SCHEMA", "SCHEMA_VERSION"]
