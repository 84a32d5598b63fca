"""The report's figures (matplotlib, Agg backend, imported only here), as base64 PNG strings.

- per repeat group (the repeats of one measure side by side; a lone measurement alone): the time series
  of each measured axis with the before/after means and the paper's primary smoothing sequence (its
  Fig. 4/5);
- expected against observed increments per axis with 3σ error bars and the 50 % line;
- the effective-angle map of each distinct (move, axes) with the measured poses marked
  (tiltlab.engine.region);
- the run's pose timeline from the journal's step boundaries, measurement windows shaded.

Each figure is made independently; one that fails is replaced by a note, never by a broken report.
"""

from __future__ import annotations

import base64
import io
import math

import numpy as np

from tiltlab.engine.signals import FRAMES

from .analysis import AXES, fmt_g, smoothed_series
from .stats import block_means

MAX_SERIES = 12  # time-series figures (repeat groups) per report (~0.3 s a panel); the rest are in the tables
MAX_POINTS = 3000  # raw points per series figure (block means beyond)
COLOURS = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4"}
VERDICT_COLOURS = {"resolved": "#1e7d32", "unresolved": "#b71c1c", "inconclusive": "#8a6d00", "below-noise": "0.55"}
WINDOW_COLOURS = {"before": "#d62728", "after": "#1f77b4"}  # as the pose timeline shades them
FRAME_COLOURS = {"outer": "#9467bd", "middle": "#ff7f0e", "inner": "#17becf"}
# own dash patterns: frames at the same angle (outer and inner at 0° in the 8-step process) hide each other
FRAME_STYLES = {"outer": "-", "middle": (0, (6, 2)), "inner": (0, (1.5, 1.5))}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    _plt().close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def all_figures(result: dict, run, samples, an, station) -> dict:
    figs: dict = {}
    notes = []

    def attempt(name, fn, *args):
        try:
            out = fn(*args)
        except Exception as e:  # noqa: BLE001 — a figure must never take the report down with it
            notes.append(f"figure {name} could not be drawn: {type(e).__name__}: {e}")
            return None
        return out

    if an.measurements:
        v = attempt("increments", increments_figure, an)
        if v:
            figs["increments"] = v
        elif v is None and not notes:
            figs["_increments_note"] = ("No measured axis reading could test the criterion (every expected "
                                        "increment was second-order at its pose or below the noise of its dwell, "
                                        "or a window had no data), so the expected-against-observed figure is not drawn.")
        by_id = {m.id: m for m in an.measurements}
        groups = [[by_id[i] for i in g.measurement_ids] for g in an.groups]
        drawn = 0
        for ms in groups[:MAX_SERIES]:
            ms = [m for m in ms if (m.before and m.before.n) or (m.after and m.after.n)]
            if not ms:
                continue  # no samples: the tables say no-data, an empty figure would add nothing
            v = attempt(f"series {ms[0].id}", series_figure, samples, ms)
            if v:
                key = f"series-{ms[0].id}"
                figs[key] = v
                figs.setdefault("_captions", {})[key] = (
                    f"Measurement #{ms[0].id}" if len(ms) == 1 else
                    f"Measurements #{ms[0].id}–#{ms[-1].id}: {len(ms)} repeats at one pose (as the paper's Fig. 4/5)")
                drawn += len(ms)
        if len(groups) > MAX_SERIES:
            figs["_series_omitted"] = (f"{len(an.measurements) - drawn} further measurement(s) are not drawn; "
                                       "their figures are in result.json and the tables above.")
    if station is not None and an.measurements:
        v = attempt("region", region_figure, run, an, station)
        if isinstance(v, str):
            figs["region"] = v
        elif isinstance(v, tuple):
            figs["_region_note"] = v[1]
    elif an.measurements:
        figs["_region_note"] = "The station file of the run does not load, so no effective-angle map is drawn."
    if result.get("noise"):
        v = attempt("adev", adev_figure, result["noise"])
        if v:
            figs["adev"] = v
    if run.steps:
        v = attempt("timeline", timeline_figure, run, an)
        if v:
            figs["timeline"] = v
    if notes:
        figs["_notes"] = notes
    return figs


