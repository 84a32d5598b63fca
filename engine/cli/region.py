"""`tiltlab region`: the effective-angle range of a move on a station, and its inverse (--target).

    tiltlab region --station procedures/stations/paper.yaml --move "inner=2arcsec,middle=2arcsec" \
        --axis x --axis y --bound 1ug --over middle --at "middle=90deg"

prints, for each frame asked for (all three by default), the intervals of that frame's angle (the
others held at --at) where every observed axis's exact increment stays within the bound. On the
paper's chain (eq. (1)) the paper's closed form with the exact ratio bound/(g·Δθ), the same with the
rounded 0.1 the paper used, and the range the paper prints ((17) or (18)) are shown beside it.
`--target 0.5ug` instead prints the angles where the move yields that increment (for planning a
staircase). numpy and matplotlib are imported only here, and matplotlib only for --plot.
"""

from __future__ import annotations

import math
import sys

import click

from tiltlab.engine.base import strict_json as jsonout
from tiltlab.engine.cli.main import report_errors
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.signals import FRAMES as FRAME_NAMES
from tiltlab.engine.lang.units import suggest

DEGENERATE_FRACTION = 0.01  # as the checker's default floor: an increment this small exercises nothing


def parse_frame_quantities(text: str, what: str, dimension_name: str = "angle") -> dict[str, float]:
    """`inner=2arcsec, middle=2 arcsec` -> {frame: rad}. Errors are click usage errors (exit 2)."""
    out: dict[str, float] = {}
    for part in [p.strip() for p in text.split(",")]:
        if not part:
            continue
        if "=" not in part:
            raise click.BadParameter(f"{part!r}: expected FRAME=ANGLE, e.g. inner=2arcsec", param_hint=what)
        frame, value = (x.strip() for x in part.split("=", 1))
        if frame not in FRAME_NAMES:
            hint = suggest(frame, FRAME_NAMES)
            raise click.BadParameter(f"unknown frame {frame!r}; frames are outer, middle, inner"
                                     + (f" ({hint})" if hint else ""), param_hint=what)
        if frame in out:
            raise click.BadParameter(f"frame {frame!r} given twice", param_hint=what)
        try:
            out[frame] = u.parse_quantity(value, u.ANGLE, what=frame).value
        except u.UnitError as e:
            raise click.BadParameter(str(e) + (f" ({e.hint})" if e.hint else ""), param_hint=what) from None
    return out


def parse_acceleration(text: str, what: str) -> float:
    try:
        return u.in_g(u.parse_quantity(text, u.ACCELERATION, what=what))
    except u.UnitError as e:
        raise click.BadParameter(str(e) + (f" ({e.hint})" if e.hint else ""), param_hint=what) from None


def _deg(x: float) -> float:
    return math.degrees(x)


def _fmt_intervals(intervals, unit="deg") -> str:
    if intervals is None:
        return "—"
    if not intervals:
        return "none"
    parts = []
    for lo, hi in intervals:
        if unit == "deg":
            parts.append(f"[{_deg(lo):.6f}, {_deg(hi):.6f}]")
        else:
            parts.append(f"[{lo:.9f}, {hi:.9f}]")
    return " ∪ ".join(parts) + (" (across ±180°)" if unit == "deg" and any(lo > hi for lo, hi in intervals) else "")


def _pairs(intervals):
    return None if intervals is None else [[lo, hi] for lo, hi in intervals]


def _pairs_deg(intervals):
    return None if intervals is None else [[_deg(lo), _deg(hi)] for lo, hi in intervals]


