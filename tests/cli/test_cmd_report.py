"""`tiltlab report RUN_DIR [--format html|md|json] [--open] [--operator NAME]`, through the real CLI."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run


def tiltlab(*args, env=None):
    e = dict(os.environ, **(env or {}))
    return subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", *map(str, args)],
                          capture_output=True, text=True, timeout=120, env=e)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    ms = [SynthMeasurement(expected_g={"x": e, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i)
          for i, e in enumerate([4e-6, 12e-6])]
    return make_run(tmp_path_factory.mktemp("r") / "run", SynthRun(ms, noise_density=0.3e-6, seed=3))


def test_json_format_prints_result_json(run_dir):
    p = tiltlab("report", run_dir, "--format", "json", "--operator", "Q. A. Lead", "--no-plots")
    assert p.returncode == 0, p.stderr
    printed = json.loads(p.stdout)
    assert printed == json.loads((run_dir / "result.json").read_text())
    assert printed["header"]["operator"] == "Q. A. Lead"
    assert printed["resolution"]["x"]["upper_g"] == pytest.approx(12e-6)


def test_md_format_prints_the_markdown_report(run_dir):
    p = tiltlab("report", run_dir, "--format", "md", "--no-plots", env={"TILTLAB_OPERATOR": "env op"})
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("# Resolution test report: synthetic")
    assert "| Operator | env op |" in p.stdout


def test_default_writes_all_three_and_prints_the_html_path(run_dir):
    for f in ("result.json", "report.md", "report.html"):
        (run_dir / f).unlink(missing_ok=True)
    p = tiltlab("report", run_dir, env={"TILTLAB_REPORT_PLOTS": "1"})
    assert p.returncode == 0, p.stderr
    assert Path(p.stdout.strip()) == run_dir / "report.html"
    assert all((run_dir / f).stat().st_size > 0 for f in ("result.json", "report.md", "report.html"))
    assert 'id="plot-increments"' in (run_dir / "report.html").read_text()


def test_an_aborted_run_reports_with_a_note(tmp_path):
    ms = [SynthMeasurement(expected_g={"x": 12e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2 + i) for i in range(3)]
    run = make_run(tmp_path / "run", SynthRun(ms, seed=4, cut_after=30.0))
    p = tiltlab("report", run, "--format", "json", "--no-plots")
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["status"] == "faulted" and len(result["measurements"]) == 1
    assert "status is faulted" in p.stderr


@pytest.mark.parametrize("make, message", [
    (lambda t: t / "nope", "no such directory"),
    (lambda t: t, "not a run folder (it has no journal.jsonl)"),
    (lambda t: (t / "f.txt").write_text("x") and t / "f.txt", "not a directory"),
])
def test_bad_run_dir_is_a_clear_error_without_traceback(tmp_path, make, message):
    p = tiltlab("report", make(tmp_path))
    assert p.returncode == 1
    assert message in p.stderr and "Traceback" not in p.stderr


def test_corrupt_samples_are_a_clear_error(tmp_path):
    ms = [SynthMeasurement(expected_g={"x": 12e-6, "y": 0.0, "z": 0.0}, axes=("x",))]
    run = make_run(tmp_path / "run", SynthRun(ms, seed=5))
    (run / "samples.rec").write_bytes(b"TILTLAB SAMPLES v9\n" + (run / "samples.rec").read_bytes()[19:])
    p = tiltlab("report", run)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert "samples.rec: 'TILTLAB SAMPLES v9' is a newer sample format than this tiltlab reads (v1, v2)" in p.stderr
    # an older folder's samples.csv: the bad line is named
    run = make_run(tmp_path / "old", SynthRun(ms, seed=5, sample_format="csv"))
    lines = (run / "samples.csv").read_text().splitlines()
    lines[10] = "garbage,row"
    (run / "samples.csv").write_text("\n".join(lines) + "\n")
    p = tiltlab("report", run)
    assert p.returncode == 1 and "samples.csv:11" in p.stderr and "Traceback" not in p.stderr


def test_usage_error_exits_2():
    p = tiltlab("report", "--format", "pdf", ".")
    assert p.returncode == 2


# ------------------------------------------------------------------ on real runs of the runtime

DATA = Path(__file__).parents[1] / "data"


def test_a_real_aborted_run_is_reported_as_such(tmp_path):
    """The runtime calls write_all at the end of every run; an assert stops this one after one measurement."""
    from tiltlab.engine.app import session

    res = session.start(str(DATA / "procedures" / "abort-after-one.yaml"), out=str(tmp_path), seed=2)
    run = Path(res.run_dir)
    result = json.loads((run / "result.json").read_text())  # written by the runtime's call
    assert result["status"] == "aborted" and "forced stop for the report test" in result["reason"]
    assert len(result["measurements"]) == 1 and result["measurements"][0]["resolved"] == {"x": True}
    assert result["faults"][0]["source"] == "assert"
    assert ("The assertion failed: line 14, forced stop for the report test. The failed assertion stopped the run."
            in result["summary"])
    assert result["header"]["seed"] == 2 and result["header"]["simulated"] is True
    # the reports count the same samples in each window as the runtime did (inclusive [t0, t1])
    windows = [json.loads(ln) for ln in (run / "journal.jsonl").read_text().splitlines() if '"event": "window"' in ln]
    m = result["measurements"][0]
    assert [w["n"] for w in windows[:2]] == [m["windows"]["before"]["n"], m["windows"]["after"]["n"]] == [1001, 1001]
    assert m["windows"]["before"]["missing"] == 0
    html = (run / "report.html").read_text()
    assert "This run did not complete (status: aborted)" in html
    # and `tiltlab report` regenerates the same verdicts
    p = tiltlab("report", run, "--format", "json", "--no-plots")
    again = json.loads(p.stdout)
    assert again["measurements"] == result["measurements"] and again["status"] == "aborted"


def test_a_killed_run_without_run_end_is_incomplete(tmp_path):
    from tiltlab.engine.app import session

    res = session.start(str(DATA / "procedures" / "abort-after-one.yaml"), out=str(tmp_path), seed=3, reports=False)
    run = Path(res.run_dir)
    lines = (run / "journal.jsonl").read_text().splitlines()
    cut = next(i for i, ln in enumerate(lines) if '"event": "check"' in ln)
    (run / "journal.jsonl").write_text("\n".join(lines[:cut]) + "\n" + lines[cut][:25])  # killed mid-line
    p = tiltlab("report", run, "--format", "json", "--no-plots")
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout)
    assert result["status"] == "incomplete" and len(result["measurements"]) == 1
    assert any("incomplete" in n for n in result["notes"])
    assert "did NOT complete" in next(ln for ln in result["summary"] if "complete" in ln)


def test_a_resumed_run_counts_the_rerun_measurements_once(tmp_path):
    """Kill a staircase inside its loop step (journal cut after two measurements), report, resume: the
    step is re-run, the cut measurements are superseded, and the samples read are all of them (the
    resumed segment appends to samples.rec)."""
    from tiltlab.engine.app import session

    res = session.start(str(DATA / "procedures" / "staircase-10ug.yaml"), out=str(tmp_path), seed=5, reports=False)
    run = Path(res.run_dir)
    lines = (run / "journal.jsonl").read_text().splitlines()
    meas = [i for i, ln in enumerate(lines) if '"event": "measurement"' in ln]
    (run / "journal.jsonl").write_text("\n".join(lines[: meas[1] + 1]) + "\n")
    from tiltlab.reports.analysis import samples as S

    cut = json.loads(tiltlab("report", run, "--format", "json", "--no-plots").stdout)
    assert cut["status"] == "incomplete" and len(cut["measurements"]) == 2
    session.resume(run, reports=False)
    p = tiltlab("report", run, "--format", "json", "--no-plots")
    result = json.loads(p.stdout)
    assert result["status"] == "completed" and result["header"]["resumed"] is True
    assert [m["id"] for m in result["measurements"]] == [3, 4, 5, 6]  # ids from 1: the re-run goes on from 3
    assert result["samples"]["count"] == S.read(run / "samples.rec").shape[0] > cut["samples"]["count"]
    r = result["resolution"]["x"]
    assert r["lower_g"] == pytest.approx(9e-6) and r["upper_g"] == pytest.approx(11e-6)


def test_a_run_without_measurements_reports_its_sample_windows(tmp_path):
    from tiltlab.engine.app import session

    res = session.start(str(DATA / "procedures" / "sample-windows.yaml"), out=str(tmp_path), seed=1)
    run = Path(res.run_dir)
    result = json.loads((run / "result.json").read_text())  # the runtime's own call of write_all
    assert result["status"] == "completed" and result["measurements"] == [] and result["resolution_g"] == {}
    assert "no measure step" in result["summary"][0]
    level, tilted = result["sampled_windows"]
    assert (level["name"], tilted["name"]) == ("level", "tilted") and level["n"] == tilted["n"] == 601
    # gravity-vector output (0, 0, -g) on the paper's chain: level reads z = -1 g, inner at 90 deg x = +1 g
    assert level["mean_g"]["z"] == pytest.approx(-1.0, abs=2e-4) and tilted["mean_g"]["x"] == pytest.approx(1.0, abs=2e-4)
    md = (run / "report.md").read_text()
    assert "## Sampled windows" in md and "## Resolution per axis" not in md and "## Measurements" not in md


def test_the_pose_timeline_follows_the_move_commands(tmp_path):
    from tiltlab.engine.app import session
    from tiltlab.reports.analysis.journal import read_run
    from tiltlab.reports.render.plots import pose_timeline

    res = session.start(str(DATA / "procedures" / "staircase-10ug.yaml"), out=str(tmp_path), seed=1, reports=False)
    t, inner = pose_timeline(read_run(res.run_dir))["inner"]
    assert t == sorted(t)
    assert inner.count(5.0) == 4  # the four slews out of the staircase loop
    # the measure steps k · 10 µrad on the setpoint, k = 0.5, 0.9, 1.1, 2
    steps = [b - a for a, b in zip(inner, inner[1:]) if 0 < b - a < 0.01]
    assert steps == pytest.approx([k * math.degrees(1e-5) for k in (0.5, 0.9, 1.1, 2.0)], rel=1e-9)


def test_a_failed_expect_of_a_real_run_is_in_the_summary(tmp_path):
    """review-c1 #4: the run goes on after a failed `expect` (exit 0), and the report's Summary says so."""
    from tiltlab.engine.app import session

    text = (DATA / "procedures" / "abort-after-one.yaml").read_text()
    text = text.replace('  - assert imu.x > 1 g, "forced stop for the report test"\n',
                        '  - expect imu.z < -0.9 g, "z should point down"\n'
                        '  - expect imu.y > 0.5 g, "y should be positive"\n')
    text = text.replace("station: ../stations/", f"station: {DATA / 'stations'}/")
    proc = tmp_path / "expects.yaml"
    proc.write_text(text)
    res = session.start(str(proc), out=str(tmp_path / "runs"), seed=2)
    result = json.loads((Path(res.run_dir) / "result.json").read_text())
    assert result["status"] == "completed"
    assert "1 of 2 expectations failed: line 15, y should be positive." in result["summary"]
    assert "1 of 2 expectations failed: line 15, y should be positive." in (Path(res.run_dir) / "report.md").read_text()
