"""`tiltlab check FILE [--station S] [--format text|json] [--strict] [--param NAME=VALUE …]`: the dry run.

Exit codes: 0 the procedure is fine (warnings allowed unless --strict), 1 it has errors (diagnostics
printed), 2 usage error (click). Diagnostics go to stderr in compiler style; the measurement table
(text) or the JSON object (docs/checking.md) goes to stdout.
"""

from __future__ import annotations

import math
import sys

import click

from tiltlab.engine.base import gcpause
from tiltlab.engine.cli.main import print_diagnostics
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.limits import duration_text


def _json(obj, **options) -> str:
    # start-up: the json package only for --format json (a text check never loads it)
    from tiltlab.engine.base import strict_json

    return strict_json.dumps(obj, **options)


@click.command(name="check")
@click.argument("file", type=click.Path(dir_okay=False, path_type=str))
@click.option("--station", "station_path", metavar="FILE", default=None,
              help="Station file to check against (default: the procedure's `station:`).")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@click.option("--strict", is_flag=True, help="Treat warnings as errors.")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="Replace a procedure parameter, the value as in params: (e.g. 'step=40 arcsec'); repeatable.")
@click.option("--floor", "floor_fraction", type=float, default=0.01, show_default=True,
              help="Degenerate floor as a fraction of the bound.")
@click.option("--k-sigma", type=float, default=3.0, show_default=True,
              help="Noise sufficiency: warn when k·σ is not below half the increment (the reports' below-noise rule).")
@click.option("--noise-age", "noise_age_days", type=float, default=None, metavar="DAYS",
              help="W462: a noise model older than this many days cannot vouch for the station's drift (default: no limit).")
def command(file, station_path, fmt, strict, params, floor_fraction, k_sigma, noise_age_days):
    """Validate a procedure without hardware: syntax, units, station limits, and the exact
    increment of every measurement on the station's geometry."""
    if not (0 < floor_fraction < 1) or not (k_sigma > 0) or not math.isfinite(k_sigma):
        raise click.UsageError("--floor must be in (0, 1) and --k-sigma positive")
    if noise_age_days is not None and (not (noise_age_days >= 0) or not math.isfinite(noise_age_days)):
        raise click.UsageError("--noise-age must be a number of days, 0 or more")
    try:
        from tiltlab.engine.lang.param_override import split

        result = run_check(file, station_path, strict=strict, floor_fraction=floor_fraction, k_sigma=k_sigma,
                           params=split(params), noise_max_age_days=noise_age_days)
    except DiagnosticError as e:
        if fmt == "json":
            print(_json({"ok": False, "diagnostics": [d.to_json() for d in e.diagnostics],
                                 "measurements": [], "duration_s": 0.0}, indent=2))
        print_diagnostics(e.diagnostics)
        if fmt == "text":
            n = sum(d.severity == "error" for d in e.diagnostics)
            print(f"check FAILED: {n} error{'s' if n != 1 else ''}", file=sys.stderr)
        sys.exit(1)
    if fmt == "json":
        print(_json(result.to_json(), indent=2, ensure_ascii=False))  # strict: no Infinity
        print_diagnostics(result.diagnostics)
    else:
        print(render_text(result))
        print_diagnostics(result.diagnostics)
        print(summary_line(result), file=sys.stderr)
    sys.exit(0 if result.ok else 1)


def run_check(file: str, station_path: str | None = None, **kw):
    """load → `--param` → resolve the station → check; DiagnosticError for a file that cannot be checked at all."""
    # start-up: the parser (lark) and the checker (numpy) load for a check, not for --help or a usage error
    with gcpause.loading():  # engine/base/gcpause.py
        # numpy first, here: loaded at the bottom of the checker's chain of packages, its hundreds of
        # nested imports crossed an edge of CPython 3.11's 16 kB frame-stack chunks ~470 times, each
        # crossing an mmap and a munmap (engine/cli/run.py, docs/performance.md)
        import numpy  # noqa: F401

        from tiltlab.engine.app.check import check_file

    return check_file(file, station_path, **kw)


STATUS_MARK = {"ok": "ok", "degenerate": "DEGENERATE", "exceeds": "EXCEEDS"}


