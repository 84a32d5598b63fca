"""The report's figures (matplotlib's object API on an Agg canvas, never pyplot; imported only here), as
base64 PNG strings.

- per repeat group (the repeats of one measure side by side, at most the first and last three; a lone
  measurement alone): the time series of each measured axis with the before/after means and the
  paper's primary smoothing sequence (its Fig. 4/5), each line reduced to a min/max envelope per pixel
  column (envelope.py);
- expected against observed increments per axis with 3σ error bars and the 50 % line;
- the effective-angle map of each distinct (move, axes) with the measured poses marked
  (tiltlab.engine.model.region);
- the run's pose timeline from the journal's step boundaries, measurement windows shaded.

Each figure is made independently (figure_pool.py draws them on other processes where it can); one that
fails is replaced by a note, never by a broken report.
"""

from __future__ import annotations

import math
from dataclasses import field

import numpy as np

from tiltlab.engine.base.frozen import record
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.signals import FRAMES
from tiltlab.engine.lang.source_yaml import load_text
from tiltlab.engine.model import gimbal
from tiltlab.engine.model.region import region_map, wrap
from tiltlab.engine.record import events as ev
from tiltlab.reports.analysis.measurements import AXES, fmt_g
from tiltlab.reports.render.canvas import DPI, PAGE_IN, new_figure, png
from tiltlab.reports.render.figure_pool import Job, start_jobs
from tiltlab.reports.render.series.stream import PERCENTILES, panel_series

MAX_SERIES = 12  # time-series figures (repeat groups) per report, each panel drawn at a cost; the rest are in the tables
MAX_MAPS = 4  # effective-angle maps (distinct move and axes) per report
SERIES_COLS = 3  # repeats side by side in one time-series figure; more wrap onto further rows
# A repeat group's figure shows its first and last SERIES_COLS repeats (two rows of panels): 100 repeats
# drawn whole were a figure 22,000 px tall that took most of the report's time; the tables list every repeat.
SERIES_MAX_REPEATS = 2 * SERIES_COLS
COLOURS = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4"}
VERDICT_COLOURS = {"resolved": "#1e7d32", "unresolved": "#b71c1c", "inconclusive": "#8a6d00", "below-noise": "0.55"}
WINDOW_COLOURS = {"before": "#d62728", "after": "#1f77b4"}  # as the pose timeline shades them
FRAME_COLOURS = {"outer": "#9467bd", "middle": "#ff7f0e", "inner": "#17becf"}
# own dash patterns: frames at the same angle (outer and inner at 0° in the 8-step process) hide each other
FRAME_STYLES = {"outer": "-", "middle": (0, (6, 2)), "inner": (0, (1.5, 1.5))}


def all_figures(result: dict, run, samples, an, station, *, parallel: bool = True) -> dict:
    """Every figure the report shows (and only those), as {key: base64 PNG} with the captions and notes
    report.html prints beside them. The figures are planned first, then drawn — on several processes
    where that is safe (figure_pool.py) — then assembled in the planned order, so the report is the
    same either way."""
    pending = start_figures(result, run, samples, an, station, parallel=parallel)
    try:
        return pending.finish()
    finally:
        pending.close()


class PendingFigures:
    """Figures being drawn (figure_pool.start_jobs); `finish()` returns all_figures' dict."""

    def __init__(self, running, assemble):
        self.running, self.assemble = running, assemble

    def finish(self) -> dict:
        return self.assemble(self.running.finish())

    def close(self) -> None:
        """The figure pool's workers ended (killed if the report failed before it took their figures)."""
        self.running.close()


@record
class FigurePlan:
    """The figures a report will draw (plan_figures): the jobs, and what assembling them needs."""
    jobs: list = field(default_factory=list)
    series: list = field(default_factory=list)  # (key, the group's measurements, the repeats drawn)
    maps: list = field(default_factory=list)  # the region maps' keys


