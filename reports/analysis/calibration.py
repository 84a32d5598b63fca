"""The calibration of a run: result.json's `calibration` and its summary sentence, calibration.json and
the imucal export (docs/calibration.md, docs/results.md); the reports' section is
reports/render/calibration_section.py.

The runtime journals one `calibration_position` event per position (pose, the model's input a, the
window); everything else is recomputed here from samples.rec: each position's mean, its σ from the
station's noise model (or, when the station gives none, from the window's scatter), the fit
(engine/model/calibration_fit.py), χ² and the residuals.
"""

from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from tiltlab.engine.lang import units as u
from tiltlab.engine.model import calibration_fit as cal
from tiltlab.engine.model.calibration_fit import parameters
from tiltlab.engine.model.calibration_positions import axis_densities
from tiltlab.engine.model.calibration_table import TABLE_GROUPS, fit_with_table
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.record.run_folder import UNITS_DIR

AXES = cal.AXES
FILE = "calibration.json"
IMUCAL_FILE = "calibration-imucal.json"
FILE_SCHEMA = "tiltlab-calibration"
FILE_VERSION = 1
IMUCAL_FORMAT_VERSION = "2.0.0"  # imucal's CalibrationInfo JSON (`_format_version`)


def _groups(run) -> list[tuple[dict, list[dict]]]:
    """(calibration_start, its positions) in journal order; a resumed run that re-ran the step has two."""
    out: list[tuple[dict, list[dict]]] = []
    for e in run.events:
        kind = e.get("event")
        if kind == "calibration_start":
            out.append((e, []))
        elif kind == "calibration_position" and out:
            out[-1][1].append(e)
    return out


def position_means(samples, positions: list[dict], station, rate: float | None):
    """Per position: (mean (3,), σ of the mean (3,), n). σ from the noise model when the station has one."""
    density = axis_densities(station) if station is not None else np.zeros(3)
    r = station.imu_rate if station is not None else (rate or 0.0)
    means, sigmas, counts = [], [], []
    for p in positions:
        t0, t1 = (float(v) for v in p["window"])
        sl = samples.window(t0, t1)
        acc = np.asarray(samples.accel[sl], dtype=float)
        n = acc.shape[0]
        counts.append(n)
        if n == 0:
            means.append(np.full(3, np.nan))
            sigmas.append(np.full(3, np.nan))
            continue
        means.append(acc.mean(axis=0))
        scatter = acc.std(axis=0, ddof=1) / math.sqrt(n) if n > 1 else np.full(3, np.nan)
        model = np.array([cal.mean_sigma(d, r, n) if d > 0 and r > 0 else np.nan for d in density])
        sigmas.append(np.where(np.isfinite(model), model, scatter))
    return np.array(means).reshape(-1, 3), np.array(sigmas).reshape(-1, 3), counts


