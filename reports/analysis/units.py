"""Each unit of a run on a station with several units (`imus:`): its own analysis, and result.json's
`duts.<name>` (docs/results.md).

A unit is analysed as a single-unit run through its view of the station (engine/model/station.py):
its samples (the folder's samples.rec for the first unit, `units/<name>/samples.rec` for the others,
docs/run-folder.md), the same windows (one table move served every unit), and each measurement's
increment as that unit saw it (the `measurement` event's `units.<name>.expected_g`: its mounting and
output convention). A measurement made after the unit's record ended (`lost`) is not the unit's.
A `calibrate:` is fitted per unit from its own samples at the same positions, each position's input a
the journalled pose read through the unit's view (the journal's `input_g` is the first unit's).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from tiltlab.engine.model.gimbal import AXES, FRAMES, reading
from tiltlab.engine.record.run_folder import UNITS_DIR
from tiltlab.reports.analysis.calibration import calibration_result, parameter_lines, summary_sentence
from tiltlab.reports.analysis.measurements import Criterion, analyse
from tiltlab.reports.analysis.result import build_result
from tiltlab.reports.analysis.samples import load_samples

# result.json's keys that a unit's own record repeats (the rest is the run's: header, faults, checks)
DUT_KEYS = ("samples", "measurements", "groups", "resolution_g", "resolution", "incomplete_measurements",
            "sampled_windows", "noise", "sigma_check", "quantised", "ramp", "spec", "summary", "notes")


@dataclasses.dataclass
class UnitAnalysis:
    name: str
    view: object  # the unit's view of the station
    run: object  # the Run with this unit's increments
    samples: object
    analysis: object
    calibration: dict | None  # the unit's fit of a `calibrate:` (result.json `calibration`), None without one


def unit_run(run, name: str):
    """`run` with each measurement's increment that of unit `name`, its lost measurements left out."""
    ms = []
    for ev in run.measurements:
        own = (ev.get("units") or {}).get(name)
        if own is None or own.get("lost"):
            continue
        ms.append({**ev, "expected_g": dict(own["expected_g"])})
    return dataclasses.replace(run, measurements=ms)


def unit_calibration_run(run, view):
    """`run` with each `calibration_position`'s input a that of `view`'s unit: the journalled pose read
    through the unit's mounting and output convention. Its `missing` (the first unit's count of samples
    missing from the window) is not this unit's, and is dropped."""
    events = []
    for ev in run.events:
        if ev.get("event") == "calibration_position" and ev.get("pose_deg"):
            pose = [math.radians(float(ev["pose_deg"][f])) for f in FRAMES]
            a = reading(view.geometry, pose)
            ev = {**ev, "input_g": {ax: float(a[i]) for i, ax in enumerate(AXES)}, "missing": None}
        events.append(ev)
    return dataclasses.replace(run, events=events)


def unit_samples_dir(run_path: Path, station, name: str) -> Path:
    return run_path if name == station.units[0].unit_name else run_path / UNITS_DIR / name


def analyse_units(run, station, simulated: bool | None, criterion=None, first_calibration=None) -> list[UnitAnalysis]:
    """Every unit's analysis; `first_calibration` the run's own fit (the first unit's, not fitted twice)."""
    out = []
    for k, view in enumerate(station.units):
        r = unit_run(run, view.unit_name)
        samples = load_samples(unit_samples_dir(run.path, station, view.unit_name))
        true_res = view.imu_resolution if simulated and view.imu_resolution > 0 else None
        an = analyse(r, samples, criterion=criterion or Criterion(), station_rate=view.imu_rate,
                     true_resolution_g=true_res, noise_models=view.noise_models, geometry=view.geometry)
        cal = first_calibration if k == 0 else calibration_result(unit_calibration_run(run, view), samples, view)
        out.append(UnitAnalysis(view.unit_name, view, r, samples, an, cal))
    return out


def duts(units: list[UnitAnalysis], operator: str | None = None) -> dict:
    """result.json's `duts`: per unit {unit, resolution, measurements, noise, calibration, ...}."""
    out = {}
    for ua in units:
        c = ua.calibration
        lead = parameter_lines(c) + [summary_sentence(c)] if c is not None else []
        rec = build_result(ua.run, ua.analysis, operator, lead=lead)
        out[ua.name] = {"unit": ua.view.unit, **{k: rec[k] for k in DUT_KEYS}, "calibration": c}
    return out
