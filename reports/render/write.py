"""`write_all(run_dir, operator=None) -> dict`: what the runtime calls at the end of every run (any
status) and what `tiltlab report` calls: it reads the run folder (docs/run-folder.md), analyses it and
writes result.json, report.md and report.html, and returns the result dict (docs/results.md).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from tiltlab.engine.base import strict_json
from tiltlab.reports.analysis.calibration import (
    calibration_result,
    parameter_lines,
    summary_sentence,
    write_files,
)
from tiltlab.reports.analysis.result import build_result
from tiltlab.reports.analysis.run import analyse_run, run_is_simulated
from tiltlab.reports.analysis.units import analyse_units, duts
from tiltlab.reports.render import html, markdown


def build(run_dir, operator: str | None = None, *, criterion=None):
    """(result dict, Run, Samples, Analysis, station) without writing anything."""
    run, samples, an, station = analyse_run(run_dir, criterion=criterion)
    calibration = calibration_result(run, samples, station)  # a `calibrate:` run's fit (docs/calibration.md)
    figures = parameter_lines(calibration) + [summary_sentence(calibration)] if calibration is not None else []
    result = build_result(run, an, operator, lead=figures)
    if calibration is not None:
        result["calibration"] = calibration
    if station is not None and station.multi_unit:
        # several units on the table: each unit's own record (the top level is the first unit's)
        # (each unit's `calibrate:` fit too, the first's being the run's own)
        units = analyse_units(run, station, run_is_simulated(run, station), criterion, calibration)
        result["duts"] = duts(units, operator)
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
    result = strict_json.finite(result)  # NaN and infinities → null: result.json is strict JSON
    path = Path(run_dir)
    # the figures first: the figure pool draws them while result.json, report.md and the run's
    # summary are written (reports/render/figure_pool.py)
    pending = html.figures(result, run, samples, an, station) if plots and "html" in formats else None
    try:
        return _write(path, result, run, samples, an, station, formats, plots, on_result, pending)
    finally:
        if pending is not None:
            pending.close()  # the pool's workers ended, also when the report failed early


def _write(path, result, run, samples, an, station, formats, plots, on_result, pending) -> dict:
    if "json" in formats:
        _atomic_write(path / "result.json", json.dumps(result, indent=2, allow_nan=False) + "\n")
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