def _paper_comparison(geom, station, pose, move, axes, bound, frame):
    """The paper's figures for this question, when they apply (eq. (1) chain, Δα = Δβ)."""
    # start-up: numpy (the model's) only once the arguments are good (tests/cli/test_cmd_region.py)
    from tiltlab.engine.model import gimbal as model
    from tiltlab.engine.model import region

    if not model.is_paper_chain(geom) or frame == "outer":
        return None
    d_alpha, d_beta = move.get("middle", 0.0), move.get("inner", 0.0)
    if not (d_alpha and math.isclose(d_alpha, d_beta, rel_tol=1e-12)) or move.get("outer", 0.0):
        return {"applies": False, "why": "the paper's closed forms assume Δα = Δβ (middle and inner moved alike, outer still)"}
    k_exact = region.exact_k(bound, d_alpha, station.local_g)
    out = {
        "applies": True,
        "k_exact": k_exact,
        "k_paper": region.PAPER_K,
        "closed_form_exact_k_rad": _pairs(region.paper_intervals(region.closed_form_conditions(axes, k_exact), frame, pose)),
        "closed_form_paper_k_rad": _pairs(region.paper_intervals(region.closed_form_conditions(axes, region.PAPER_K), frame, pose)),
    }
    printed = region.printed_conditions(axes)
    if printed is not None:
        eq, conds = printed
        out["printed_equation"] = eq
        out["printed_rad"] = _pairs(region.paper_intervals(conds, frame, pose))
    return out


@click.command(name="region")
@click.option("--station", "station_path", required=True, type=click.Path(dir_okay=False), help="Station YAML file.")
@click.option("--move", "move_text", required=True, help='The small move, e.g. "inner=2arcsec,middle=2arcsec".')
@click.option("--axis", "axes", multiple=True, type=click.Choice(["x", "y", "z"]), help="Observed axis (repeatable).")
@click.option("--bound", "bound_text", default="1ug", show_default=True, help="Bound on each |Δf| (the resolution class).")
@click.option("--over", "over", multiple=True, type=click.Choice(list(FRAME_NAMES)),
              help="Frame whose angle is scanned over a full turn (repeatable; default all three).")
@click.option("--at", "at_text", default="", help='Pose of the frames held, e.g. "outer=0deg,middle=90deg" (default 0).')
@click.option("--target", "target_text", default=None, help="Instead of ranges: angles in [-180°, 180°) where the move yields this increment, e.g. 0.5ug.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@click.option("--plot", "plot_path", default=None, type=click.Path(dir_okay=False),
              help="Write the 2-D map over two frames (.svg or .png).")
@click.option("--map-frames", "map_frames", default=None,
              help="The two frames of the --plot map, e.g. middle,inner (default: the moved frames, else middle,inner).")
@click.option("--grid", "grid", default=361, show_default=True, type=click.IntRange(16, 1441), help="Map samples per frame.")
@click.option("--unit", "unit_name", default=None, metavar="NAME",
              help="On a station with several units (imus:): the unit whose mounting counts (default: the first).")