def plan_figures(result: dict, run, samples, an, station) -> FigurePlan:
    """Every figure of the report as a job (figure_pool.Job), nothing drawn yet: what start_figures
    draws, and what bench/bench_figures.py times figure by figure."""
    plan = FigurePlan()
    jobs, series, maps = plan.jobs, plan.series, plan.maps
    if an.measurements:
        # no point to draw (every reading degenerate, as in the 8-step): no figure, next to no time
        points = any(_increment_points(an, a, an.criterion.k_sigma) for a in AXES)
        jobs.append(Job("increments", increments_figure, (an,), cost=2.0 if points else 0.0))
        by_id = {m.planned.id: m for m in an.measurements}
        groups = [[by_id[i] for i in g.measurement_ids] for g in an.groups]
        for ms in groups[:MAX_SERIES]:
            ms = [m for m in ms if (m.before and m.before.n) or (m.after and m.after.n)]
            if not ms:
                continue  # no samples: the tables say no-data, an empty figure would add nothing
            key = f"series-{ms[0].planned.id}"
            shown = shown_repeats(ms)
            series.append((key, ms, shown))
            cost = float(len(shown) * max(1, len(ms[0].planned.axes)))
            jobs.append(Job(key, series_figure, (samples, shown), cost=cost))
    if station is not None and an.measurements:
        bound = _bound_g(run)
        for i, (move, axes, ms) in enumerate(map_cases(an)[:MAX_MAPS]):
            maps.append(f"region-{i + 1}")
            # the geometry, not the station: the worker unpickles the job, and a Station brings its YAML loader
            jobs.append(Job(maps[-1], region_figure, (station.geometry, move, axes, ms, an, bound), cost=2.0))
    if result.get("noise"):
        jobs.append(Job("adev", adev_figure, (result["noise"],), cost=1.0))
    if result.get("gyro"):
        jobs.append(Job("gyro", gyro_figure, (result["gyro"],), cost=1.0))
    if run.steps:
        jobs.append(Job("timeline", timeline_figure, (run, an), cost=1.0))
    return plan


def start_figures(result: dict, run, samples, an, station, *, parallel: bool = True) -> PendingFigures:
    plan = plan_figures(result, run, samples, an, station)
    return PendingFigures(start_jobs(plan.jobs, parallel=parallel), lambda done: _assemble(done, plan, an, station))


def _assemble(done, plan: FigurePlan, an, station) -> dict:
    jobs, series, maps = plan.jobs, plan.series, plan.maps
    figs: dict = {}
    notes = [done[j.name].note for j in jobs if done[j.name].note]

    def value(name):
        out = done[name]
        if out.font_px is not None:
            figs.setdefault("_font_px", {})[name] = out.font_px
        return out.value

    if an.measurements:
        v = value("increments")
        if v:
            figs["increments"] = v
        elif v is None and not done["increments"].note:
            figs["_increments_note"] = ("The expected-against-observed figure is not drawn: no reading of this "
                                        "run could test the criterion.")
        drawn = 0
        for key, ms, shown in series:
            v = value(key)
            if v:
                figs[key] = v
                figs.setdefault("_captions", {})[key] = series_caption(ms, shown)
                drawn += len(shown)
        if len(an.groups) > MAX_SERIES:
            figs["_series_omitted"] = (f"{len(an.measurements) - drawn} further measurement(s) are not drawn; "
                                       "their figures are in result.json and the tables above.")
    for key in maps:
        v = value(key)
        if isinstance(v, tuple):
            figs[key] = v[0]
            figs.setdefault("_captions", {})[key] = v[1]
        elif isinstance(v, str):  # nothing to show: said instead of drawn
            figs.setdefault("_region_notes", []).append(v)
    if station is None and an.measurements:
        figs["_region_notes"] = ["The station file of the run does not load, so no effective-angle map is drawn."]
    for key in ("adev", "gyro", "timeline"):
        if key in done:
            v = value(key)
            if v:
                figs[key] = v
    if notes:
        figs["_notes"] = notes
    return figs