def calibration_result(run, samples, station) -> dict | None:
    """result.json's `calibration` (None when the run has no `calibrate:`)."""
    groups = _groups(run)
    if not groups:
        return None
    start, positions = groups[-1]
    fit_groups = tuple(start.get("fit") or cal.GROUPS)

    has_model = station is not None and bool(np.all(axis_densities(station) > 0))
    model = {"equation": cal.EQUATION, "fit": list(fit_groups), "scheme": start.get("scheme"),
             "label": start.get("label"), "step": start.get("step"), "output": getattr(station, "output", None),
             "positions_planned": start.get("positions"), "dwell_s": start.get("dwell_s"),
             "sigma_source": "noise model (imu.noise.density)" if has_model else "window scatter (no noise model)",
             "sigma_scaled": False, "p_value": None, "error": None}
    out = {"model": model,
           "bias_g": {a: None for a in AXES}, "scale_factor": {a: None for a in AXES},
           "misalignment_rad": {k: None for k in cal.MISALIGNMENT_KEYS}, "k2_per_g": {a: None for a in AXES},
           "sigma": {"bias_g": {a: None for a in AXES}, "scale_factor": {a: None for a in AXES},
                     "misalignment_rad": {k: None for k in cal.MISALIGNMENT_KEYS}, "k2_per_g": {a: None for a in AXES}},
           "residual_rms_g": None, "chi2": None, "dof": None, "table": None, "positions": []}
    a = np.array([[float(p["input_g"][x]) for x in AXES] for p in positions]).reshape(-1, 3)
    y, s, counts = position_means(samples, positions, station, samples.rate())
    ok = np.all(np.isfinite(y), axis=1) & np.all(np.isfinite(s) & (s > 0), axis=1)
    residuals = np.full_like(y, np.nan)
    if len(positions) < (start.get("positions") or 0):
        model["error"] = f"{len(positions)} of {start.get('positions')} positions were measured (the run stopped)"
    empty = counts.count(0)
    if 0 < empty < len(positions):  # a unit of several whose record ended (all empty: said below)
        model["error"] = ((model["error"] + "; " if model["error"] else "")
                          + f"{empty} of {len(positions)} positions have no samples of this unit")
    with_table = any(g in TABLE_GROUPS for g in fit_groups)
    if ok.any():
        try:
            if with_table:
                if station is None:
                    raise ValueError("the table's errors are fitted on the station's chain, and the run folder "
                                     "has no station")
                # the commanded poses: the inputs then follow the table's estimate, not the declared one
                poses = np.radians([[float(p["pose_deg"][fr]) for fr in FRAMES] for p in positions]).reshape(-1, 3)
                f = fit_with_table(station.geometry, poses[ok], y[ok], s[ok], fit_groups)
            else:
                f = cal.fit(a[ok], y[ok], s[ok], fit_groups)
        except ValueError as e:
            model["error"] = (model["error"] + "; " if model["error"] else "") + f"no fit: {e}"
        else:
            out.update(f.values_json())
            out["sigma"] = f.sigma
            out["residual_rms_g"] = f.residual_rms
            out["chi2"] = f.chi2
            out["dof"] = f.dof
            model["sigma_scaled"] = f.scaled
            model["p_value"] = f.p_value
            out["table"] = f.table
            residuals[ok] = f.residuals
            if f.table is not None:  # the inputs on the table as estimated (where unmeasured: as declared)
                a[ok] = f.inputs
    elif positions:
        model["error"] = "no position has samples"
    for k, p in enumerate(positions):
        out["positions"].append({
            "index": p.get("index", k + 1), "label": p.get("label"), "pose_deg": p.get("pose_deg"),
            "input_g": p.get("input_g") if out["table"] is None else {x: _num(a[k, i]) for i, x in enumerate(AXES)},
            "window": p.get("window"), "n": counts[k], "missing": p.get("missing"),
            "mean_g": {x: _num(y[k, i]) for i, x in enumerate(AXES)},
            "sigma_g": {x: _num(s[k, i]) for i, x in enumerate(AXES)},
            "residual_g": {x: _num(residuals[k, i]) for i, x in enumerate(AXES)},
        })
    return out


