"""What a reader reads off the figures (issue 27, item 10): the Allan plot's y axis labelled often enough
to read a 0.2 µg floor, the pose timeline's legend naming only the windows the run has, and captions
without the Markdown backticks of their source text."""

from __future__ import annotations

import re
from html import unescape
from pathlib import Path

from tiltlab.reports.analysis.run import analyse_run
from tiltlab.reports.render import canvas, plots
from tiltlab.reports.render.write import write_all
from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run

ROOT = Path(__file__).resolve().parents[2]


def _capture(monkeypatch):
    figs = []
    monkeypatch.setattr(plots, "png", lambda fig: (figs.append(fig), fig.canvas.draw(), "png")[2])
    return figs


def _noise_run(tmp_path: Path) -> Path:
    from tiltlab.engine.app import session

    text = (ROOT / "procedures" / "noise-allan.yaml").read_text(encoding="utf-8")
    text = text.replace("station: stations/paper.yaml", f"station: {ROOT / 'procedures/stations/paper.yaml'}")
    proc = tmp_path / "noise.yaml"
    proc.write_text(text.replace("hold: 8 h", "hold: 10 min"), encoding="utf-8")
    session.start(str(proc), out=str(tmp_path / "runs"), seed=1, reports=False)
    # runs/ holds the run history (tiltlab.sqlite) beside the run folder, in no set order
    return next(p for p in (tmp_path / "runs").iterdir() if p.is_dir())


def test_the_allan_axis_is_labelled_between_its_decades(tmp_path, monkeypatch):
    run_dir = _noise_run(tmp_path)
    result = write_all(run_dir, plots=False)
    figs = _capture(monkeypatch)
    with canvas.rc_context():
        plots.adev_figure(result["noise"])
    (fig,) = figs
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    shown = [t for t in ax.yaxis.get_majorticklabels() + ax.yaxis.get_minorticklabels()
             if t.get_text() and lo <= t.get_position()[1] <= hi]
    values = sorted(t.get_position()[1] for t in shown)
    assert len(values) >= 5, [t.get_text() for t in shown]
    floor = min(min(n["adev_g"]) for n in result["noise"].values()) * 1e6
    # a label within a factor 2.5 of the floor on each side: the floor can be read off the axis
    assert any(floor / 2.5 <= v <= floor for v in values) and any(floor <= v <= floor * 2.5 for v in values), \
        (floor, values)


def _timeline_labels(run_dir: Path, monkeypatch) -> list[str]:
    run, samples, an, station = analyse_run(run_dir)
    figs = _capture(monkeypatch)
    with canvas.rc_context():
        plots.timeline_figure(run, an)
    (fig,) = figs
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def test_the_pose_timeline_names_only_the_windows_the_run_has(tmp_path, monkeypatch):
    labels = _timeline_labels(_noise_run(tmp_path), monkeypatch)
    assert "before window" not in labels and "after window" not in labels
    ms = [SynthMeasurement(expected_g={"x": 12e-6, "y": 0.0, "z": 0.0}, axes=("x",))]
    labels = _timeline_labels(make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=1)), monkeypatch)
    assert "before window" in labels and "after window" in labels


def test_no_caption_shows_markdown_backticks(tmp_path):
    run_dir = _noise_run(tmp_path)
    write_all(run_dir, plots=True)
    html = (run_dir / "report.html").read_text(encoding="utf-8")
    captions = [unescape(re.sub(r"<[^>]+>", "", c)) for c in re.findall(r"<figcaption>(.*?)</figcaption>", html, re.S)]
    assert captions and not [c for c in captions if "`" in c]
    assert "<code>noise</code>" in html
    # the timeline's caption does not speak of windows the run has none of
    assert not [c for c in captions if "window" in c and c.startswith("The angle commanded")]


def test_a_20_ug_step_under_60_ug_of_raw_noise_is_drawn_at_the_steps_scale():
    """The 20 µg rung's panels drew the raw ±60 µg of 200 Hz samples, the step a sliver in it."""
    import numpy as np

    from tiltlab.reports.render.plots import series_limits

    rng = np.random.default_rng(1)
    raw = rng.normal(0.0, 23.0, 20000)  # µg: ±60 µg in its central 99 %
    smooth = rng.normal(0.0, 0.3, 20000)
    lo, hi, cut = series_limits(raw, smooth, [0.0, 19.8, 20.0])
    assert cut is not None and cut[0] < -50 and cut[1] > 50
    assert (hi - lo) < 30  # the step fills most of the axis


def test_poses_a_few_degrees_apart_are_told_apart_in_a_zoom_of_the_map(tmp_path, monkeypatch):
    """The triaxial staircase's four x, y rungs (middle 91° to 94°) were one dot on a 360° map."""
    import numpy as np

    middles = [90.976557, 91.567612, 92.454530, 93.934145]
    ms = [SynthMeasurement(expected_g={"x": -e, "y": e, "z": 0.0}, axes=("x", "y"), step=3 + 2 * k,
                           pose_deg={"outer": 0.0, "middle": mid, "inner": 0.0},
                           move_deg={"inner": 60 / 3600, "middle": 60 / 3600}, label=f"rung {k}")
          for k, (mid, e) in enumerate(zip(middles, [5e-6, 8e-6, 12.5e-6, 20e-6]))]
    run_dir = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=1))
    run, samples, an, station = analyse_run(run_dir)
    ((move, axes, group),) = plots.map_cases(an)
    figs = _capture(monkeypatch)
    with canvas.rc_context():
        _png, caption = plots.region_figure(station.geometry, move, axes, group, an, 24e-6)
    (fig,) = figs
    renderer = fig.canvas.get_renderer()
    zoom = [ax for ax in fig.axes if ax.get_label() == "zoom"]
    assert len(zoom) == 1 and "the poses' neighbourhood enlarged below" in caption
    (z,) = zoom
    dots = [line for line in z.get_lines() if line.get_marker() == "o"]
    px = z.transData.transform(np.column_stack([dots[0].get_xdata(), dots[0].get_ydata()]))
    gaps = [float(np.hypot(*(px[k + 1] - px[k]))) for k in range(len(px) - 1)]
    assert len(px) == 4 and min(gaps) >= 12, gaps  # four dots, each clear of the next
    main = next(ax for ax in fig.axes if ax.get_label() != "zoom")
    assert not z.get_window_extent(renderer).overlaps(main.get_window_extent(renderer))