def _ids(ms) -> str:
    return f"#{ms[0].planned.id}" if len(ms) == 1 else f"#{ms[0].planned.id}–#{ms[-1].planned.id}"


def shown_repeats(ms) -> list:
    """The repeats of a group its figure draws: all of up to SERIES_MAX_REPEATS, else the first and the
    last SERIES_COLS (where a drift or a settling trend over the repeats shows)."""
    if len(ms) <= SERIES_MAX_REPEATS:
        return list(ms)
    return list(ms[:SERIES_COLS]) + list(ms[-SERIES_COLS:])


def series_caption(ms, shown=None) -> str:
    """The one caption of a time-series figure: which measurement(s), where in the procedure, and
    which of the group's repeats are drawn when not all are."""
    m0 = ms[0].planned
    label = f" “{m0.label}”" if m0.label else ""
    if len(ms) == 1:
        return f"Measurement #{m0.id}{label}: step {m0.step}, repeat {m0.repeat}."
    text = (f"Measurements {_ids(ms)}{label}: step {m0.step}, {len(ms)} repeats at one pose side by side "
            "(as the paper's Fig. 4/5).")
    if shown is not None and len(shown) < len(ms):
        first, last = shown[:SERIES_COLS], shown[SERIES_COLS:]
        text += (f" Drawn: repeats {first[0].planned.repeat}–{first[-1].planned.repeat} ({_ids(first)}) and "
                 f"{last[0].planned.repeat}–{last[-1].planned.repeat} ({_ids(last)}); the other "
                 f"{len(ms) - len(shown)} are in the tables.")
    return text


