"""The positions a `calibrate:` statement visits on a station, for the checker and the runtime alike.

`plan(stmt, station, start, angle)` expands the scheme (engine/model/orientation_schemes.py) on the station's chain,
mounting and travel from the commanded pose `start`; `angle(expr)` evaluates a frame angle the way
the caller evaluates expressions (the checker symbolically, the runtime on its parameters). Both
call the same function, so the run visits exactly the poses the check judged.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.lang import ir
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError
from tiltlab.engine.model.calibration_fit import mean_sigma
from tiltlab.engine.model.gimbal import AXES, FRAMES
from tiltlab.engine.model.orientation_schemes import (
    Position,
    direction_label,
    dividing,
    pose_label,
    solve_up,
    tumble_directions,
)

MAX_POSITIONS = 1000


def _unreachable(loc, what: str, station) -> DiagnosticError:
    return DiagnosticError(Diagnostic.at(loc, "error", "E471", f"calibrate: {what} cannot be reached on station "
                                         f"{station.name}", "check the frames' travel and the IMU mounting "
                                         f"({station.file}); or give the position as frame angles"))


def plan(stmt: ir.Calibrate, station, start, angle) -> list[Position]:
    # The positions are the nominal directions of the ideal chain: the table's declared errors
    # (table.errors) move each by arcseconds, which the input the fit takes at the pose holds
    # (engine/core/run/calibrate_run.py reads it through the chain with the errors).
    geom = getattr(station, "ideal_geometry", station.geometry)
    travels = tuple(g.travel for g in station.gimbals)
    start = np.asarray(start, dtype=float)
    out: list[Position] = []
    if stmt.scheme == "dividing":
        if stmt.count > MAX_POSITIONS:
            raise DiagnosticError(Diagnostic.at(stmt.scheme_loc or stmt.loc, "error", "E130",
                                                f"calibrate: {stmt.count} positions; the limit is {MAX_POSITIONS}"))
        k = FRAMES.index(stmt.frame)
        out = dividing(k, stmt.count, start)
        t = travels[k]
        if t is not None:
            for p in out:
                if not t[0] - 1e-12 <= p.pose[k] <= t[1] + 1e-12:
                    raise DiagnosticError(Diagnostic.at(
                        stmt.scheme_loc or stmt.loc, "error", "E401",
                        f"calibrate: {stmt.frame} would go to {math.degrees(p.pose[k]):.6g} deg, beyond its travel "
                        f"[{math.degrees(t[0]):g}, {math.degrees(t[1]):g}] deg",
                        "a dividing head turns its frame a full turn; use a continuous frame"))
        return out
    prev = start
    if stmt.scheme == "tumble":
        for d in tumble_directions(stmt.count):
            pose = solve_up(geom, d, travels, prev)
            if pose is None:
                raise _unreachable(stmt.scheme_loc or stmt.loc, f"position {direction_label(d)!r} of tumble {stmt.count}",
                                   station)
            out.append(Position(direction_label(d), pose, d))
            prev = pose
        return out
    for o in stmt.positions:
        if o.up is not None:
            pose = solve_up(geom, o.up, travels, prev)
            if pose is None:
                raise _unreachable(o.loc, f"{o.text!r}", station)
            out.append(Position(o.text, pose, np.asarray(o.up, dtype=float)))
        else:
            pose = np.zeros(3)
            for t in o.targets:
                k = FRAMES.index(t.frame)
                pose[k] = angle(t.value)
                tr = travels[k]
                if tr is not None and not tr[0] - 1e-12 <= pose[k] <= tr[1] + 1e-12:
                    raise DiagnosticError(Diagnostic.at(
                        t.loc, "error", "E401", f"calibrate: {t.frame} would go to {math.degrees(pose[k]):.6g} deg, "
                        f"beyond its travel [{math.degrees(tr[0]):g}, {math.degrees(tr[1]):g}] deg",
                        f"station {station.name} ({station.file})"))
            out.append(Position(o.text or pose_label(pose), pose))
        prev = out[-1].pose
    return out


def samples_per_window(dwell: float, rate: float) -> int:
    """Samples of a dwell on the simulator's aligned grid (docs/run-folder.md: floor(D·R) + 1)."""
    return int(math.floor(dwell * rate + 1e-9)) + 1


def axis_densities(station) -> np.ndarray:
    """Each axis's white-noise density (g/√Hz), from the station's noise model of the axis
    (`Station.noise_models`: `imu.noise.density`, or the fit its `from:` names)."""
    return np.array([float(station.noise_models[a].density) for a in AXES])


def predicted_sigma(station, dwell: float) -> np.ndarray:
    """σ (3,) of one position's mean per axis from the station's noise model (0 where it gives none)."""
    n = samples_per_window(dwell, station.imu_rate)
    return np.array([mean_sigma(d, station.imu_rate, n) if d > 0 else 0.0 for d in axis_densities(station)])