@report_errors
def command(station_path, move_text, axes, bound_text, over, at_text, target_text, fmt, plot_path, map_frames, grid,
            unit_name):
    """Effective-angle range of a move on a station (exact model), with the paper's ranges beside it.

    For each --over frame (the others held at --at) prints the intervals of its angle over a full
    turn where every --axis keeps |Δf| <= --bound, solved on the exact increments (endpoints to
    1e-12 rad). Intervals are in [-180°, 180°); one whose start exceeds its end runs across ±180°.
    On the paper's chain (eq. (1)) the paper's closed form with the exact ratio bound/(g·Δθ), with
    its rounded 0.1, and its printed eq. (17)/(18) are shown beside. Increments are in g, in the
    station's output convention.

    \b
    Example:
      tiltlab region --station procedures/stations/paper.yaml \\
          --move "inner=2arcsec,middle=2arcsec" --axis x --axis y --over middle --plot map.svg
      tiltlab region --station procedures/stations/paper.yaml \\
          --move "middle=2arcsec" --axis z --over middle --target 0.5ug

    Exit codes: 0 ok, 1 bad station file (file:line:col), 2 bad arguments.
    """
    move = parse_frame_quantities(move_text, "--move")
    if not move or not any(move.values()):
        raise click.BadParameter("the move turns no frame", param_hint="--move")
    at = parse_frame_quantities(at_text, "--at")
    bound = parse_acceleration(bound_text, "--bound")
    if bound <= 0:
        raise click.BadParameter("the bound must be positive", param_hint="--bound")
    target = parse_acceleration(target_text, "--target") if target_text is not None else None
    if not axes:
        raise click.UsageError("give at least one --axis (x, y or z)")
    if plot_path is not None and not plot_path.lower().endswith((".svg", ".png")):
        raise click.BadParameter("the plot is written as .svg or .png", param_hint="--plot")
    if map_frames is not None:
        mf = [f.strip() for f in map_frames.split(",")]
        if len(mf) != 2 or len(set(mf)) != 2 or any(f not in FRAME_NAMES for f in mf):
            raise click.BadParameter("two different frames, e.g. middle,inner", param_hint="--map-frames")
    else:
        moved = [f for f in FRAME_NAMES if move.get(f)]
        mf = moved if len(moved) == 2 else ["middle", "inner"]

    # start-up: numpy (the model's, the station's) only once the arguments are good, as above
    from tiltlab.engine.model import gimbal as model
    from tiltlab.engine.model import region
    from tiltlab.engine.model.station import load_station
    from tiltlab.reports.render import region_plot

    station = load_station(station_path)
    _warn_driver_sections(station)
    units = station.units
    try:
        station = station.unit_view(unit_name)
    except KeyError:
        names = ", ".join(v.unit_name for v in units) or "none: it has one imu:"
        raise click.BadParameter(f"the station has no unit {unit_name!r} (its units: {names})", param_hint="--unit")
    geom = station.geometry
    pose = model.pose_vector(at)
    mv = model.pose_vector(move)
    frames = list(over) if over else list(FRAME_NAMES)
    axes = sorted(set(axes))
    head = {
        "station": station.name, "file": station_path, "paper_chain": model.is_paper_chain(geom),
        "output": station.output, "local_g": station.local_g,
        "move_deg": {f: _deg(v) for f, v in move.items()}, "pose_deg": {f: _deg(pose[i]) for i, f in enumerate(FRAME_NAMES)},
        "axes": axes,
        **({"unit": station.unit_name, "serial": station.unit, "units": [v.unit_name for v in units]} if units else {}),
    }

    if target is not None:
        results = []
        for frame in frames:
            for axis in axes:
                angles = region.target_angles(geom, pose, mv, axis, target, frame)  # in [-π, π)
                results.append({"frame": frame, "axis": axis, "angles_rad": angles,
                                "angles_deg": [_deg(a) for a in angles]})
        if fmt == "json":
            print(jsonout.dumps(dict(head, target_g=target, solutions=results), indent=2))
        else:
            _print_head(head, station)
            print(f"target increment: {target:.6g} g (exact model, {station.output} convention)")
            for r in results:
                where = ", ".join(f"{d:.6f}°" for d in r["angles_deg"]) or "no angle of this frame gives it"
                print(f"  {r['frame']:>6} · axis {r['axis']}: {where}")
                if r["angles_rad"]:
                    print(f"  {'':>6}   rad: " + ", ".join(f"{a:.12f}" for a in r["angles_rad"]))
        return

    results = []
    for frame in frames:
        intervals = region.effective_intervals(geom, pose, mv, axes, bound, frame)
        travel = station.gimbal(frame).travel
        reachable = region.clip_to_travel(intervals, travel) if travel is not None else None
        results.append({"frame": frame, "intervals_rad": _pairs(intervals), "intervals_deg": _pairs_deg(intervals),
                        "travel_rad": list(travel) if travel is not None else None,
                        "reachable_rad": _pairs(reachable),
                        "pose_inside": bool(region.contains(intervals, pose[model.FRAME_INDEX[frame]])),
                        "increments_at_pose_g": dict(zip(model.AXES, map(float, model.increment(geom, pose, mv)))),
                        "paper": _paper_comparison(geom, station, pose, move, axes, bound, frame)})
        if station.table_errors is not None:  # the table's declared errors: the range kept at 3σ (docs/model.md)
            confident = region.confident_intervals(geom, pose, mv, axes, bound, frame)
            results[-1]["confident_intervals_rad"] = _pairs(confident)
            results[-1]["confident_intervals_deg"] = _pairs_deg(confident)
    plot_info = None
    if plot_path is not None:
        rmap = region.region_map(geom, pose, mv, axes, bound, mf, grid)
        try:
            region_plot.plot_region_map(rmap, plot_path, station=station.name, paper=model.is_paper_chain(geom), pose=pose,
                                   move=move, travel={f: station.gimbal(f).travel for f in mf})
        except OSError as e:
            raise click.ClickException(f"cannot write the plot {plot_path}: {e.strerror or e}") from None
        plot_info = {"file": plot_path, "frames": mf, "grid": grid}
    if fmt == "json":
        print(jsonout.dumps(dict(head, bound_g=bound, frames=results, plot=plot_info), indent=2))
        return
    _print_head(head, station)
    print(f"bound: |Δf| <= {bound:.6g} g on axes {', '.join(axes)} (exact increments)")
    for r in results:
        iv = [tuple(p) for p in r["intervals_rad"]]
        print(f"\n{r['frame']} (others held):")
        print(f"  exact          deg: {_fmt_intervals(iv)}")
        print(f"                 rad: {_fmt_intervals(iv, 'rad')}")
        if "confident_intervals_rad" in r:
            print(f"  at 3σ (table)  deg: {_fmt_intervals(_tuples(r['confident_intervals_rad']))}")
        if r["travel_rad"] is not None:
            lo, hi = r["travel_rad"]
            print(f"  within travel  deg: {_fmt_intervals(_tuples(r['reachable_rad']))}"
                  f"   (travel [{_deg(lo):.4f}, {_deg(hi):.4f}]°)")
        inc = r["increments_at_pose_g"]
        print(f"  at the pose    {'inside' if r['pose_inside'] else 'OUTSIDE'}; increments x {inc['x']:+.5e} g, "
              f"y {inc['y']:+.5e} g, z {inc['z']:+.5e} g")
        weak = [a for a in axes if abs(inc[a]) < DEGENERATE_FRACTION * bound]
        if weak:
            print(f"  note           {', '.join(weak)} below {DEGENERATE_FRACTION:.0%} of the bound here: inside the range but "
                  f"the step exercises almost nothing (choose a pose with --target)")
        paper = r["paper"]
        if paper is None:
            continue
        if not paper["applies"]:
            print(f"  paper          {paper['why']}")
            continue
        sym = "α" if r["frame"] == "middle" else "β"
        k_e, k_p = paper["k_exact"], paper["k_paper"]
        print(f"  paper, linear, k = bound/(g·Δθ) = {k_e:.5f}:  {sym} ∈ {_fmt_intervals(_tuples(paper['closed_form_exact_k_rad']), 'rad')}")
        print(f"  paper, linear, k = {k_p} (as the paper):  {sym} ∈ {_fmt_intervals(_tuples(paper['closed_form_paper_k_rad']), 'rad')}")
        if "printed_rad" in paper:
            print(f"  paper, printed eq. {paper['printed_equation']}:  {sym} ∈ {_fmt_intervals(_tuples(paper['printed_rad']), 'rad')}")
    if plot_info:
        print(f"\nmap over {mf[0]} × {mf[1]} written to {plot_path}")


