"""report.html: self-contained, escaped, and rendered by headless Chromium with its plots visible.

The Chromium test is skipped only where chromium is absent and we are not in CI; in CI (CI=true) a
missing chromium fails it.
"""

from __future__ import annotations

import base64
import io
import re
from pathlib import Path

import chromium
import numpy as np
import pytest

from tiltlab.reports.render.write import write_all
from tiltlab.testing.synthetic_runs import (
    DEFAULT_PROCEDURE,
    SynthMeasurement,
    SynthRun,
    make_run,
)

EVIL = "<script>alert('pwned')</script>"
BORDER = (0x6A, 0x6A, 0x6B)  # img.plot's border colour in reports/render/html.py, to find the plots on screen


def evil_run(tmp_path, **kw) -> Path:
    text = DEFAULT_PROCEDURE.replace("title: Synthetic run for the report tests", f'title: "{EVIL} & <b>bold</b>"')
    ms = [SynthMeasurement(expected_g={"x": e, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i,
                           label=f"{EVIL} label", pose_deg={"outer": 0.0, "middle": 0.0, "inner": 0.01 * i})
          for i, e in enumerate([4e-6, 12e-6])]
    spec = SynthRun(ms, noise_density=0.3e-6, seed=1, procedure_text=text, step_text=f"log \"{EVIL}\"",
                    extra_events=[{"t": 5.0, "event": "log", "step": 2, "line": 7, "message": f"{EVIL} from a log"},
                                  {"t": 6.0, "event": "check", "step": 2, "line": 8, "hard": False, "passed": False,
                                   "text": f"imu.x < 1 {EVIL}", "message": "<img src=x onerror=alert(1)>"}],
                    **kw)
    return make_run(tmp_path / "run", spec)


def test_procedure_text_is_escaped_everywhere(tmp_path):
    run = evil_run(tmp_path)
    write_all(run, plots=False)
    html = (run / "report.html").read_text()
    assert re.search(r"<script", html, re.I) is None
    assert "<img src=x" not in html and "<b>bold</b>" not in html
    assert "&lt;script&gt;alert(&#x27;pwned&#x27;)&lt;/script&gt;" in html
    assert html.count("&lt;script&gt;") >= 4  # title, step text, log, check, procedure source
    assert "&lt;img src=x onerror=alert(1)&gt;" in html


def test_report_is_self_contained(tmp_path):
    run = evil_run(tmp_path)
    write_all(run, plots=True)
    html = (run / "report.html").read_text()
    # nothing to fetch: every src is a data: URI, no stylesheet or script links, a CSP that forbids loads
    srcs = re.findall(r'\bsrc="([^"]*)"', html)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r"<link\b|@import|url\(", html)
    assert re.search(r"https?://", html) is None
    assert "default-src 'none'" in html
    for name in ("plot-increments", "plot-series-1", "plot-series-2", "plot-timeline", "plot-region-1"):
        assert f'id="{name}"' in html
    # every embedded PNG decodes to a picture that is not blank
    import matplotlib.image as mpimg

    for s in srcs:
        img = mpimg.imread(io.BytesIO(base64.b64decode(s.split(",", 1)[1])), format="png")
        assert img.shape[0] > 100 and img.shape[1] > 100 and float(img[..., :3].std()) > 0.02


def test_aborted_run_has_a_banner(tmp_path):
    run = evil_run(tmp_path, cut_after=25.0)
    write_all(run, plots=False)
    html = (run / "report.html").read_text()
    assert 'id="status-banner"' in html and "status: faulted" in html