def adev_figure(noise: dict) -> str:
    """Log-log overlapping ADEV per axis with its intervals and the fitted model (result.json noise)."""
    fig = new_figure((PAGE_IN, 5.0))
    ax = fig.subplots()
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
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # start-up: matplotlib only to draw

    # labels at 1, 2 and 5 of every decade: a floor of 0.18 µg is read off the axis, not guessed between
    # 10⁻¹ and 10⁰ (a decade's only labels)
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("τ (s)")
    ax.set_ylabel("Allan deviation (µg)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # beside the data, not on it
    w, h = fig.get_figwidth(), fig.get_figheight()
    fig.subplots_adjust(left=0.9 / w, right=1 - 1.8 / w, top=1 - 0.2 / h, bottom=0.65 / h)
    return png(fig)


def gyro_figure(gyro: dict) -> str:
    """The rate transfer's residuals from each axis's fitted line against the input rate, one panel per
    gyro axis side by side (result.json gyro.<axis>.points), in deg/h: what the line leaves is K2's bend
    and the asymmetry, which a plot of output against rate would hide under the scale."""
    axes = list(gyro)
    fig = new_figure((PAGE_IN, 3.6))
    panels = fig.subplots(1, len(axes), squeeze=False)[0]
    for ax, axis in zip(panels, axes):
        pts = gyro[axis]["points"]
        x = np.array([q["rate_dps"] for q in pts], dtype=float)
        y = np.array([q["residual_dps"] for q in pts], dtype=float) * 3600.0
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.plot(x, y, "o", ms=5, color=f"C{AXES.index(axis) if axis in AXES else 0}")
        ax.set_title(f"gyro {axis}", fontsize=11)
        ax.set_xlabel("input rate (deg/s)")
        ax.grid(True, alpha=0.3)
    panels[0].set_ylabel("residual (deg/h)")
    w, h = fig.get_figwidth(), fig.get_figheight()
    fig.subplots_adjust(left=0.9 / w, right=1 - 0.2 / w, top=1 - 0.35 / h, bottom=0.65 / h, wspace=0.3)
    return png(fig)


def series_figure(samples, ms) -> str:
    """The paper's Fig. 4/5: for each measurement (a column; the repeats of one measure side by side,
    SERIES_COLS to a row) and each measured axis (a row), from the start of the before window to the
    end of the after window — the move and its settling between them — in µg relative to the before
    mean. One legend for the figure, above the panels (never on the data); the caption is the report's."""
    if not isinstance(ms, (list, tuple)):
        ms = [ms]
    axes = [a for a in AXES if a in ms[0].planned.axes] or list(AXES)
    ncol = min(len(ms), SERIES_COLS)
    chunks = [ms[i:i + ncol] for i in range(0, len(ms), ncol)]
    nrow = len(axes) * len(chunks)
    fig = new_figure((PAGE_IN, 0.5 + 3.3 * nrow))
    axs = fig.subplots(nrow, ncol, squeeze=False)
    for c, chunk in enumerate(chunks):
        for col in range(ncol):
            for row, axis in enumerate(axes):
                ax = axs[c * len(axes) + row, col]
                if col >= len(chunk):
                    ax.set_visible(False)
                    continue
                m = chunk[col]
                _series_panel(ax, samples, m, axis, ylabel=(col == 0), columns=int(PAGE_IN * DPI / ncol),
                              title_prefix=(f"#{m.planned.id} repeat {m.planned.repeat}, " if len(ms) > 1 else ""))
    handles, labels = axs[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper center", ncol=len(handles), bbox_to_anchor=(0.5, 1.0),
                   frameon=False)
    # Fixed margins: tight_layout measures every tick label and cost a third of the figure's time.
    h, w = fig.get_figheight(), fig.get_figwidth()
    fig.subplots_adjust(left=0.85 / w, right=1 - 0.2 / w, top=1 - 0.95 / h, bottom=0.85 / h,
                        hspace=0.65, wspace=0.22)
    return png(fig)


def _series_panel(ax, samples, m, axis, *, ylabel: bool, title_prefix: str, columns: int) -> None:
    """One panel; `columns` is (at least) its width in pixels, what its lines are reduced to."""
    ax.set_xlabel("time from the before window [s]")
    r = m.results[axis]
    scale = 1e6  # µg relative to the before mean
    # the span read in blocks, every line reduced as it is read (series_stream.py): every spike kept at
    # its height (envelope.py), and no copy of a long dwell
    p = panel_series(samples, m, axis, columns, r.before_g, scale)
    if p.n == 0:
        ax.text(0.5, 0.5, "no samples", transform=ax.transAxes, ha="center")
        return
    t0 = m.t_start or p.t_first
    ref, tau = p.ref, p.tau_s
    (tb, xb), (ts, sb) = p.raw, p.smooth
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
    marks = [0.0, (r.difference_g or 0) * scale, (r.expected_g or 0) * scale]
    lo, hi, raw = limits(p.raw_lo, p.raw_hi, p.raw_size, p.smooth_lo, p.smooth_hi, marks)
    if raw is not None:
        # drawn at this scale the raw output would be a solid grey block hiding everything else
        raw_line.remove()
        # said under the axes, off the data
        ax.set_xlabel(f"time from the before window [s]\nraw output not drawn: 99 % in {raw[0]:.3g} to {raw[1]:+.3g} µg")
    pad = 0.15 * (hi - lo or 1.0)
    ax.set_ylim(lo - pad, hi + pad)
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{title_prefix}{axis}: {r.verdict}\nΔ {signed_g(r.difference_g)}, expected {signed_g(r.expected_g)}",
                 fontsize=9)


def signed_g(v: float | None) -> str:
    """A panel title's value with its sign and a unit that shows it: a second-order increment of 9.4e-11 g
    is "-0.09402 ng", not "-0.000 µg"."""
    if v is None:
        return "—"
    return ("+" if v >= 0 else "") + fmt_g(v)


RAW_BAND_MAX = 2.0  # the raw output is drawn where its central 99 % spans at most this many steps


