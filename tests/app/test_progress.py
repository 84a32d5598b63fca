"""What `tiltlab run` prints while it goes: the terminal's bar and live lines within 80 columns, a plain
progress line at a bounded rate where the output is not a terminal, and `report --open` that says
when it cannot open a browser."""

from __future__ import annotations

import io
import re
import time

import pytest
from rich.console import Console
from runtime_helpers import run_cli, write_procedure

from tiltlab.engine.app import session
from tiltlab.engine.app.progress import BarDisplay, Fanout, LineProgress, fit
from tiltlab.engine.cli.run import PlainObserver
from tiltlab.engine.lang.parser import load_procedure

LONG_TEXT = ("  - start imu\n"
             "  - move outer to 10 deg, middle to 45 deg, inner to 12.5 deg  # a long statement\n"
             "  - measure: step inner by $step, middle by $step, outer by $step\n    axes: [y, z]\n    dwell: 2 s\n"
             "  - home\n")
PARAMS = "{step: 2 arcsec, dwell: 5 s, settle: 1 s, bound: 10 ug}"
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


@pytest.mark.clock
def test_the_bar_and_the_live_lines_fit_80_columns_with_the_eta_whole(tmp_path):
    proc_path = write_procedure(tmp_path, LONG_TEXT, name="a-procedure-with-a-long-name", params=PARAMS)
    proc = load_procedure(proc_path)
    buf = io.StringIO()
    console = Console(file=buf, force_terminal=True, width=80)
    events = PlainObserver(proc, echo=lambda s: None)  # the event lines are not the bar
    with BarDisplay(proc, 40.0, console, events) as obs:
        obs.tick_seconds = 0.0
        result = session.start(str(proc_path), out=tmp_path / "runs", observer=obs, reports=False)
    assert result.status == "completed"
    frames = [ANSI.sub("", line) for line in buf.getvalue().replace("\r", "\n").split("\n")]
    frames = [f for f in frames if f.strip()]
    assert frames and max(len(f) for f in frames) <= 80, max(frames, key=len)
    bars = [f for f in frames if "ETA" in f]
    assert bars and all(re.search(r"\d+% \d:\d\d:\d\d ETA (\d:\d\d:\d\d|-:--:--)$", f.rstrip()) for f in bars), bars[-3:]
    assert any(f.startswith("3/4 measure: step inner") for f in bars)
    assert any(re.match(r"t +\d+\.\d s  outer [+-]\d+\.\d{5}°  middle", f) for f in frames)
    assert any(re.match(r"x [+-]0\.\d{7}  y [+-]0\.\d{7}  z [+-]\d\.\d{7} g  \d+\.\d\d °C  \d+ samples$", f) for f in frames)


def test_fit_cuts_with_an_ellipsis():
    assert fit("abcdef", 4) == "abc…" and fit("abc", 4) == "abc" and fit("abc", 0) == ""


@pytest.mark.clock
def test_off_a_terminal_the_progress_line_comes_at_each_step_and_at_a_bounded_rate(tmp_path):
    # a 6 s wait paced at 2x: 3 s of wall time in one step, with a line every 0.5 s at most
    proc_path = write_procedure(tmp_path, "  - start imu\n  - wait 6 s\n  - home\n", name="w")
    proc = load_procedure(proc_path)
    lines: list[tuple[float, str]] = []
    line = LineProgress(proc, 6.5, echo=lambda s: lines.append((time.perf_counter(), s)))
    line.every_s = 0.5
    t0 = time.perf_counter()
    result = session.start(str(proc_path), out=tmp_path / "runs", observer=Fanout(line), reports=False, pace=2.0)
    wall = time.perf_counter() - t0
    assert result.status == "completed"
    texts = [s for _, s in lines]
    assert [s for s in texts if "start imu" in s or "home" in s]  # each step change is said
    during = [t for t, s in lines if "wait 6 s" in s]
    assert len(during) >= 4  # the long step is not silent ...
    gaps = [b - a for a, b in zip(during, during[1:])]
    assert min(gaps) >= 0.5 - 0.05  # ... nor chatty
    assert len(lines) <= 3 + wall / 0.5 + 1
    assert all(len(s) <= 80 for s in texts)
    assert re.match(r"progress: \d+% step 2/3 \d:\d\d:\d\d/0:00:06 ETA (\d:\d\d:\d\d|-:--:--): wait 6 s$", texts[-3])
    assert re.match(r"progress: 100% step 3/3 .* ETA 0:00:00: completed$", texts[-1])  # the run's end, not the estimate


@pytest.mark.clock
def test_a_piped_run_prints_plain_progress_lines(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 2 s\n  - home\n", name="piped")
    r = run_cli(["run", str(proc), "--out", str(tmp_path / "runs")], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert re.search(r"^progress: 0% step 1/3 0:00:00/0:00:02 ETA -:--:--: start imu$", r.stdout, re.M)
    assert re.search(r"^progress: \d+% step 3/3 .*: home$", r.stdout, re.M)
    assert "\x1b[" not in r.stdout.split("run folder:")[0].split("┏")[0]  # no bar codes in a pipe


def test_report_open_says_when_no_browser_can_be_opened(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 1 s\n", name="open")
    r = run_cli(["run", str(proc), "--out", str(tmp_path / "runs")], cwd=tmp_path)
    run_dir = r.stdout.strip().splitlines()[-1].split("run folder: ")[1]
    import os
    import subprocess
    import sys

    env = dict(os.environ, BROWSER="false", TILTLAB_REPORT_PLOTS="0")
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    rep = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", "report", run_dir, "--open"], cwd=tmp_path,
                         capture_output=True, text=True, env=env, timeout=120)
    assert rep.returncode == 0
    assert "could not open a browser" in rep.stderr and "report.html yourself" in rep.stderr
