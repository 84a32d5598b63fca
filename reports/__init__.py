"""tiltlab.reports: analysis of run folders and the report writers.

`write_all(run_dir, operator=None) -> dict` is what the runtime calls at the end of every run (any
status) and what `tiltlab report` calls: it reads the run folder (docs/run-folder.md), analyses it and
writes result.json, report.md and report.html, and returns the result dict (docs/results.md).
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def analyse_run(run_dir, *, criterion=None, cache: bool = True):
    """(Run, Samples, Analysis, station-or-None) of a run folder."""
    from .analysis import Criterion, analyse
    from .journal import read_run
    from .samples import load_samples

    run = read_run(run_dir)
    samples = load_samples(run.path, cache=cache)
    station = load_run_station(run.path)
    rate = station.imu_rate if station is not None else None
    true_res = None
    if station is not None and run_is_simulated(run, station) and station.imu_resolution > 0:
        true_res = station.imu_resolution
    an = analyse(run, samples, criterion=criterion or Criterion(), station_rate=rate, true_resolution_g=true_res,
                 noise_models=station.noise_models if station is not None else None)
    return run, samples, an, station


def run_is_simulated(run, station) -> bool | None:
    """Whether the run ran on simulators: the journal's driver names first (`tiltlab test` simulates a
    hardware station), else the station copy's drivers."""
    drivers = run.start.get("drivers")
    if isinstance(drivers, dict) and drivers:
        names = [str(d.get("name", "")) if isinstance(d, dict) else str(d) for d in drivers.values()]
        if all(names):
            return all(n.lower().startswith("sim") for n in names)
    return station.simulated if station is not None else None


def load_run_station(run_path: Path):
    """The run's own copy of its station (as resume loads it: runfolder.load_run_station), or None
    when it is missing or no longer loads."""
    from tiltlab.engine.diagnostics import DiagnosticError
    from tiltlab.engine.runfolder import load_run_station as load, run_copies

    try:
        return load(run_path)
    except DiagnosticError as e:
        # a folder from before the copies: its `imu.noise.from:` is named relative to the original station
        if any(d.code == "E210" for d in e.diagnostics) and "noise_from" not in run_copies(run_path):
            return _station_beside_original(run_path)
        return None
    except (OSError, ValueError):
        return None


def _station_beside_original(run_path: Path):
    """The run's station copy parsed as if it stood where the run found it (the journal's
    `station_file`), so that a relative `imu.noise.from` resolves; None when that fails too."""
    import json

    from tiltlab.engine.diagnostics import DiagnosticError
    from tiltlab.engine.srcyaml import read_source
    from tiltlab.engine.station import parse_station

    try:
        text = read_source(Path(run_path) / "station.yaml")
        with open(Path(run_path) / "journal.jsonl", encoding="utf-8") as f:
            start = json.loads(f.readline())
        original = start.get("station_file")
        return parse_station(text, str(original)) if original else None
    except (OSError, ValueError, DiagnosticError, AttributeError):
        return None


def build(run_dir, operator: str | None = None, *, criterion=None):
    """(result dict, Run, Samples, Analysis, station) without writing anything."""
    from .result import build_result

    run, samples, an, station = analyse_run(run_dir, criterion=criterion)
    result = build_result(run, an, operator)
    from .calibration import calibration_result, summary_sentence  # a `calibrate:` run's fit (docs/calibration.md)

    calibration = calibration_result(run, samples, station)
    if calibration is not None:
        result["calibration"] = calibration
        result["summary"].append(summary_sentence(calibration))
    return result, run, samples, an, station


def _atomic_write(path: Path, data: str | bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    mode = "wb" if isinstance(data, bytes) else "w"
    try:
        with open(tmp, mode, **({} if isinstance(data, bytes) else {"encoding": "utf-8"})) as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        # a full disk: no half-written NAME.tmp left beside the report it failed to replace
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def _clean(o):
    """NaN and infinities → null, recursively: result.json is strict JSON for any reader."""
    import math

    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def write_all(run_dir, operator: str | None = None, *, formats=("json", "md", "html"), plots: bool | None = None,
              on_result=None) -> dict:
    """Write result.json, report.md and report.html of a run folder; return the result dict.

    `plots=None` draws the figures unless the environment sets TILTLAB_REPORT_PLOTS=0 (figures are
    most of the time a report takes; test suites that run many procedures may skip them).
    In that order: result.json and report.md (fast), then `on_result(result)` (`tiltlab run` prints
    its summary there, before the figures), then report.html with its figures; each file atomically.
    """
    if plots is None:
        plots = os.environ.get("TILTLAB_REPORT_PLOTS", "1").strip().lower() not in ("0", "no", "false", "off")

    result, run, samples, an, station = build(run_dir, operator)
    result = _clean(result)
    path = Path(run_dir)
    from . import html

    # the figures first: a forked child draws its share while result.json, report.md and the run's
    # summary are written (reports/figure_jobs.py)
    pending = html.figures(result, run, samples, an, station) if plots and "html" in formats else None
    try:
        return _write(path, result, run, samples, an, station, formats, plots, on_result, pending)
    finally:
        if pending is not None:
            pending.close()  # a report that failed early still waits for the child it started


def _write(path, result, run, samples, an, station, formats, plots, on_result, pending) -> dict:
    from . import html, markdown

    if "json" in formats:
        _atomic_write(path / "result.json", json.dumps(result, indent=2, allow_nan=False) + "\n")
        from .calibration import write_files

        write_files(path, result, _atomic_write)  # calibration.json, calibration-imucal.json
    if "md" in formats:
        _atomic_write(path / "report.md", markdown.render(result))
    failed = None
    if on_result is not None:
        try:
            on_result(result)
        except BaseException as e:  # noqa: BLE001 — (a reader that left the pipe) report.html is still written
            failed = e
    if "html" in formats:
        figs = pending.finish() if pending is not None else None
        _atomic_write(path / "report.html", html.render(result, run, samples, an, station, plots=plots, figs=figs))
    if failed is not None:
        raise failed
    return result


__all__ = ["write_all", "build", "analyse_run"]
