"""`tiltlab run`, `tiltlab resume` and `tiltlab test` as a user types them."""

from __future__ import annotations

import io
import shutil

import numpy as np
import pytest
from runtime_helpers import (
    REPO,
    events,
    only_run_dir,
    run_cli,
    samples,
    write_procedure,
)

from tiltlab.engine.app import session
from tiltlab.engine.cli.run import RichObserver


@pytest.fixture(autouse=True)
def _no_plots(monkeypatch):  # the reports' figures are not what these tests are about (and cost ~0.7 s a
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")  # run; tests/test_html_report.py checks them)


SHORT = ("  - start imu\n"
         "  - move middle to 45 deg\n"
         "  - measure: step middle by $step\n    axes: [y, z]\n    dwell: 2 s\n"
         "  - home\n")
# a 2-arcsec step at 45 deg gives ~6.9 ug: inside the checker's bound only with a 10 ug class
PARAMS = "{step: 2 arcsec, dwell: 5 s, settle: 1 s, bound: 10 ug}"


def test_the_readme_quick_start_runs_the_paper_procedure(tmp_path, monkeypatch):
    monkeypatch.delenv("TILTLAB_REPORT_PLOTS")  # as the README's reader runs it: with the figures
    shutil.copytree(REPO / "procedures", tmp_path / "procedures")
    r = run_cli(["run", "procedures/paper-triaxial-8step.yaml"], cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    run_dir = only_run_dir(tmp_path / "runs")  # the default --out is ./runs
    assert run_dir.name.endswith("-paper-triaxial-8step")
    assert f"run folder: {run_dir.relative_to(tmp_path)}" in r.stdout or f"run folder: {run_dir}" in r.stdout
    for line in ("step 8/8: home", "completed", "measurements"):
        assert line in r.stdout
    for name in ("procedure.yaml", "station.yaml", "journal.jsonl", "samples.rec", "result.json", "report.md",
                 "report.html"):
        assert (run_dir / name).is_file(), name


def test_a_file_with_errors_is_refused_and_nothing_runs(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n  - move iner to 10 deg\n")
    out = tmp_path / "runs"
    r = run_cli(["run", str(proc), "--out", str(out)], cwd=tmp_path)
    assert r.returncode == 1
    assert f"{proc}:9:10:" in r.stderr and "iner" in r.stderr and "inner" in r.stderr  # file:line:col, a hint
    assert "Traceback" not in r.stderr
    assert not out.exists() or not any(out.iterdir())


def test_run_prints_plain_progress_a_summary_and_the_folder(tmp_path):
    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    r = run_cli(["run", str(proc), "--out", str(tmp_path / "runs"), "--seed", "7", "--operator", "A. Tester"],
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    run_dir = only_run_dir(tmp_path / "runs")
    assert [ln for ln in r.stdout.splitlines() if ln.startswith("step ")] == [
        "step 1/4: start imu", "step 2/4: move middle to 45 deg", "step 3/4: measure: step middle by $step (2 arcsec)",
        "step 4/4: home"]
    assert "measurement 1 (repeat 1): y:" in r.stdout
    assert r.stdout.rstrip().endswith(f"run folder: {run_dir}")
    start = events(run_dir, "run_start")[0]
    assert start["seed"] == 7 and start["operator"] == "A. Tester"


def test_the_same_seed_gives_the_same_samples(tmp_path):
    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    a = session.start(str(proc), out=tmp_path / "a", seed=5, reports=False)
    b = session.start(str(proc), out=tmp_path / "b", seed=5, reports=False)
    c = session.start(str(proc), out=tmp_path / "c", seed=6, reports=False)
    sa, sb, sc = samples(a.run_dir), samples(b.run_dir), samples(c.run_dir)
    assert np.array_equal(sa["az"], sb["az"])
    assert not np.array_equal(sa["az"], sc["az"])


def test_resume_of_a_completed_run_has_nothing_to_do(tmp_path):
    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    result = session.start(str(proc), out=tmp_path / "runs", reports=False)
    r = run_cli(["resume", str(result.run_dir)], cwd=tmp_path)
    assert r.returncode == 0 and "already completed" in r.stdout
    assert len(events(result.run_dir, "run_start")) == 1


def test_resume_of_a_folder_that_is_not_a_run_is_an_error(tmp_path):
    r = run_cli(["resume", str(tmp_path)], cwd=tmp_path)
    assert r.returncode == 1 and "not a run folder" in r.stderr and "Traceback" not in r.stderr


def test_tiltlab_test_reports_expect_and_assert_per_step(tmp_path):
    good = write_procedure(tmp_path, "  - start imu\n  - move middle to 90 deg\n"
                                     "  - expect abs(table.middle - 90 deg) < 1 arcsec\n"
                                     "  - wait 1 s\n  - assert imu.y < -0.99 g, \"y points down at middle 90 deg\"\n",
                           name="good")
    r = run_cli(["test", str(good)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2/2 checks passed; PASS" in r.stdout
    bad = write_procedure(tmp_path, "  - start imu\n  - move middle to 90 deg\n"
                                    "  - expect imu.z < -0.99 g, \"z still down\"\n  - wait 1 s\n", name="bad")
    r = run_cli(["test", str(bad)], cwd=tmp_path)
    assert r.returncode == 1
    assert "FAIL" in r.stdout and f"{bad}:10: expect failed: imu.z < -0.99 g (z still down)" in r.stdout
    assert not (tmp_path / "runs").exists()  # test leaves no run folder behind unless --out


def test_tiltlab_test_names_the_step_that_faulted(tmp_path):
    """Issue 9 item 14: the step under way when the run faulted was shown as "not reached"."""
    proc = write_procedure(tmp_path, "  - start imu\n  - expect table.middle < 1 deg\n  - move middle to 20 deg\n",
                           name="trip", interlocks='["table.middle < 10 deg"]')
    r = run_cli(["test", str(proc)], cwd=tmp_path)
    assert r.returncode == 1
    row = next(line for line in r.stdout.splitlines() if "move middle to 20 deg" in line)
    assert "FAULTED" in row and "not reached" not in r.stdout, r.stdout
    assert "run faulted: interlock tripped: table.middle < 10 deg" in r.stdout


@pytest.mark.clock
def test_the_terminal_display_shows_progress_and_the_live_line(tmp_path):
    from rich.console import Console

    from tiltlab.engine.lang.parser import load_procedure

    proc_path = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    proc = load_procedure(proc_path)
    buf = io.StringIO()
    console = Console(file=buf, force_terminal=True, width=160)
    with RichObserver(proc, 20.0, console) as obs:
        obs.tick_seconds = 0.0
        result = session.start(str(proc_path), out=tmp_path / "runs", observer=obs, reports=False)
    assert result.status == "completed"
    text = buf.getvalue()
    assert "step 3/4: measure" in text and "ETA" in text
    assert "middle" in text and " g " in text and "samples" in text  # pose and the latest sample


def test_an_output_folder_that_cannot_be_made_is_a_message_not_a_traceback(tmp_path):
    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    (tmp_path / "file").write_text("")
    r = run_cli(["run", str(proc), "--out", str(tmp_path / "file" / "runs")], cwd=tmp_path)
    assert r.returncode == 1 and "Not a directory" in r.stderr and "Traceback" not in r.stderr


def test_sigusr1_pauses_at_the_step_boundary_and_sigusr2_continues(tmp_path):
    import signal

    from runtime_helpers import journal_lines, start_cli, wait_for, wait_for_run_folder

    proc = write_procedure(tmp_path, "  - start imu\n  - wait 8 s\n  - wait 1 s\n", name="pause")
    out = tmp_path / "runs"
    p = start_cli(["run", str(proc), "--out", str(out), "--pace", "10"], cwd=tmp_path)
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: any(e["event"] == "step_start" and e["step"] == 2 for e in journal_lines(run_dir)), what="step 2")
        p.send_signal(signal.SIGUSR1)
        wait_for(lambda: any(e["event"] == "state" and e["to"] == "paused" for e in journal_lines(run_dir)), what="pause")
        ev = journal_lines(run_dir)
        assert [e["step"] for e in ev if e["event"] == "step_end"] == [1, 2]  # paused after the step, not in it
        p.send_signal(signal.SIGUSR2)
        stdout, stderr = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == 0, stderr
    assert "state: running -> paused" in stdout and "state: paused -> running" in stdout
    states = [(e["from"], e["to"]) for e in events(run_dir, "state")]
    assert states == [("idle", "running"), ("running", "paused"), ("paused", "running"), ("running", "completed")]


def test_resume_refuses_a_run_that_is_still_going(tmp_path):
    import signal

    from runtime_helpers import journal_lines, start_cli, wait_for, wait_for_run_folder

    proc = write_procedure(tmp_path, "  - start imu\n  - wait 30 s\n", name="long")
    out = tmp_path / "runs"
    p = start_cli(["run", str(proc), "--out", str(out), "--pace", "10"], cwd=tmp_path)
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: any(e["event"] == "step_start" for e in journal_lines(run_dir)), what="step 1")
        r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
        assert r.returncode == 1 and "still going" in r.stderr
        assert not any(e["event"] == "run_start" and e.get("resumed_from") for e in journal_lines(run_dir))
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=30)
    finally:
        p.kill()
    assert events(run_dir, "run_end")[-1]["status"] == "aborted"


def test_a_reader_that_leaves_does_not_stop_the_run(tmp_path):
    """`tiltlab run FILE | head -1`: the display loses its pipe, the measurement does not."""
    from runtime_helpers import start_cli

    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    p = start_cli(["run", str(proc), "--out", str(tmp_path / "runs")], cwd=tmp_path)
    first = p.stdout.readline()
    p.stdout.close()
    stderr = p.stderr.read()
    p.wait(timeout=60)
    assert first.startswith("short on station paper")
    assert p.returncode == 0 and "Traceback" not in stderr
    run_dir = only_run_dir(tmp_path / "runs")
    assert events(run_dir, "run_end")[-1]["status"] == "completed"
    assert (run_dir / "result.json").exists()


EXPECTS = ("  - start imu\n"
           "  - move middle to 45 deg\n"
           "  - measure: step middle by $step\n    axes: [y, z]\n    dwell: 2 s\n"
           "  - expect imu.y > 0 g, \"y should be positive\"\n"
           "  - expect imu.z < 0 g\n"
           "  - home\n")


def _box(result, proc_path, width=200) -> str:
    from rich.console import Console

    from tiltlab.engine.cli.summary import print_summary
    from tiltlab.engine.lang.parser import load_procedure

    buf = io.StringIO()
    print_summary(result, Console(file=buf, width=width, color_system=None), load_procedure(proc_path))
    return buf.getvalue()


def test_the_summary_columns_are_named_and_computed_as_in_result_json(tmp_path):
    """`difference` is after − before, as result.json's difference_g; what it misses the model by is
    the `error` (review finding 3: the box used to call after − before "observed" and the error
    "difference")."""
    import json

    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    result = session.start(str(proc), out=tmp_path / "runs", seed=2)
    text = _box(result, proc)
    header = next(ln for ln in text.splitlines() if "expected" in ln and "difference" in ln)
    assert "difference (after − before)" in header and "error (difference − expected)" in header
    assert "observed" not in text
    reported = json.loads((result.run_dir / "result.json").read_text())["measurements"][0]
    rows = [[c.strip() for c in ln.strip("│ ").split("│")] for ln in text.splitlines()
            if ln.startswith("│") and ln.split("│")[1].strip() == "1"]
    cells = {r[3]: r[4:8] for r in rows}
    assert set(cells) == {"x", "y", "z"}
    for a, (expected, difference, error, verdict) in cells.items():
        assert float(expected) == pytest.approx(reported["expected_g"][a] * 1e6, abs=1e-4)
        assert float(difference) == pytest.approx(reported["difference_g"][a] * 1e6, abs=1e-4)
        if a in ("y", "z"):  # the measured axes: judged, with the verdict result.json gives
            assert float(error) == pytest.approx(float(difference) - float(expected), abs=2e-4)
            assert verdict == reported["verdict"][a]
        else:  # x is not in the measure's axes: its change is shown, not judged
            assert error == "—" and verdict == "not judged"
    assert "not judged: an axis the measure does not name" in text


def test_a_failed_expect_is_in_the_summary_box_and_the_run_exits_1(tmp_path):
    """Issue 15 item 8: a completed run whose expect failed exits 1 (a script must not miss it), and
    the summary says why."""
    proc = write_procedure(tmp_path, EXPECTS, name="expects", params=PARAMS)
    r = run_cli(["run", str(proc), "--out", str(tmp_path / "runs")], cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    row = next(ln for ln in r.stdout.splitlines() if "expects failed" in ln)
    assert "1 of 2 (line 13: y should be positive)" in row
    status = next(ln for ln in r.stdout.splitlines() if "exit status" in ln)
    assert "1 (1 expect failed)" in status
    assert (only_run_dir(tmp_path / "runs") / "result.json").exists()  # the record is whole all the same


def test_run_help_states_the_exit_status_of_a_failed_expect():
    r = run_cli(["run", "--help"], cwd=REPO)
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    assert "1 when it did not complete or any expect or assert failed" in text


def test_a_run_whose_checks_all_held_exits_0_and_says_so(tmp_path):
    steps = EXPECTS.replace("imu.y > 0 g", "imu.y < 0 g")
    proc = write_procedure(tmp_path, steps, name="holds", params=PARAMS)
    r = run_cli(["run", str(proc), "--out", str(tmp_path / "runs")], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 (completed, every check held)" in r.stdout


def test_the_summary_states_the_result_per_axis_in_one_line(tmp_path):
    """Issue 15 item 7: one line per measured axis, the bracket or why there is none, as the report's."""
    import json

    from tiltlab.reports.analysis.axis_line import axis_lines

    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    result = session.start(str(proc), out=tmp_path / "runs", seed=2)
    text = _box(result, proc)
    lines = axis_lines(json.loads((result.run_dir / "result.json").read_text()))
    assert [ln.split(":")[0] for ln in lines] == ["y", "z"]
    rows = text.splitlines()
    at = rows.index("result per axis:")
    assert rows[at + 1: at + 1 + len(lines)] == lines  # each a whole line of its own, in axis order
    assert all(sum(ln in row for row in rows) == 1 for ln in lines)


def test_the_summary_box_counts_expects_that_all_passed(tmp_path):
    steps = EXPECTS.replace("imu.y > 0 g", "imu.y < 0 g")
    proc = write_procedure(tmp_path, steps, name="passes", params=PARAMS)
    result = session.start(str(proc), out=tmp_path / "runs", reports=False)
    text = _box(result, proc)
    assert "expects failed" not in text and "all 2 passed" in text


class LossyLink:
    """The simulated IMU behind a link that loses three frames in four while `lossy` is set (as the
    1 %-per-byte corrupted serial line of review finding 19 loses about half): the lost frames are
    gaps in seq, and the frames that get through keep the IMU alive."""

    def __init__(self, imu):
        self.imu, self.lossy = imu, False

    def read(self):
        from tiltlab.engine.core.devices import ImuBatch

        b = self.imu.read()
        if not self.lossy or not len(b):
            return b
        keep = b.seq % 4 == 0
        return ImuBatch(seq=b.seq[keep], t=b.t[keep], accel=b.accel[keep], temp=b.temp[keep],
                        gyro=None if b.gyro is None else b.gyro[keep], counters=b.counters)

    def __getattr__(self, name):
        return getattr(self.imu, name)


class LoseFirstWindow:
    """Observer: the link is lossy while the run's first sampling window is open."""

    tick_every, tick_seconds = 1, 0.0

    def __init__(self, link):
        self.link, self.opened, self.closed = link, False, False

    def tick(self, ex_):
        if ex_.windows and not self.opened:
            self.opened = self.link.lossy = True
        elif self.opened and not ex_.windows and not self.closed:
            self.closed, self.link.lossy = True, False

    def __getattr__(self, name):  # the rest of the Observer interface: nothing to do
        return lambda *a: None


def test_a_window_with_less_than_half_its_samples_shows_no_data(tmp_path):
    """Review finding 19: the box printed a difference for a window the reports call no-data. The rule
    is the reports': fewer than half the expected samples, counted from the seq gaps (a 0.6 s window
    at 200 Hz expects 121), and the box says what result.json says."""
    import json

    from runtime_helpers import sim_drivers

    from tiltlab.engine.cli.run import PlainObserver
    from tiltlab.engine.lang.parser import load_procedure

    steps = SHORT.replace("dwell: 2 s", "dwell: 0.6 s")
    path = write_procedure(tmp_path, steps, name="lossy", params=PARAMS)
    proc, station = session.load(str(path), None)
    table, imu, clock = sim_drivers(station)
    link = LossyLink(imu)
    result = session.start(str(path), out=tmp_path / "runs", observer=LoseFirstWindow(link), proc=proc, station=station,
                           drivers=(table, link, clock))
    assert result.status == "completed", result.reason
    (m,) = events(result.run_dir, "measurement")
    wins = {w["phase"]: w for w in events(result.run_dir, "window")}
    n = wins["before"]["n"]
    assert 25 <= n <= 40 and wins["before"]["missing"] == 121 - n
    assert m["window_n"] == {"before": n, "after": 121} and m["window_missing"] == {"before": 121 - n, "after": 0}
    reported = json.loads((result.run_dir / "result.json").read_text())["measurements"][0]
    assert reported["verdict"] == {"y": "no-data", "z": "no-data"}
    assert reported["windows"]["before"]["n"] == n and reported["windows"]["before"]["expected_n"] == 121
    text = _box(result, path)
    rows = [ln for ln in text.splitlines() if ln.startswith("│") and ln.split("│")[1].strip() == "1"]
    assert len(rows) == 3 and all(ln.count("no data") == 2 for ln in rows)
    assert f"no data in measurement 1: before window has {n} of 121 samples" in text
    lines = []
    PlainObserver(load_procedure(path), echo=lines.append).event(m)
    assert lines == [f"  measurement 1 (repeat 1): no data (before window has {n} of 121 samples)"]


def test_the_coverage_rule_is_half_the_expected_samples():
    from tiltlab.engine.core.run.executor import expected_samples, window_has_data

    assert expected_samples(60.0, 200.0) == 12001 and expected_samples(0.6, 200.0) == 121
    assert window_has_data(12000, 0) and window_has_data(61, 60)
    assert not window_has_data(60, 61) and not window_has_data(1, 0)


def test_the_summary_prints_a_reason_with_brackets_as_written(tmp_path):
    """rich reads "[x, y]" as a markup tag and drops it: the reason is text, shown as the run wrote it."""
    steps = "  - start imu\n  - assert imu.y > 0 g, \"axes [x, y] must read [bold] values\"\n"
    proc = write_procedure(tmp_path, steps, name="brackets")
    result = session.start(str(proc), out=tmp_path / "runs", reports=False)
    assert result.status == "aborted"
    text = _box(result, proc)
    assert "axes [x, y] must read [bold] values" in text


def test_the_terminal_prints_emoji_codes_in_a_message_as_written(tmp_path):
    """rich turns ":warning:" into a sign and "[bold]" into a style by default (and raises on "[/x]"): on
    a terminal `tiltlab run` prints the procedure's messages and step texts as they are written."""
    from tiltlab.engine.cli.run import _console
    from tiltlab.engine.lang.parser import load_procedure

    steps = "  - start imu\n  - 'log \"y :warning: at :thumbs_up: [bold] pose [/x]\"'\n  - wait 1 s\n"
    proc_path = write_procedure(tmp_path, steps, name="emoji", params=PARAMS)
    console = _console(file=io.StringIO(), force_terminal=True, width=160)  # `tiltlab run`'s, on a terminal
    with RichObserver(load_procedure(proc_path), 2.0, console) as obs:
        result = session.start(str(proc_path), out=tmp_path / "runs", observer=obs, reports=False)
    assert result.status == "completed"
    text = console.file.getvalue()
    assert "log: y :warning: at :thumbs_up: [bold] pose [/x]" in text  # the event line
    assert 'log "y :warning: at :thumbs_up: [bold] pose [/x]"' in text  # the bar's step text
    assert "\u26a0" not in text and "\U0001f44d" not in text


def test_tiltlab_test_prints_a_statement_with_brackets_as_written(tmp_path):
    """rich read "[/x]" in a statement as a closing tag and `tiltlab test` ended in a traceback."""
    proc = write_procedure(tmp_path, "  - start imu\n  - 'log \"[/x] and [bold] text\"'\n  - expect imu.z < 0 g\n",
                           name="brackets")
    r = run_cli(["test", str(proc)], cwd=tmp_path)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert 'log "[/x] and [bold] text"' in r.stdout


def test_tiltlab_test_wraps_a_long_statement_at_words_never_mid_word(tmp_path):
    """Issue 15 item 9: the table cut statements at 60 characters, mid-word ("about -co")."""
    text = "expect abs(imu.y - imu.y) < 1 ug, \"a very long message about -cosine terms of the middle frame\""
    proc = write_procedure(tmp_path, f"  - start imu\n  - wait 1 s\n  - '{text}'\n", name="long")
    env = {"COLUMNS": "70"}
    import os
    import subprocess

    from runtime_helpers import TILTLAB

    r = subprocess.run(TILTLAB + ["test", str(proc)], cwd=tmp_path, capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, **env))
    assert r.returncode == 0, r.stdout + r.stderr
    row_lines = [ln for ln in r.stdout.splitlines() if ln.startswith("│")]
    cells = " ".join(ln.split("│")[2].strip() for ln in row_lines)
    words = cells.split()
    assert "-cosine" in words and "-co" not in words
    assert " ".join(words).endswith(" ".join(text.split()))  # every word, whole, in order
    assert max(len(ln) for ln in r.stdout.splitlines()) <= 70


def test_a_statement_longer_than_the_limit_is_cut_at_a_word():
    from tiltlab.engine.cli.summary import at_word

    assert at_word("move middle to 90 deg") == "move middle to 90 deg"
    cut = at_word("expect imu.y > 0 g, \"a message about -cosine terms\"", limit=40)
    assert cut == "expect imu.y > 0 g, \"a message about …"


def test_the_operator_comes_from_the_procedure_params_and_the_option_wins(tmp_path):
    """Issue 15 item 6: docs/dsl.md's `operator: "A. N. Other"` param did nothing."""
    import json

    params = "{step: 2 arcsec, dwell: 5 s, settle: 1 s, bound: 10 ug, operator: \"A. N. Other\"}"
    proc = write_procedure(tmp_path, SHORT, name="op", params=params)
    env_free = {k: v for k, v in __import__("os").environ.items() if k not in ("USER", "USERNAME", "TILTLAB_OPERATOR")}
    import subprocess

    from runtime_helpers import TILTLAB

    for extra, who in (([], "A. N. Other"), (["--operator", "B. Tester"], "B. Tester")):
        out = tmp_path / ("runs" + str(len(extra)))
        r = subprocess.run(TILTLAB + ["run", str(proc), "--out", str(out)] + extra, cwd=tmp_path,
                           capture_output=True, text=True, timeout=60, env=env_free)
        assert r.returncode == 0, r.stdout + r.stderr
        run_dir = only_run_dir(out)
        assert events(run_dir, "run_start")[0]["operator"] == who
        assert json.loads((run_dir / "result.json").read_text())["header"]["operator"] == who
        assert f"| Operator | {who} |" in (run_dir / "report.md").read_text()


def test_the_summary_comes_after_result_json_and_before_the_figures_and_the_command_after_them(tmp_path):
    proc = write_procedure(tmp_path, SHORT, name="short", params=PARAMS)
    seen = []

    def early(result, report):  # what `tiltlab run` prints its summary from, and what is on disk then
        seen.append((report["status"], sorted(p.name for p in result.run_dir.glob("re*"))))

    res = session.start(str(proc), out=str(tmp_path / "runs"), on_result=early)
    assert seen == [("completed", ["report.md", "result.json"])]  # report.html (the figures) not yet
    assert (res.run_dir / "report.html").is_file() and res.report["status"] == "completed"
    # and on the terminal: the summary once, then the folder once every report is written
    r = run_cli(["run", str(proc), "--out", str(tmp_path / "cli")], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("exit status") == 1 and r.stdout.rstrip().endswith(f"run folder: {only_run_dir(tmp_path / 'cli')}")
    assert r.stdout.index("exit status") < r.stdout.index("run folder:")


@pytest.mark.parametrize("name", ["unit-exponent-zero-denominator", "unit-exponent-overflow"])
def test_run_of_a_file_with_an_unreadable_unit_is_a_diagnostic_not_a_traceback(tmp_path, name):
    """`tiltlab run` on `move inner to 1 deg^-1/0` ended in a ZeroDivisionError traceback."""
    path = REPO / "tests" / "bad" / f"{name}.yaml"
    r = run_cli(["run", str(path), "--out", str(tmp_path / "runs")], cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert f"{path}:7:25: error[E109]" in r.stdout + r.stderr


class _ResultJsonTaken:
    """An observer that puts a directory where result.json goes as soon as the run folder exists:
    the reports then fail for a real reason (IsADirectoryError) after the run completed."""

    def open_run(self, run_dir):
        (run_dir / "result.json").mkdir()


def test_reports_that_cannot_be_written_are_returned_by_the_session_and_said_by_the_cli(tmp_path, capsys):
    """The application layer prints nothing (it has no CLI): it returns why the reports were not
    written, and `tiltlab run`/`resume` say it on stderr, as the session used to itself."""
    proc = write_procedure(tmp_path, SHORT, params=PARAMS)
    result = session.start(str(proc), out=tmp_path / "runs", observer=_ResultJsonTaken())
    assert result.status == "completed" and result.report is None
    assert capsys.readouterr().err == ""
    why = result.reports_not_written.warning
    assert why.startswith("warning: the reports could not be written (IsADirectoryError: ")
    assert why.endswith("; the run's record (journal.jsonl, samples.rec) is complete; no report files; "
                        f"retry with `tiltlab report {result.run_dir}`")
    r = run_cli(["resume", str(result.run_dir)], cwd=tmp_path)  # the same folder: its reports fail again
    assert r.returncode == 1
    lines = r.stderr.splitlines()
    assert lines[0].startswith("warning: the reports could not be written (IsADirectoryError: ")
    assert lines[1].startswith(f"{result.run_dir}: the run is already completed; its reports are missing or stale")