def adev_figure(noise: dict) -> str:
    """Log-log overlapping ADEV per axis with its intervals and the fitted model (result.json noise)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=100)
    for axis, n in noise.items():
        t = np.asarray(n["tau_s"], dtype=float)
        d = np.asarray(n["adev_g"], dtype=float) * 1e6
        lo = d - np.asarray(n["adev_lo_g"], dtype=float) * 1e6
        hi = np.asarray(n["adev_hi_g"], dtype=float) * 1e6 - d
        line = ax.errorbar(t, d, yerr=[lo, hi], fmt="o", ms=3, capsize=2, label=f"{axis} ADEV")
        ax.plot(t, np.asarray(n["fit_adev_g"], dtype=float) * 1e6, "-", color=line[0].get_color(), alpha=0.7,
                label=f"{axis} fit")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("τ (s)")
    ax.set_ylabel("Allan deviation (µg)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    return _png(fig)


def series_figure(samples, ms) -> str:
    """The paper's Fig. 4/5: for each measurement (a column; the repeats of one measure side by side)
    and each measured axis (a row), from the start of the before window to the end of the after
    window — the move and its settling between them — in µg relative to the before mean."""
    plt = _plt()
    if not isinstance(ms, (list, tuple)):
        ms = [ms]
    axes = [a for a in AXES if a in ms[0].axes] or list(AXES)
    ncol = len(ms)
    width = 6.6 if ncol == 1 else min(13.0, 4.3 * ncol)
    fig, axs = plt.subplots(len(axes), ncol, figsize=(width, 1.5 + 1.5 * len(axes)), dpi=80, squeeze=False)
    for col, m in enumerate(ms):
        for row, axis in enumerate(axes):
            _series_panel(axs[row, col], samples, m, axis, ylabel=(col == 0), title_prefix=(
                f"#{m.id} rep {m.repeat}, " if ncol > 1 else ""))
        axs[-1, col].set_xlabel("time from the before window [s]")
    if axs[0, 0].get_legend_handles_labels()[0]:
        axs[0, 0].legend(loc="upper left", fontsize=6 if ncol > 1 else 7, framealpha=0.8)
    m0 = ms[0]
    fig.suptitle(f"Measurement #{m0.id} (step {m0.step}, repeat {m0.repeat})" if ncol == 1 else
                 f"Measurements #{m0.id}–#{ms[-1].id} (step {m0.step}, repeats {m0.repeat}–{ms[-1].repeat})", fontsize=10)
    # Fixed margins: tight_layout measures every tick label and cost a third of the figure's time.
    h, w = fig.get_figheight(), fig.get_figwidth()
    fig.subplots_adjust(left=0.8 / w, right=1 - 0.15 / w, top=1 - 0.55 / h, bottom=0.5 / h, hspace=0.6, wspace=0.25)
    return _png(fig)


def _series_panel(ax, samples, m, axis, *, ylabel: bool, title_prefix: str) -> None:
    t, x, s, tau = smoothed_series(samples, m, axis)
    if t.size == 0:
        ax.text(0.5, 0.5, "no samples", transform=ax.transAxes, ha="center")
        return
    t0 = m.t_start or float(t[0])
    r = m.results[axis]
    ref = r.before_g if r.before_g is not None else float(np.mean(x))
    scale = 1e6  # µg relative to the before mean
    tb, xb = block_means(t, x, MAX_POINTS)
    ts, sb = block_means(t, s, MAX_POINTS)
    raw_line = ax.plot(tb - t0, (xb - ref) * scale, color="0.6", lw=0.6, label="output")[0]
    ax.plot(ts - t0, (sb - ref) * scale, color="#2ca02c", lw=1.4, ls="--", label=f"primary smoothing (τ = {tau:.3g} s)")
    for w, mean, name in ((m.before, r.before_g, "before"), (m.after, r.after_g, "after")):
        if w is not None and mean is not None:
            ax.plot([w.t0 - t0, w.t1 - t0], [(mean - ref) * scale] * 2, color="#d62728", lw=2.0,
                    label="window means" if name == "before" else None)
            ax.axvspan(w.t0 - t0, w.t1 - t0, color=WINDOW_COLOURS[name], alpha=0.07)
    if r.expected_g is not None and r.before_g is not None and m.after is not None:
        ax.plot([m.after.t0 - t0, m.after.t1 - t0], [r.expected_g * scale] * 2, color="k", lw=0.8, ls=":",
                label="expected")
    if ylabel:
        ax.set_ylabel(f"{axis} − before [µg]")
    # Scale to the windows' data: the settling transient between them may ring far beyond the step.
    inwin = np.zeros(t.shape, bool)
    for w in (m.before, m.after):
        if w is not None:
            inwin |= (t >= w.t0) & (t <= w.t1)
    marks = [0.0, (r.difference_g or 0) * scale, (r.expected_g or 0) * scale]
    lo, hi, raw = series_limits(((x[inwin] if inwin.any() else x) - ref) * scale,
                                ((s[inwin] if inwin.any() else s) - ref) * scale, marks)
    if raw is not None:
        # drawn at this scale the raw output would be a solid grey block hiding everything else
        raw_line.remove()
        ax.text(0.99, 0.03, f"raw output not drawn: 99 % of it within {raw[0]:.3g} to {raw[1]:+.3g} µg",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=6, color="0.35")
    pad = 0.15 * (hi - lo or 1.0)
    ax.set_ylim(lo - pad, hi + pad)
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{title_prefix}{axis}: Δ {signed_g(r.difference_g)}, expected {signed_g(r.expected_g)} — {r.verdict}",
                 fontsize=8 if title_prefix else 9)


def signed_g(v: float | None) -> str:
    """A panel title's value with its sign and a unit that shows it: a second-order increment of 9.4e-11 g
    is "-0.09402 ng", not "-0.000 µg"."""
    if v is None:
        return "—"
    return ("+" if v >= 0 else "") + fmt_g(v)


def series_limits(raw, smooth, marks) -> tuple[float, float, tuple[float, float] | None]:
    """(low, high, raw_range_or_None) of a time-series panel: the raw output's central 99 % and the marks
    (0, the difference, the expected step); but a step far below the raw noise (a 0.25 µg rung under
    ±50 µg of 200 Hz samples) would be a flat line in a band of noise, so then the scale follows the
    smoothing sequence and the marks, and the raw range is returned for the panel to name instead."""
    raw, smooth = np.asarray(raw, float), np.asarray(smooth, float)
    lo, hi = (np.percentile(raw, [0.5, 99.5]) if raw.size > 10 else (raw.min(), raw.max()))
    lo, hi = float(lo), float(hi)
    slo, shi = min([float(smooth.min())] + marks), max([float(smooth.max())] + marks)
    if raw.size > 10 and (hi - lo) > 6.0 * (shi - slo or 1e-12):
        return slo, shi, (lo, hi)
    return min([lo] + marks), max([hi] + marks), None


def _increment_points(an, axis: str, k: float) -> list[tuple]:
    pts = []
    for m in an.measurements:
        r = m.results[axis]
        if axis not in m.axes or r.expected_g is None or r.difference_g is None or r.verdict == "degenerate":
            continue
        sign = math.copysign(1.0, r.expected_g)
        pts.append((abs(r.expected_g) * 1e6, r.difference_g * sign * 1e6, (r.sigma_g or 0.0) * k * 1e6, r.verdict))
    return pts


def increments_figure(an) -> str | None:
    """Observed against expected increment per axis; None when no axis has a point to draw (empty axes
    would only look like a broken figure)."""
    k = an.criterion.k_sigma
    by_axis = {a: _increment_points(an, a, k) for a in AXES if any(a in m.axes for m in an.measurements)}
    axes = [a for a, pts in by_axis.items() if pts]
    if not axes:
        return None
    plt = _plt()
    fig, axs = plt.subplots(1, len(axes), figsize=(3.6 * len(axes) + 1.0, 3.6), dpi=80, squeeze=False)
    for ax, axis in zip(axs[0], axes):
        pts = by_axis[axis]
        e = np.array([p[0] for p in pts])
        top = float(e.max()) * 1.1
        grid = np.linspace(0, top, 50)
        ax.plot(grid, grid, color="0.4", lw=0.8, label="observed = expected")
        ax.plot(grid, 0.5 * grid, color="k", lw=0.8, ls="--", label=f"{an.criterion.fraction:.0%} criterion")
        for verdict in sorted({p[3] for p in pts}):
            sel = [p for p in pts if p[3] == verdict]
            colour = VERDICT_COLOURS.get(verdict, "#6a3d9a")
            ax.errorbar([p[0] for p in sel], [p[1] for p in sel], yerr=[p[2] for p in sel], fmt="o", ms=4,
                        capsize=2 if len(pts) <= 100 else 0, color=colour,
                        mfc="none" if verdict == "below-noise" else colour, label=verdict)
        ax.set_xlim(0, top)
        ax.set_xlabel("|expected increment| [µg]")
        ax.set_ylabel("observed, along expected [µg]")
        ax.set_title(f"{axis} axis", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, loc="upper left")
    w = fig.get_figwidth()
    fig.subplots_adjust(left=0.75 / w, right=1 - 0.15 / w, top=0.9, bottom=0.16, wspace=0.35)
    return _png(fig)


def _bound_g(run) -> float:
    """params.bound of the run's procedure copy (the resolution class), default 1 µg as the checker's."""
    from tiltlab.engine import units as u
    from tiltlab.engine.srcyaml import load_text

    try:
        path = run.path / "procedure.yaml"
        doc = load_text(path.read_text(encoding="utf-8"), str(path))  # check's loader: no aliases
        raw = (doc or {}).get("params", {}).get("bound")
        if raw is not None:
            return u.parse_quantity(str(raw), u.ACCELERATION).value / u.STANDARD_GRAVITY
    except Exception:  # noqa: BLE001 — an unreadable bound falls back to the default, said in the title
        pass
    return 1e-6


def region_figure(run, an, station):
    try:
        from tiltlab.engine.region import plot_region_map, region_map
    except ImportError:
        return (None, "The effective-angle map needs tiltlab.engine.region, which is not available in this build.")
    combos: dict = {}
    for m in an.measurements:
        move = tuple(round(float(m.move_deg.get(f, 0.0)), 12) for f in FRAMES)
        combos.setdefault((move, tuple(m.axes)), []).append(m)
    if not combos:
        return (None, "No measurement to map.")
    (move, axes), ms = max(combos.items(), key=lambda kv: len(kv[1]))
    poses = np.radians(np.array([[float(m.pose_deg.get(f, 0.0)) for f in FRAMES] for m in ms]))
    spread = poses.max(axis=0) - poses.min(axis=0)
    moved = [i for i, v in enumerate(move) if v]
    order = sorted(range(3), key=lambda i: (-(i in moved), -spread[i], -i))
    frames = tuple(FRAMES[i] for i in sorted(order[:2]))
    bound = _bound_g(run)
    rmap = region_map(station.geometry, poses[0], np.radians(np.array(move)), list(axes), bound, frames, n=181)
    buf = io.BytesIO()
    plot_region_map(rmap, buf, station=station.name, move={f: math.radians(v) for f, v in zip(FRAMES, move)},
                    points=poses)
    _plt().close("all")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def pose_timeline(run) -> dict[str, tuple[list[float], list[float]]]:
    """Commanded angle of each frame over the run: from the journal's move commands (`move_to` angle,
    `move_by` delta on the setpoint) where it has them, else from the step boundaries' poses."""
    pts: dict[str, tuple[list[float], list[float]]] = {f: ([], []) for f in FRAMES}
    setpoint: dict[str, float] = {}
    for s in run.steps[:1]:
        for f, v in (s.get("pose0_deg") or {}).items():
            if f in pts:
                setpoint[f] = float(v)
                pts[f][0].append(float(s["t0"] or 0.0))
                pts[f][1].append(float(v))
    commands = [e for e in run.events if e.get("event") == "command" and e.get("command") in ("move_to", "move_by")]
    if commands:
        for e in run.events:
            kind = e.get("event")
            if kind == "step_start" and isinstance(e.get("pose_deg"), dict):
                # a resumed segment starts from the pose of its step; re-anchor on every step's pose
                for f, v in e["pose_deg"].items():
                    if f in pts:
                        setpoint[f] = float(v)
            if kind != "command" or e.get("command") not in ("move_to", "move_by"):
                continue
            args = e.get("args") or {}
            f = args.get("frame")
            if f not in pts:
                continue
            if e["command"] == "move_to" and "angle_deg" in args:
                setpoint[f] = float(args["angle_deg"])
            elif e["command"] == "move_by" and "delta_deg" in args:
                setpoint[f] = setpoint.get(f, 0.0) + float(args["delta_deg"])
            else:
                continue
            pts[f][0].append(float(e.get("t", 0.0)))
            pts[f][1].append(setpoint[f])
        t_end = float(run.events[-1].get("t", 0.0))
        for f in FRAMES:
            if pts[f][0]:
                pts[f][0].append(t_end)
                pts[f][1].append(pts[f][1][-1])
        return pts
    for s in run.steps:
        for t, pose in ((s["t0"], s["pose0_deg"]), (s["t1"], s["pose1_deg"])):
            if t is None or not isinstance(pose, dict):
                continue
            for f in FRAMES:
                if f in pose:
                    pts[f][0].append(float(t))
                    pts[f][1].append(float(pose[f]))
    return pts