def _plot_boxes(px: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Rectangles drawn in the border colour: (x0, y0, x1, y1) of each plot on the screenshot."""
    mask = np.all(px[..., :3] == np.array(BORDER, dtype=px.dtype), axis=-1)
    runs: dict[tuple[int, int], list[int]] = {}
    for y in np.nonzero(mask.sum(axis=1) > 60)[0]:
        row = mask[y]
        edges = np.diff(np.concatenate(([0], row.astype(np.int8), [0])))
        for x0, x1 in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
            if x1 - x0 > 60:
                runs.setdefault((int(x0), int(x1)), []).append(int(y))
    boxes = []
    for (x0, x1), ys in runs.items():  # plots of the same width stacked: top and bottom edges alternate
        ys = sorted(ys)
        boxes += [(x0, top, x1, bottom) for top, bottom in zip(ys[0::2], ys[1::2]) if bottom - top > 60]
    return sorted(boxes, key=lambda b: (b[1], b[0]))


def test_chromium_renders_the_report_with_its_plots_and_no_console_messages(tmp_path):
    exe = chromium.require()
    run = evil_run(tmp_path)
    write_all(run, plots=True)
    html = (run / "report.html").read_text()
    n_plots = html.count('class="plot"')
    shot = tmp_path / "shot.png"
    proc = chromium.screenshot(exe, run / "report.html", shot, tmp_path / "profile", width=1200)
    assert shot.exists(), proc.stderr[-2000:]
    # The page has no script, so any console line at all (CSP violation, JS error, failed load) is a fault.
    console = [ln for ln in proc.stderr.splitlines() if ":CONSOLE" in ln]
    assert console == []
    px = chromium.pixels(shot)
    boxes = _plot_boxes(px)
    assert len(boxes) == n_plots, (boxes, n_plots)
    for x0, y0, x1, y1 in boxes:
        inside = px[y0 + 2 : y1 - 1, x0 + 2 : x1 - 1, :3].astype(float)
        assert inside.shape[0] > 100 and inside.shape[1] > 100
        non_white = np.mean(np.any(inside < 245, axis=-1))
        assert inside.std() > 10 and non_white > 0.02, (x0, y0, x1, y1, inside.std(), non_white)
    # and the page itself rendered: the header table's text region is not blank
    assert px[:300, :, :3].std() > 10


def test_repeats_of_one_measure_share_one_figure(tmp_path):
    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r) for r in (1, 2, 3)]
    ms.append(SynthMeasurement(expected_g={"x": 4e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=3))
    run = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2))
    write_all(run, plots=True)
    html = (run / "report.html").read_text()
    assert 'id="plot-series-1"' in html and 'id="plot-series-4"' in html
    assert 'id="plot-series-2"' not in html and 'id="plot-series-3"' not in html
    assert "Measurements #1–#3: step 2, 3 repeats at one pose side by side" in html
    import matplotlib.image as mpimg

    src = re.search(r'id="plot-series-1"><img class="plot" [^>]*src="data:image/png;base64,([^"]*)"', html).group(1)
    img = mpimg.imread(io.BytesIO(base64.b64decode(src)), format="png")
    assert img.shape[1] > 2 * img.shape[0]  # three panels side by side


def test_figures_can_be_switched_off_from_the_environment(tmp_path, monkeypatch):
    run = evil_run(tmp_path)
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    write_all(run)
    assert 'class="plot"' not in (run / "report.html").read_text()
    monkeypatch.delenv("TILTLAB_REPORT_PLOTS")
    write_all(run)
    assert 'class="plot"' in (run / "report.html").read_text()


def test_a_run_with_nothing_testable_says_so_instead_of_empty_axes(tmp_path):
    """The paper's 8-step process measures second-order increments (~1e-10 g): an expected-against-
    observed figure would be empty axes labelled 0..1; the report says why there is none."""
    ms = [SynthMeasurement(expected_g={"x": 9e-11, "y": 0.0, "z": 0.0}, axes=("x",), step=2)]
    run = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2))
    write_all(run, plots=True)
    html = (run / "report.html").read_text()
    assert 'id="plot-increments"' not in html
    assert 'id="plot-increments-note"' in html and "no reading of this run could test the criterion" in html
    assert "second-order" in html  # the axis's line says why
    assert 'id="plot-series-1"' in html  # the time series is still drawn


def test_a_step_far_below_the_raw_noise_is_drawn_at_the_smoothing_scale():
    from tiltlab.reports.render.plots import series_limits

    rng = np.random.default_rng(0)
    raw = rng.normal(0.0, 20.0, 20000)  # µg: 200 Hz samples of the paper station
    smooth = rng.normal(0.0, 0.2, 20000)  # its primary smoothing sequence
    lo, hi, cut = series_limits(raw, smooth, [0.0, 0.3, 0.25])
    assert cut is not None and cut[0] < -40 and cut[1] > 40  # named in the panel instead of drawn
    assert -1.5 < lo < 0 < 0.3 <= hi < 1.5  # the step (0.25 µg) spans a visible part of the axis
    # a step well above the noise keeps the raw output in view, as the paper's Fig. 4/5
    lo, hi, cut = series_limits(raw * 0.05, smooth, [0.0, 9.7, 9.7])
    assert cut is None and lo < -1.0 and hi >= 9.7


def test_every_verdict_has_its_own_colour_in_the_increments_figure():
    from tiltlab.reports.render.plots import VERDICT_COLOURS

    drawn = ("resolved", "unresolved", "inconclusive", "below-noise")  # no-data/degenerate have no point
    assert len({VERDICT_COLOURS[v] for v in drawn}) == len(drawn)


def test_the_header_says_simulated_once_and_names_driver_versions():
    from tiltlab.reports.render.markdown import header_rows

    h = {"station": "paper", "station_title": "Tri-axial turntable (simulated, paper set-up)", "simulated": True,
         "drivers": {"table": {"name": "sim_table.SimTurntable", "version": "1"}, "imu": {"name": "serial", "version": ""}}}
    rows = dict(header_rows(h, "completed"))
    assert rows["Station"].lower().count("simulated") == 1
    assert rows["Drivers"] == "table: sim_table.SimTurntable (version 1), imu: serial"
    h["station_title"] = "Lab station"
    assert dict(header_rows(h, "completed"))["Station"] == "paper — Lab station (simulated)"


def test_panel_titles_show_second_order_increments_in_a_unit_that_shows_them():
    from tiltlab.reports.render.plots import signed_g

    assert signed_g(-9.4018e-11) == "-0.09402 ng" and signed_g(2.6694e-7) == "+0.2669 µg"
    assert signed_g(None) == "—"


def test_frames_at_the_same_angle_stay_visible_in_the_pose_timeline():
    from tiltlab.reports.render.plots import FRAME_STYLES, FRAMES

    assert len({str(FRAME_STYLES[f]) for f in FRAMES}) == 3  # a solid line under another stays visible


def test_the_criterion_is_in_words_with_the_statistics_typeset_behind_a_details_element(tmp_path):
    """Issue 15 item 4: one dense line, and `sigma_diff^2 = sigma_before^2 + sigma_after^2` as plain text."""
    ms = [SynthMeasurement(expected_g={"x": e, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i)
          for i, e in enumerate([4e-6, 20e-6])]
    run = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=3))
    write_all(run, plots=False)
    html = (run / "report.html").read_text()
    crit = html.split('id="criterion"', 1)[1].split("</div>", 1)[0]
    words, stats = crit.split('<details class="stats"', 1)
    assert "sigma_diff" not in html and "sigma_before^2" not in html
    assert "at least 50% of the change the model expects" in words and "For example, measurement #" in words
    assert "standard error of a measured change was" in words
    assert "<math" not in words and stats.count("<math") >= 5 and "<msubsup>" in stats
    md = (run / "report.md").read_text()
    assert "σ² = ∫₀^∞ S(f)·|H(f)|² df" in md and "σ_w² = σ_b² + σ_a²" in md and "sigma_diff" not in md


def test_ratio_ranges_the_paper_layouts_sign_and_a_resumed_runs_status_are_printed_plainly():
    from tiltlab.reports.render.markdown import header_rows, ratio_range

    assert ratio_range(-0.1612, -0.1609) == "−0.161"  # not "-0.161–-0.161"
    assert ratio_range(-0.235, 0.098) == "−0.235 to +0.098"
    assert ratio_range(None, None) == "—"
    rows = dict(header_rows({"resumed": True}, "completed"))
    assert rows["Status"].startswith("completed (resumed")
    assert dict(header_rows({"resumed": False}, "completed"))["Status"] == "completed"


def test_the_paper_layout_says_its_sign_next_to_the_numbers(tmp_path):
    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r) for r in (1, 2)]
    run = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2))
    write_all(run, plots=False)
    html = (run / "report.html").read_text()
    md = (run / "report.md").read_text()
    assert "In the paper's layout" in html  # a group of two repeats
    assert "g_x difference (before − after)</th>" in html
    assert "g_x difference (before − after) |" in md


def _capture_figures(monkeypatch):
    """The figures plots.py draws, kept open (drawn, not encoded) to look at their artists."""
    from tiltlab.reports.render import plots

    figs = []
    monkeypatch.setattr(plots, "png", lambda fig: (figs.append(fig), fig.canvas.draw(), "png")[2])
    return figs


def test_the_pose_timeline_and_verdict_legends_sit_off_the_data(tmp_path, monkeypatch):
    from tiltlab.reports.analysis.run import analyse_run
    from tiltlab.reports.render import canvas, plots

    ms = [SynthMeasurement(expected_g={"x": e, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i)
          for i, e in enumerate([4e-6, 12e-6])]
    run_dir = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=1))
    run, samples, an, station = analyse_run(run_dir)
    figs = _capture_figures(monkeypatch)
    with canvas.rc_context():
        plots.timeline_figure(run, an)
        plots.increments_figure(an)
    for fig in figs:
        renderer = fig.canvas.get_renderer()
        legends = [ax.get_legend() for ax in fig.axes if ax.get_legend()] + list(fig.legends)
        assert legends
        for leg in legends:
            lb = leg.get_window_extent(renderer)
            for ax in fig.axes:
                assert not lb.overlaps(ax.get_window_extent(renderer)), "a legend on the data"
        assert canvas.min_font_px(fig) >= 10


def test_every_measured_pose_is_labelled_on_its_map_and_a_map_that_says_nothing_is_left_out(tmp_path):
    from tiltlab.reports.analysis.run import analyse_run
    from tiltlab.reports.render import plots

    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r,
                           label="rung") for r in (1, 2)]
    ms.append(SynthMeasurement(expected_g={"x": 4e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=3,
                               pose_deg={"outer": 0.0, "middle": 80.0, "inner": 0.0}))
    run_dir = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=1))
    run, samples, an, station = analyse_run(run_dir)
    ((move, axes, group),) = plots.map_cases(an)
    labels = plots._pose_labels(an, group)
    assert [lab for lab, _, _ in labels] == ["rung (#1–#2)", "#3"]  # one per pose, repeats together
    assert all(verdict for _, _, verdict in labels)
    png, caption = plots.region_figure(station.geometry, move, axes, group, an, 1e-6)
    assert caption.count(".") == 1 and "each measured pose is circled and labelled with its verdict" in caption
    note = plots.region_figure(station.geometry, move, axes, group, an, 1e-3)  # 1 mg: the whole map inside the bound
    assert isinstance(note, str) and note.startswith("No effective-angle map") and "shaded all over" in note


def test_a_group_of_many_repeats_draws_its_first_and_last_three_and_says_so(tmp_path):
    from tiltlab.reports.render.plots import SERIES_COLS, SERIES_MAX_REPEATS

    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r)
          for r in range(1, 9)]
    run = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2, dwell=3.0))
    write_all(run, plots=True)
    html = (run / "report.html").read_text()
    assert (SERIES_COLS, SERIES_MAX_REPEATS) == (3, 6)
    assert ("Measurements #1–#8: step 2, 8 repeats at one pose side by side (as the paper&#x27;s Fig. 4/5). Drawn: "
            "repeats 1–3 (#1–#3) and 6–8 (#6–#8); the other 2 are in the tables.") in html
    import matplotlib.image as mpimg

    src = re.search(r'id="plot-series-1"><img class="plot" [^>]*src="data:image/png;base64,([^"]*)"', html).group(1)
    img = mpimg.imread(io.BytesIO(base64.b64decode(src)), format="png")
    assert 600 < img.shape[0] < 800 and img.shape[1] == 1150  # two rows of panels (3.3 in each), not three
    assert html.count("<tr><td>") >= 8  # every repeat is still in the tables


@pytest.mark.parametrize("keys, title", [
    ({"measurements": [1]}, "Resolution test report: p"),
    ({"calibration": {"a": 1}}, "Calibration report: p"),
    ({"noise": {"x": {}}}, "Noise (Allan deviation) report: p"),
    ({"measurements": [1], "noise": {"x": {}}}, "Resolution test and noise (Allan deviation) report: p"),
    ({"measurements": [1], "calibration": {"a": 1}, "noise": {"x": {}}},
     "Resolution test, calibration and noise (Allan deviation) report: p"),
    ({"measurements": [], "noise": {}}, "Run report: p"),
])
def test_the_title_says_what_the_run_measured(keys, title):
    """A calibration or a noise run is not titled a resolution test (both reports read report_title)."""
    from tiltlab.reports.render.markdown import report_title

    assert report_title({"header": {"procedure": "p"}, **keys}) == title


def test_both_reports_carry_the_title(tmp_path):
    from tiltlab.reports.render.markdown import report_title

    run = make_run(tmp_path / "run", SynthRun([SynthMeasurement(expected_g={"x": 4e-6, "y": 0.0, "z": 0.0}, axes=("x",))]))
    result = write_all(run, plots=False)
    title = report_title(result)
    assert title.startswith("Resolution test report: ")
    assert (run / "report.md").read_text(encoding="utf-8").startswith(f"# {title}\n")
    assert f"<title>{title}</title>" in (run / "report.html").read_text(encoding="utf-8")