def _num(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def fitted(calibration: dict | None) -> bool:
    return bool(calibration) and calibration.get("chi2") is not None


# ---------------------------------------------------------------- files

def calibration_document(result: dict, run_name: str | None = None, unit: str | None = None) -> dict:
    """calibration.json: the result's `calibration` with where it comes from (docs/run-folder.md); `unit`
    names a unit of several on the table (`duts.<unit>.calibration`, its serial in the file's `unit`)."""
    h = result.get("header", {})
    doc = {"schema": FILE_SCHEMA, "schema_version": FILE_VERSION,
           "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "procedure": h.get("procedure"), "station": h.get("station"), "run": run_name}
    if unit is None:
        return {**doc, "calibration": result["calibration"]}
    d = result["duts"][unit]
    return {**doc, "unit_name": unit, "unit": d["unit"], "calibration": d["calibration"]}


def imucal_document(calibration: dict, comment: str = "") -> dict:
    """The calibration in imucal's JSON format (CalibrationInfo 2.0.0, cal_type Turntable).

    imucal corrects with acc = R_a⁻¹·K_a⁻¹·(raw − b_a): K_a·R_a is our K1 divided by g (raw in g, out
    in m/s²), K_a the rows' norms, R_a the rows made unit; b_a = K0. K2 has no place in it and is left
    out (the comment says so); the gyroscope fields are the identity (tiltlab calibrates no gyro).
    """
    bias, k1, k2 = parameters({"calibration": calibration})
    g = u.STANDARD_GRAVITY
    norms = np.linalg.norm(k1, axis=1)
    note = ("tiltlab multi-position calibration, accelerometer only, in the station's output convention; "
            "K2 (second order) is not in this format and is left out: "
            + ", ".join(f"{a} {v:.6g} g/g^2" for a, v in zip(AXES, k2)) + "; gyroscope fields are the identity.")
    return {
        "acc_unit": "m/s^2", "gyr_unit": "deg/s", "from_acc_unit": "g", "from_gyr_unit": "deg/s",
        "comment": (comment + " " if comment else "") + note,
        "K_a": np.diag(norms / g).tolist(), "R_a": (k1 / norms[:, None]).tolist(), "b_a": bias.tolist(),
        "K_g": np.eye(3).tolist(), "R_g": np.eye(3).tolist(), "K_ga": np.zeros((3, 3)).tolist(),
        "b_g": [0.0, 0.0, 0.0], "cal_type": "Turntable", "_format_version": IMUCAL_FORMAT_VERSION,
    }


def write_files(run_dir, result: dict, write) -> None:
    """calibration.json (and its imucal twin when fitted) beside result.json; on a station with several
    units, every unit's after the first in its folder units/<name>/ (docs/run-folder.md); `write(path, text)`."""
    path = Path(run_dir)
    _write_pair(path, path.name, result, None, write)
    for k, name in enumerate(result.get("duts") or {}):
        if k:  # the first unit's fit is the run's own, beside result.json
            _write_pair(path / UNITS_DIR / name, path.name, result, name, write)


def _write_pair(folder: Path, run_name: str, result: dict, unit: str | None, write) -> None:
    c = result.get("calibration") if unit is None else result["duts"][unit].get("calibration")
    if not c:
        return
    folder.mkdir(parents=True, exist_ok=True)  # a unit's folder holds its samples.rec; made if it recorded none
    write(folder / FILE, json.dumps(calibration_document(result, run_name, unit), indent=2, allow_nan=False) + "\n")
    if fitted(c):
        h = result.get("header", {})
        serial = f", unit {unit} ({result['duts'][unit]['unit']})" if unit is not None else ""
        doc = imucal_document(c, f"procedure {h.get('procedure')}, station {h.get('station')}{serial}, run {run_name}.")
        write(folder / IMUCAL_FILE, json.dumps(doc, indent=4) + "\n")


# ---------------------------------------------------------------- the result's summary

# Each group of parameters as the reports show it: (result.json's key, name, unit, scale from SI/g).
PARAMETER_UNITS = (("bias_g", "bias K0", "µg", 1e6), ("scale_factor", "scale factor s", "ppm", 1e6),
                   ("misalignment_rad", "misalignment M", "arcsec", 180.0 / math.pi * 3600.0),
                   ("k2_per_g", "second order K2", "µg/g²", 1e6))


# The table's estimates (`calibration.table`, when `fit:` names the table's groups), as the reports show them.
TABLE_UNITS = (("tilt_rad", "table tilt", "arcsec", 180.0 / math.pi * 3600.0),
               ("non_orthogonality_rad", "table non-orthogonality", "arcsec", 180.0 / math.pi * 3600.0))


def table_groups(c: dict):
    """(key, name, unit, scale, values, sigma) of each table group the fit estimated."""
    t = c.get("table") or {}
    return [(key, name, unit, scale, t[key], t["sigma"][key]) for key, name, unit, scale in TABLE_UNITS if key in t]


def alias_sentence(c: dict) -> str | None:
    """The estimates the positions barely separate (correlation above the threshold), or None."""
    t = c.get("table") or {}
    pairs = [f"{a['first']} and {a['second']} (correlation {a['correlation']:+.4f})" for a in t.get("aliases") or []]
    if not pairs:
        return None
    return ("The positions barely separate " + "; ".join(pairs) + ": these estimates trade against each other, "
            "each σ widened by it (tiltlab check's W473 names the positions that would separate them).")


def parameter_lines(c: dict) -> list[str]:
    """The fitted parameters with their σ, one line per group, in the units and digits of the
    report's table: `Calibration bias K0 (µg): x +35.0038 ± 0.0821, y …`; [] without a fit."""
    if c.get("chi2") is None:
        return []
    out = []
    for key, name, unit, scale in PARAMETER_UNITS:
        cells = []
        for k, v in c[key].items():
            if v is None:
                continue
            s = c["sigma"][key].get(k)
            cells.append(f"{k} {v * scale:+.4f}" + (" (not fitted)" if s is None else f" ± {s * scale:.4f}"))
        if cells:
            out.append(f"Calibration {name} ({unit}): " + ", ".join(cells))
    for key, name, unit, scale, values, sigma in table_groups(c):
        cells = [f"{k} {v * scale:+.4f}" + (" (not a parameter of this chain)" if sigma.get(k) is None
                                            else f" ± {sigma[k] * scale:.4f}") for k, v in values.items()]
        out.append(f"Calibration {name} ({unit}): " + ", ".join(cells))
    alias = alias_sentence(c)
    if alias:
        out.append(alias)
    return out


def summary_sentence(c: dict) -> str:
    """The report summary's sentence on the calibration."""
    m = c["model"]
    n = len(c["positions"])
    if c.get("chi2") is None:
        return f"Calibration ({m.get('scheme')}, {n} positions): no fit: {m.get('error') or 'no data'}."
    verdict = ("the residuals exceed the noise model (p below 0.001), so every σ is widened by √(χ²/dof)"
               if m.get("sigma_scaled") else "the residuals agree with the noise model")
    partial = f" ({m['error']})" if m.get("error") else ""
    if not c["dof"]:
        return (f"Calibration ({m.get('scheme')}, {n} positions{partial}): fitted {', '.join(m.get('fit') or [])} "
                "exactly: no degrees of freedom are left to check the noise model.")
    return (f"Calibration ({m.get('scheme')}, {n} positions{partial}): fitted {', '.join(m.get('fit') or [])}; "
            f"χ²/dof = {c['chi2'] / c['dof']:.2f} on {c['dof']} degrees of freedom: {verdict}.")