def series_limits(raw, smooth, marks) -> tuple[float, float, tuple[float, float] | None]:
    """(low, high, raw_range_or_None) of a time-series panel: the raw output's central 99 % and the marks
    (0, the difference, the expected step); but a step far below the raw noise (a 0.25 µg rung under
    ±50 µg of 200 Hz samples) would be a flat line in a band of noise, so then the scale follows the
    smoothing sequence and the marks, and the raw range is returned for the panel to name instead. So
    too where the raw band is more than twice the marks' span: a 20 µg rung under ±60 µg is a sliver in
    the band, read off neither the step nor the noise."""
    raw, smooth = np.asarray(raw, float), np.asarray(smooth, float)
    lo, hi = (np.percentile(raw, PERCENTILES) if raw.size > 10 else (raw.min(), raw.max()))
    return limits(float(lo), float(hi), raw.size, float(smooth.min()), float(smooth.max()), marks)


def limits(lo: float, hi: float, size: int, smooth_lo: float, smooth_hi: float, marks
           ) -> tuple[float, float, tuple[float, float] | None]:
    """`series_limits` from what it takes of its arrays: the raw output's percentiles (its min and max
    when it has 10 values or fewer) and count, the smoothing's min and max."""
    slo, shi = min([smooth_lo] + marks), max([smooth_hi] + marks)
    if size > 10 and (hi - lo) > RAW_BAND_MAX * (shi - slo or 1e-12):
        return slo, shi, (lo, hi)
    return min([lo] + marks), max([hi] + marks), None


def _increment_points(an, axis: str, k: float) -> list[tuple]:
    pts = []
    for m in an.measurements:
        r = m.results[axis]
        if axis not in m.planned.axes or r.expected_g is None or r.difference_g is None or r.verdict == "degenerate":
            continue
        sign = math.copysign(1.0, r.expected_g)
        pts.append((abs(r.expected_g) * 1e6, r.difference_g * sign * 1e6, (r.sigma_g or 0.0) * k * 1e6, r.verdict))
    return pts


def increments_figure(an) -> str | None:
    """Observed against expected increment per axis (the verdict): the report's first and largest
    figure, a full-width panel per axis; None when no axis has a point to draw (empty axes would only
    look like a broken figure)."""
    k = an.criterion.k_sigma
    by_axis = {a: _increment_points(an, a, k) for a in AXES if any(a in m.planned.axes for m in an.measurements)}
    axes = [a for a, pts in by_axis.items() if pts]
    if not axes:
        return None
    height = 6.0 if len(axes) == 1 else 5.0
    fig = new_figure((PAGE_IN, height))
    axs = fig.subplots(1, len(axes), squeeze=False)
    handles = {}
    for ax, axis in zip(axs[0], axes):
        pts = by_axis[axis]
        e = np.array([p[0] for p in pts])
        top = float(e.max()) * 1.1
        grid = np.linspace(0, top, 50)
        handles["observed = expected"] = ax.plot(grid, grid, color="0.4", lw=1.0)[0]
        handles[f"{an.criterion.fraction:.0%} criterion"] = ax.plot(grid, an.criterion.fraction * grid, color="k",
                                                                    lw=1.0, ls="--")[0]
        for verdict in sorted({p[3] for p in pts}):
            sel = [p for p in pts if p[3] == verdict]
            colour = VERDICT_COLOURS.get(verdict, "#6a3d9a")
            h = ax.errorbar([p[0] for p in sel], [p[1] for p in sel], yerr=[p[2] for p in sel], fmt="o", ms=6,
                            capsize=3 if len(pts) <= 100 else 0, color=colour,
                            mfc="none" if verdict == "below-noise" else colour)
            handles[verdict] = h
        ax.set_xlim(0, top)
        ax.set_xlabel("|expected increment| [µg]")
        ax.set_ylabel("observed change, along the expected one [µg]" if ax is axs[0, 0] else "")
        ax.set_title(f"{axis} axis (error bars {k:g}σ)")
        ax.grid(True, alpha=0.3)
    # one legend for the figure, beside the panels: it never hides a point
    fig.legend(list(handles.values()), list(handles.keys()), loc="upper right", bbox_to_anchor=(1.0, 0.93),
               frameon=False)
    w, h = fig.get_figwidth(), fig.get_figheight()
    fig.subplots_adjust(left=0.9 / w, right=1 - 2.3 / w, top=1 - 0.45 / h, bottom=0.7 / h, wspace=0.25)
    return png(fig)


