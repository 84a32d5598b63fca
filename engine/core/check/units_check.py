"""The dry run of a station with several units on its table (`imus:`, docs/stations.md).

Each unit is checked as a station of its own, its view (engine/model/station.py `Station.units`): the
same procedure, the same table and moves, the unit's own mounting, output convention, dead band and
noise model, so that every increment, status and σ is that unit's. The findings are merged: one that
every unit has (a travel limit, a duration) is told once, as on a single-unit station; one that only
some units have is told per unit, its message prefixed with the unit's name and serial. A measured
axis whose pose serves one unit but not another is W470 at the measure, naming both.
"""

from __future__ import annotations

import dataclasses

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang.diagnostics import Diagnostic
from tiltlab.engine.model import criteria


def unit_label(view) -> str:
    return f"unit {view.unit_name} ({view.unit})"


def check_units(proc, station, make_motion, station_errors=None, *, strict: bool = False,
                **kw) -> checker.CheckResult:
    """checker.check per unit of `station` (an `imus:` station); `make_motion(view)` gives each its
    own motion model (one is stateful over a check). The result is the first unit's, its diagnostics
    the merged ones and `units` every unit's own result."""
    results = {}
    for k, view in enumerate(station.units):
        # the drivers' findings cover every unit's section (drivers/factory.py): given once; a
        # `calibrate:` visits the poses of the first unit's directions, whichever unit is checked
        result = checker.check(proc, view, motion=make_motion(view),
                               station_errors=station_errors if k == 0 else None, strict=strict,
                               poses_station=station.units[0] if k else None, **kw)
        results[view.unit_name] = dataclasses.replace(result, unit_serial=view.unit)
    diagnostics = _merged(station, results) + _w470(station, results, kw.get("k_sigma", 3.0), strict)
    diagnostics.sort(key=lambda d: (d.file != proc.file, d.line, d.column))
    first = results[station.units[0].unit_name]
    return dataclasses.replace(first, diagnostics=diagnostics, units=results,
                               ok=not any(d.severity == "error" for d in diagnostics),
                               station=station.name, station_file=station.file)


def _key(d: Diagnostic):
    return (d.severity, d.code, d.file, d.line, d.column, d.message)


def _merged(station, results) -> list[Diagnostic]:
    """Every unit's diagnostics: those all units share once, the others prefixed with their unit."""
    have: dict = {}
    for view in station.units:
        for d in results[view.unit_name].diagnostics:
            have.setdefault(_key(d), (d, []))[1].append(view)
    out = []
    for d, views in have.values():
        if len(views) == len(station.units):
            out.append(d)
        else:
            out.extend(dataclasses.replace(d, message=f"{unit_label(v)}: {d.message}") for v in views)
    return out


def why_not_served(m, axis: str, k_sigma: float) -> str | None:
    """Why a measured axis of one unit's measurement gives nothing to judge (the checker's E410,
    W451, W452 in a few words), None where it serves."""
    status = m.status.get(axis)
    inc = m.planned.expected_g[axis]
    if status == "exceeds":
        return f"{inc:+.2e} g exceeds the bound {m.bound_g:.3g} g"
    if status == "degenerate":
        return f"{inc:+.2e} g is below the floor {m.floor_g:.2e} g"
    sigma = m.sigma_axes_g.get(axis, m.sigma_g)
    if sigma > 0 and not criteria.decidable(inc, sigma, k_sigma, criteria.FRACTION):
        return f"{inc:+.2e} g is too small against its noise ({k_sigma:g}σ = {k_sigma * sigma:.2e} g)"
    return None


def _w470(station, results, k_sigma: float, strict: bool) -> list[Diagnostic]:
    views = station.units
    runs = [results[v.unit_name].measurements for v in views]
    if len({len(r) for r in runs}) != 1:  # the walks differ (they do not: one procedure, one table)
        return []
    out, told = [], set()
    for ms in zip(*runs):
        m0 = ms[0]
        where = (m0.file, m0.planned.line, m0.column)
        for axis in m0.planned.axes:
            why = [why_not_served(m, axis, k_sigma) for m in ms]
            served = [v for v, w in zip(views, why) if w is None]
            if not served or len(served) == len(views) or (where, axis) in told:
                continue
            told.add((where, axis))
            lacking = "; ".join(f"{unit_label(v)}: {w}" for v, w in zip(views, why) if w is not None)
            p = m0.planned
            out.append(Diagnostic("error" if strict else "warning", "W470",
                                  f"step {p.step}: the pose serves {', '.join(unit_label(v) for v in served)} "
                                  f"on {axis} but not {lacking}" + (" [--strict]" if strict else ""),
                                  m0.file, p.line or 1, m0.column,
                                  "give that unit's axis a measure at a pose of its own, or accept that this "
                                  "measure tests only the units it serves"))
    return out