def timeline_figure(run, an) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9.0, 3.2), dpi=80)
    pts = pose_timeline(run)
    colours, styles = FRAME_COLOURS, FRAME_STYLES
    for f in FRAMES:
        if pts[f][0]:
            # setpoints hold until the next command: a step plot, not a ramp
            ax.plot(pts[f][0], pts[f][1], lw=1.4, color=colours[f], label=f, drawstyle="steps-post",
                    ls=styles[f])
    # The windows as one raster strip over the time axis: thousands of spans drawn one by one would take
    # seconds, and the axes are only ~700 pixels wide anyway.
    ylo, yhi = ax.get_ylim()
    t_all = [w for m in an.measurements for w in (m.before, m.after) if w is not None]
    if t_all:
        xlo, xhi = ax.get_xlim()
        nb = 1400
        rgba = np.zeros((1, nb, 4))
        edges = np.linspace(xlo, xhi, nb + 1)
        for attr, colour in (("before", (0.84, 0.15, 0.16)), ("after", (0.12, 0.47, 0.71))):
            for w in (getattr(m, attr) for m in an.measurements):
                if w is None:
                    continue
                i0 = int(np.searchsorted(edges, w.t0, side="right")) - 1
                i1 = int(np.searchsorted(edges, w.t1, side="left"))
                rgba[0, max(i0, 0):max(i1, i0 + 1), :3] = colour
                rgba[0, max(i0, 0):max(i1, i0 + 1), 3] = 0.12
        ax.imshow(rgba, extent=(xlo, xhi, ylo, yhi), aspect="auto", interpolation="nearest", zorder=0)
        ax.set_xlim(xlo, xhi)
    ax.set_ylim(ylo, yhi)
    for f in run.faults:
        if f.get("t") is not None:
            ax.axvline(float(f["t"]), color="#b71c1c", lw=1.5, ls="--")
    ax.set_xlabel("station time [s]")
    ax.set_ylabel("frame angle [deg]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Commanded pose (windows shaded: before red, after blue; faults dashed)", fontsize=9)
    fig.tight_layout()
    return _png(fig)