def _bound_g(run) -> float:
    """params.bound of the run's procedure copy (the resolution class), default 1 µg as the checker's."""
    try:
        path = run.path / "procedure.yaml"
        doc = load_text(path.read_text(encoding="utf-8"), str(path))  # check's loader: no aliases
        raw = (doc or {}).get("params", {}).get("bound")
        if raw is not None:
            return u.parse_quantity(str(raw), u.ACCELERATION).value / u.STANDARD_GRAVITY
    except Exception:  # noqa: BLE001 — an unreadable bound falls back to the default, said in the title
        pass
    return 1e-6


def map_cases(an) -> list[tuple[tuple, tuple, list]]:
    """The distinct (move in deg per frame, measured axes) of a run, in run order, each with its
    measurements: one effective-angle map each."""
    cases: dict = {}
    for m in an.measurements:
        move = tuple(round(float(m.planned.move_deg.get(f, 0.0)), 12) for f in FRAMES)
        cases.setdefault((move, tuple(m.planned.axes)), []).append(m)
    return [(move, axes, ms) for (move, axes), ms in cases.items()]


def _map_frames(move, ms) -> tuple[str, str]:
    """The two frames to map over: the moved ones first, then the one whose angle varies most."""
    poses = np.array([[float(m.planned.pose_deg.get(f, 0.0)) for f in FRAMES] for m in ms])
    spread = poses.max(axis=0) - poses.min(axis=0)
    moved = [i for i, v in enumerate(move) if v]
    order = sorted(range(3), key=lambda i: (-(i in moved), -spread[i], -i))
    return tuple(FRAMES[i] for i in sorted(order[:2]))


def _pose_labels(an, ms) -> list[tuple[str, tuple[float, float, float]]]:
    """(label, pose in deg) per repeat group among `ms`: its label, else its measurement numbers."""
    ids = {m.planned.id for m in ms}
    out = []
    for g in an.groups:
        mids = [i for i in g.measurement_ids if i in ids]
        if not mids:
            continue
        first = next(m.planned for m in ms if m.planned.id == mids[0])
        nums = f"#{mids[0]}" if len(mids) == 1 else f"#{mids[0]}–#{mids[-1]}"
        verdicts = sorted({g.per_axis[a].verdict for a in g.axes if a in g.per_axis})
        out.append((f"{first.label} ({nums})" if first.label else nums,
                    tuple(float(first.pose_deg.get(f, 0.0)) for f in FRAMES), "/".join(verdicts)))
    return out