def render_text(result) -> str:
    """One table per measurement: where, pose, move, the exact increment per axis and its status."""
    lines = [f"{result.procedure} ({result.file}) on station {result.station} ({result.station_file})"]
    lines += [p.text() for p in getattr(result, "pose_targets", ())]  # the angles the run will use
    plans = getattr(result, "calibrations", [])
    if not result.measurements and not plans:
        lines.append("  no measurements")
    if result.units:  # several units on the table (`imus:`): each unit's increments under its name
        for name, unit in result.units.items():
            lines += ["", f"unit {name} ({unit.unit_serial})"]
            lines += _indented(_measurement_lines(unit.measurements))
    else:
        lines += _measurement_lines(result.measurements)
    if plans:
        # start-up: the calibration's fit (numpy) only for a procedure that calibrates (test_import_floor.py)
        from tiltlab.engine.core.check.calibrate_check import render_plans

        if result.units:  # each unit's design: the same poses through its own mounting and noise
            for k, (name, unit) in enumerate(result.units.items()):
                at = ", at the first unit's poses (the labels are its directions)" if k else ""
                lines += ["", f"calibrations of unit {name} ({unit.unit_serial}){at}"]
                lines += _indented(render_plans(unit.calibrations))
        else:
            lines.extend(render_plans(plans))
    lines.append("")
    seconds = f"{result.duration_s:.1f}" if result.duration_s < 1e9 else f"{result.duration_s:.3g}"
    lines.append(f"estimated duration {_hms(result.duration_s)} ({seconds} s), "
                 f"{len(result.measurements)} measurement{'s' if len(result.measurements) != 1 else ''}")
    if any(m.sequential for m in result.measurements):
        lines.append(f"  the longest; expected {result.expected_duration_s:.1f} s with the sequential tests "
                     "(stop_when_decided)")
    if result.measurements:
        lines.append(result.in_run_sigma.text())
    return "\n".join(lines)


def _indented(lines: list[str]) -> list[str]:
    """A unit's block under its heading: two spaces before each line, none on an empty one."""
    return [f"  {line}" if line else line for line in lines]


def _measurement_lines(measurements) -> list[str]:
    """One table per measurement: where, pose, move, the exact increment per axis and its status."""
    lines = []
    for m in measurements:
        p = m.planned
        rep = f" repeat {p.repeat}/{m.repeats}" if m.repeats > 1 else ""
        label = f" [{p.label}]" if p.label else ""
        lines.append("")
        loop = ("  (" + ", ".join(f"{k} {v}" if k == "repeat" else f"{k} = {v}" for k, v in m.loop) + ")"
                if m.loop else "")
        lines.append(f"step {p.step}{rep}{label}  line {p.line}: {m.text}{loop}")
        lines.append("  pose  " + "  ".join(f"{f} {v:.6f}°" for f, v in p.pose_deg.items()))
        lines.append("  move  " + "  ".join(f"{f} {p.move_deg[f] * 3600:+.4g}″" for f in m.moved))
        lines.append(f"  bound {m.bound_g:.3g} g   floor {m.floor_g:.3g} g   σ(diff) {m.sigma_g:.3g} g"
                     f"   dwell {m.dwell_s:g} s")
        lines.append(dead_band_line(m))
        lines.append("  axis  exact increment   linearised        status")
        for a in ("x", "y", "z"):
            status = STATUS_MARK[m.status[a]] if a in m.status else "(not measured)"
            lines.append(f"  {a:<4}  {p.expected_g[a]:+.6e} g   {m.linear_g[a]:+.6e} g   {status}")
        if getattr(m, "expected_sigma_g", None):  # the table's declared errors (table_budget_check.py)
            lines.append("  budget u(e) " + "   ".join(f"{a} {u:.3g} g ({m.budget_dominant.get(a) or '—'})"
                                                   for a, u in m.expected_sigma_g.items()))
    return lines


def summary_line(result) -> str:
    e, w = len(result.errors), len(result.warnings)
    verdict = "ok" if result.ok else "FAILED"
    return f"check {verdict}: {e} error{'s' if e != 1 else ''}, {w} warning{'s' if w != 1 else ''}"


def dead_band_line(m) -> str:
    """The design and the dead band's history of one repeat (engine/model/deadband.py), for the table."""
    p = m.planned
    hist = "  ".join(f"{a} {k}" for a, k in p.history.items())
    approach = ("   approach " + ", ".join(f"{f} {v:.3g}°" for f, v in p.approach_deg.items())
                if p.approach_deg else "")
    return f"  design {p.design}   dead time {m.dead_s:.3g} s   dead band {hist}{approach}"


def _hms(t: float) -> str:
    if not t < 1e9:  # ~32 years, or not finite: h:mm:ss means nothing there (and E411 says so)
        return duration_text(t)
    t = int(round(t))
    return f"{t // 3600:d}:{t % 3600 // 60:02d}:{t % 60:02d}"
