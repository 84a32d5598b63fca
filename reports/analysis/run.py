"""A run folder read and analysed: the Run, its Samples, its Analysis and its station copy."""

from __future__ import annotations

from pathlib import Path

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.record.run_folder import load_run_station
from tiltlab.reports.analysis.gyro import analyse_gyro
from tiltlab.reports.analysis.journal import read_run
from tiltlab.reports.analysis.measurements import Criterion, analyse
from tiltlab.reports.analysis.samples import load_samples


def analyse_run(run_dir, *, criterion=None, cache: bool = True):
    """(Run, Samples, Analysis, station-or-None) of a run folder."""
    run = read_run(run_dir)
    samples = load_samples(run.path, cache=cache)
    station = run_station_or_none(run.path)
    rate = station.imu_rate if station is not None else None
    true_res = None
    if station is not None and run_is_simulated(run, station) and station.imu_resolution > 0:
        true_res = station.imu_resolution
    an = analyse(run, samples, criterion=criterion or Criterion(), station_rate=rate, true_resolution_g=true_res,
                 noise_models=station.noise_models if station is not None else None,
                 geometry=station.geometry if station is not None else None)
    an.gyro = analyse_gyro(run, samples, station)  # needs the station's chain and latitude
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


def run_station_or_none(run_path: Path):
    """The run's own copy of its station (engine/record/run_folder.load_run_station, as resume loads
    it), or None when it is missing or no longer loads: the reports are made without it."""
    try:
        return load_run_station(run_path)
    except (DiagnosticError, OSError, ValueError):
        return None