def region_figure(geometry, move, axes, ms, an, bound: float):
    """One effective-angle map: over the two frames the measure turns (the third held at the first
    measurement's angle), where this move changes every measured axis by at most the bound, where by
    less than 1 % of it (too little to test), and every measured pose with its label. Returns
    (png, caption), or a sentence saying why the map is left out: when the whole map is inside the
    bound it shows nothing the bound does not already say."""
    frames = _map_frames(move, ms)
    pose0 = np.radians([float(ms[0].planned.pose_deg.get(f, 0.0)) for f in FRAMES])
    mv = np.radians(np.array(move))
    rmap = region_map(geometry, pose0, mv, list(axes), bound, frames, n=361)
    moved = ", ".join(f"{f} by {v * 3600:.3g}″" for f, v in zip(FRAMES, move) if v)
    held = [f for f in FRAMES if f not in frames]
    held_text = f"{held[0]} held at {float(ms[0].planned.pose_deg.get(held[0], 0.0)):.6g}°" if held else ""
    axes_text = ", ".join(axes)
    if rmap.ok.all():
        return (f"No effective-angle map for the move {moved} on {axes_text}: at every angle of {frames[0]} and "
                f"{frames[1]} it changes {axes_text} by at most the bound {fmt_g(bound)}, so the map would be "
                "shaded all over.")
    i, j = FRAMES.index(frames[0]), FRAMES.index(frames[1])
    labels = _pose_labels(an, ms)
    xs = [float(np.degrees(wrap(math.radians(p[i])))) for _, p, _ in labels]
    ys = [float(np.degrees(wrap(math.radians(p[j])))) for _, p, _ in labels]
    window = zoom_window(xs, ys)
    fig = new_figure((PAGE_IN, 7.0 + (ZOOM_IN if window else 0.0)))
    ax = fig.subplots()
    a_deg, b_deg = np.degrees(rmap.a), np.degrees(rmap.b)
    idx = [AXES.index(a) for a in axes]
    floor = 0.01 * bound
    low = np.all(np.abs(rmap.increments[..., idx]) < floor, axis=-1)
    from matplotlib.patches import Patch  # start-up: matplotlib only to draw

    ax.contourf(a_deg, b_deg, rmap.ok.T.astype(float), levels=[0.5, 1.5], colors=["#2ca02c"], alpha=0.35)
    if low.any():
        ax.contourf(a_deg, b_deg, low.T.astype(float), levels=[0.5, 1.5], colors=["0.25"], alpha=0.6)
    ax.plot(xs, ys, "o", ms=8, mfc="none", mec="k", mew=1.6, zorder=5)
    # labels in a column beside the map, each joined to its pose: poses a fraction of a degree apart
    # (a staircase's rungs) would otherwise print their labels over each other
    order = sorted(range(len(labels)), key=lambda k: (-ys[k], xs[k]))
    n = len(labels)
    for rank, k in enumerate(order):
        yf = 0.5 if n == 1 else 0.95 - 0.9 * rank / (n - 1)
        ax.annotate(f"{labels[k][0]}: {frames[0]} {labels[k][1][i]:.4g}°, {frames[1]} {labels[k][1][j]:.4g}° "
                    f"({labels[k][2]})",
                    xy=(xs[k], ys[k]), xycoords="data", xytext=(1.03, yf), textcoords="axes fraction",
                    va="center", fontsize=9, arrowprops={"arrowstyle": "-", "lw": 0.7, "color": "0.35"})
    ax.set_xlim(-180, 180)
    ax.set_ylim(-180, 180)
    ax.set_xticks(range(-180, 181, 45))
    ax.set_yticks(range(-180, 181, 45))
    ax.set_xlabel(f"{frames[0]} [deg]")
    ax.set_ylabel(f"{frames[1]} [deg]")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    handles = [Patch(color="#2ca02c", alpha=0.45, label=f"|Δ{axes_text}| ≤ bound {fmt_g(bound)}")]
    if low.any():
        handles.append(Patch(color="0.25", alpha=0.7, label=f"< 1 % of the bound ({fmt_g(floor)}): too little to test"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, frameon=False)
    w, h = fig.get_figwidth(), fig.get_figheight()
    below = (ZOOM_IN if window else 0.0)
    fig.subplots_adjust(left=0.8 / w, right=1 - 4.6 / w, top=1 - 0.2 / h, bottom=(1.0 + below) / h)
    if window:
        z = fig.add_axes((0.8 / w, 0.55 / h, (w - 0.8 - 4.6) / w, (ZOOM_IN - 1.0) / h), label="zoom")
        _zoom_panel(z, geometry, pose0, mv, idx, bound, (i, j), window, xs, ys, frames)
    dark = " and by less than 1 % of it, too little to test a resolution (dark)" if low.any() else ""
    caption = (f"Where the move {moved} (as measured{', ' + held_text if held_text else ''}) changes "
               f"{axes_text} by no more than the bound {fmt_g(bound)} (green){dark}, over the angles of "
               f"{frames[0]} and {frames[1]}; each measured pose is circled and labelled with its verdict"
               + ("; the poses' neighbourhood enlarged below." if window else "."))
    return png(fig), caption


ZOOM_IN = 4.6  # the height (in) a map's zoom on its poses adds below it
ZOOM_SPAN_MAX = 30.0  # deg: poses within this of each other are shown again in a zoom
ZOOM_APART = 4.0  # deg: ... when two of them are closer than this (a few pixels on the 360° map)


def zoom_window(xs, ys) -> tuple[float, float, float, float] | None:
    """(x0, x1, y0, y1) in deg of a zoom on the measured poses, or None when the map tells them apart
    already: on a 360° map poses a degree apart (a staircase's rungs) are one dot."""
    pts = sorted(set(zip(xs, ys)))
    if len(pts) < 2:
        return None
    span_x, span_y = max(xs) - min(xs), max(ys) - min(ys)
    if max(span_x, span_y) > ZOOM_SPAN_MAX:
        return None
    closest = min(math.hypot(a[0] - b[0], a[1] - b[1]) for k, a in enumerate(pts) for b in pts[k + 1:])
    if closest >= ZOOM_APART:
        return None
    half = 0.5 * max(span_x, span_y) * 1.3 + 0.5  # a square window with a margin around the poses
    cx, cy = 0.5 * (max(xs) + min(xs)), 0.5 * (max(ys) + min(ys))
    return (cx - half, cx + half, cy - half, cy + half)


def _zoom_panel(z, geometry, pose0, mv, idx, bound, ij, window, xs, ys, frames, n: int = 121) -> None:
    """The zoom: the bound's region recomputed on a fine grid over the window, the poses as dots."""
    i, j = ij
    x0, x1, y0, y1 = window
    a, b = np.linspace(x0, x1, n), np.linspace(y0, y1, n)
    poses = np.empty((n, n, 3))
    poses[...] = pose0
    poses[:, :, i] = np.radians(a)[:, None]
    poses[:, :, j] = np.radians(b)[None, :]
    inc = gimbal.increment(geometry, poses, mv)
    ok = np.all(np.abs(inc[..., idx]) <= bound, axis=-1)
    if ok.any():
        z.contourf(a, b, ok.T.astype(float), levels=[0.5, 1.5], colors=["#2ca02c"], alpha=0.35)
    z.plot(xs, ys, "o", ms=8, mfc="none", mec="k", mew=1.6, zorder=5)
    z.set_xlim(x0, x1)
    z.set_ylim(y0, y1)
    z.set_aspect("equal")
    z.grid(True, alpha=0.3)
    z.set_xlabel(f"{frames[0]} [deg] (enlarged)")
    z.set_ylabel(f"{frames[1]} [deg]")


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
    commands = [e for e in ev.of(run.events, ev.COMMAND) if e.get("command") in ("move_to", "move_by")]
    if commands:
        for e in run.events:
            kind = e.get("event")
            if kind == ev.STEP_START and isinstance(e.get("pose_deg"), dict):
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
    fig = new_figure((PAGE_IN, 4.0))
    ax = fig.subplots()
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
    from matplotlib.patches import Patch  # start-up: matplotlib only to draw

    handles, _ = ax.get_legend_handles_labels()
    if t_all:  # the windows' key only where the run has windows (a noise hold or a calibration has none)
        handles += [Patch(color=(0.84, 0.15, 0.16), alpha=0.3, label="before window"),
                    Patch(color=(0.12, 0.47, 0.71), alpha=0.3, label="after window")]
    if any(f.get("t") is not None for f in run.faults):
        from matplotlib.lines import Line2D  # start-up: matplotlib only to draw

        handles.append(Line2D([], [], color="#b71c1c", lw=1.5, ls="--", label="fault"))
    # beside the axes, never on the data (frames at the same angle run along the whole plot)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    w, h = fig.get_figwidth(), fig.get_figheight()
    fig.subplots_adjust(left=0.85 / w, right=1 - 1.9 / w, top=1 - 0.2 / h, bottom=0.65 / h)
    return png(fig)