def _warn_driver_sections(station) -> None:
    """region needs only the geometry, but a station whose driver sections are wrong is one that check
    and run refuse: say so (stderr, exit status unchanged) rather than let the user find out later."""
    # start-up: the drivers' modules load numpy, which importing this command must not (as above)
    from tiltlab.engine.app.check import station_errors

    e = station_errors(station)
    if e is not None:
        n = len(e.diagnostics)
        first = e.diagnostics[0]
        print(f"warning: {station.file}: {n} error{'s' if n != 1 else ''} in the driver sections "
              f"(first: {first.file}:{first.line}:{first.column}: {first.message}); the geometry is usable "
              f"here, but tiltlab check and run refuse this station", file=sys.stderr)


def _tuples(pairs):
    return None if pairs is None else [tuple(p) for p in pairs]


def _print_head(head, station) -> None:
    move = ", ".join(f"{f} by {d * 3600:.6g}″" for f, d in head["move_deg"].items() if d)
    pose = ", ".join(f"{f} {d:.6g}°" for f, d in head["pose_deg"].items())
    chain = "eq. (1) chain (the paper's)" if head["paper_chain"] else "not the paper's chain"
    print(f"station {station.name} ({head['file']}): {chain}; output {station.output}, local g {station.local_g:.6f} g")
    print(f"move: {move}; pose: {pose}")
    if "unit" in head:
        print(f"unit {head['unit']} ({head['serial']}), one of {', '.join(head['units'])}: its mounting and output "
              "(--unit NAME for another)")


if __name__ == "__main__":  # pragma: no cover
    command(sys.argv[1:])
