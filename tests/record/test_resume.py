"""`tiltlab resume`: what it trusts in a run folder, what it refuses, and the reports it writes again.

Issue 9 items 20, 21 and 23. The folders are made by real runs on the simulated station; where a
test needs the state a kill leaves (a `run_end` with no reports, a torn tail), it either kills a
real `tiltlab` process or stops a real run exactly there (`reports=False` is the runtime's own
"run ended, reports not yet written" point).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from runtime_helpers import (
    events,
    journal_lines,
    run,
    run_cli,
    start_cli,
    station_variant,
    wait_for,
    wait_for_run_folder,
    write_procedure,
)

from tiltlab.engine.app import session
from tiltlab.engine.app.session import AlreadyCompleted
from tiltlab.engine.core.run import executor as runtime

STEPS = ("  - start imu\n"
         "  - move middle to 30 deg\n"
         "  - sample 1 s as first\n"
         "  - move middle to 60 deg\n"
         "  - sample 1 s as second\n"
         "  - home\n")
REPORTS = ("result.json", "report.md", "report.html")


@pytest.fixture(autouse=True)
def _no_plots(monkeypatch):  # the reports' figures are not what these tests are about (and cost ~1 s)
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")


class AbortAt(runtime.Observer):
    tick_every, tick_seconds = 1, 0.0

    def __init__(self, step):
        self.step = step

    def tick(self, ex):
        if ex.step_index == self.step:
            ex.request_abort("operator stop", "signal")


def aborted_run(tmp_path, step=4, reports=False):
    proc = write_procedure(tmp_path, STEPS)
    result, *_ = run(proc, tmp_path / "runs", observer=AbortAt(step), reports=reports)
    assert result.status == "aborted" and result.last_completed_step == step - 1
    return result.run_dir


def status_of(run_dir) -> str:
    return json.loads((run_dir / "result.json").read_text())["status"]


# ---------------------------------------------------------------- item 20: the reports follow the journal


def test_resume_of_a_completed_run_writes_the_reports_a_kill_prevented(tmp_path):
    """The state a SIGKILL between `run_end` and the reports leaves: the journal says completed and
    there is no result.json, report.md or report.html. Resume used to say "nothing to resume"."""
    proc = write_procedure(tmp_path, STEPS)
    result = session.start(str(proc), out=tmp_path / "runs", reports=False)
    assert result.status == "completed" and not any((result.run_dir / n).exists() for n in REPORTS)
    r = run_cli(["resume", str(result.run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "already completed" in r.stdout
    assert "result.json (missing), report.md (missing), report.html (missing)" in r.stdout
    assert all((result.run_dir / n).is_file() for n in REPORTS)
    assert status_of(result.run_dir) == "completed"
    assert len(events(result.run_dir, "run_start")) == 1  # nothing ran again
    again = run_cli(["resume", str(result.run_dir)], cwd=tmp_path)  # now up to date: nothing to do
    assert again.returncode == 0 and "nothing to resume" in again.stdout and "wrote" not in again.stdout


def test_resume_rewrites_the_aborted_result_of_a_resumed_run_killed_after_its_run_end(tmp_path):
    run_dir = aborted_run(tmp_path, reports=True)
    assert status_of(run_dir) == "aborted"
    done = session.resume(run_dir, reports=False)  # the resumed segment ends; killed before its reports
    assert done.status == "completed"
    assert status_of(run_dir) == "aborted"  # what the kill leaves: a result.json the journal contradicts
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "result.json (older than the journal's last event)" in r.stdout
    assert status_of(run_dir) == "completed"
    result = json.loads((run_dir / "result.json").read_text())
    assert result["header"]["resumed"] is True


def test_stale_outputs_name_each_report_and_why(tmp_path):
    from tiltlab.engine.record.run_folder import read_journal, stale_outputs

    proc = write_procedure(tmp_path, STEPS)
    run_dir = session.start(str(proc), out=tmp_path / "runs").run_dir
    ev = read_journal(run_dir / "journal.jsonl")
    assert stale_outputs(run_dir, ev) == {}
    (run_dir / "report.md").unlink()
    doc = json.loads((run_dir / "result.json").read_text())
    doc["status"] = "aborted"
    (run_dir / "result.json").write_text(json.dumps(doc))
    assert stale_outputs(run_dir, ev) == {"result.json": "says aborted, the journal says completed",
                                          "report.md": "missing"}
    old = time.time() - 3600
    os.utime(run_dir / "report.html", (old, old))
    assert stale_outputs(run_dir, ev)["report.html"] == "older than the journal's last event"
    assert isinstance(session.resume(run_dir), AlreadyCompleted)
    assert stale_outputs(run_dir, ev) == {}


def test_sigkill_right_after_run_end_then_resume_leaves_reports_that_say_completed(tmp_path):
    """A real process killed the moment its journal has `run_end`: whether or not the kill landed
    before the reports, `tiltlab resume` leaves result.json, report.md and report.html saying what
    the journal says."""
    proc = write_procedure(tmp_path, STEPS)
    out = tmp_path / "runs"
    env = dict(os.environ, TILTLAB_REPORT_PLOTS="1")  # the figures make the report step long enough to land in
    from runtime_helpers import TILTLAB

    p = subprocess.Popen(TILTLAB + ["run", str(proc), "--out", str(out)], cwd=tmp_path, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: (run_dir / "journal.jsonl").exists() and b'"run_end"' in (run_dir / "journal.jsonl").read_bytes(),
                 what="run_end", timeout=60)
        p.kill()
        p.wait(timeout=10)
    finally:
        p.kill()
    assert events(run_dir)[-1]["event"] == "run_end"
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert all((run_dir / n).is_file() for n in REPORTS) and status_of(run_dir) == "completed"
    assert not list(run_dir.glob("*.tmp"))


def test_two_sigints_20_ms_apart_still_leave_the_reports(tmp_path, monkeypatch):
    """The second Ctrl-C used to land after the run, in the report writing, with Python's default
    handler back: KeyboardInterrupt, no result.json."""
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "1")  # reports of their real length (figures: ~1 s)
    proc = write_procedure(tmp_path, STEPS.replace("sample 1 s", "sample 4 s"))
    out = tmp_path / "runs"
    p = start_cli(["run", str(proc), "--out", str(out), "--pace", "8"], cwd=tmp_path)
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: any(e["event"] == "window" for e in journal_lines(run_dir)), what="the first window")
        p.send_signal(signal.SIGINT)
        time.sleep(0.02)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 1, stderr
    assert "Traceback" not in stderr
    assert events(run_dir)[-1]["status"] == "aborted"
    assert all((run_dir / n).is_file() for n in REPORTS) and status_of(run_dir) == "aborted"
    assert stdout.rstrip().endswith(f"run folder: {run_dir}")
    # (the second one is acknowledged on stderr when Python runs its handler twice; two signals that
    # arrive before the handler first runs are one call, so that line is not asserted here)


# ---------------------------------------------------------------- item 21: what resume trusts


def test_resume_refuses_an_edited_procedure_and_force_runs_it_on_the_record(tmp_path):
    run_dir = aborted_run(tmp_path)
    before = (run_dir / "journal.jsonl").read_bytes()
    with open(run_dir / "procedure.yaml", "a", encoding="utf-8") as f:
        f.write("  - log \"a step added after the crash\"\n")
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"{run_dir / 'procedure.yaml'}:1:1: error[E505]: procedure.yaml was changed after the run started" in r.stderr
    assert (run_dir / "journal.jsonl").read_bytes() == before  # refused before anything was written
    r = run_cli(["resume", str(run_dir), "--force"], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "warning: --force: procedure.yaml was changed" in r.stderr
    start = events(run_dir, "run_start")[1]
    (forced,) = start["forced"]
    assert forced["file"] == "procedure.yaml"
    assert forced["recorded_sha256"] == events(run_dir, "run_start")[0]["procedure_sha256"]
    assert forced["sha256"] == start["procedure_sha256"] != forced["recorded_sha256"]
    assert any(e["message"] == "a step added after the crash" for e in events(run_dir, "log"))


def test_resume_refuses_an_edited_station_copy(tmp_path):
    run_dir = aborted_run(tmp_path)
    text = (run_dir / "station.yaml").read_text(encoding="utf-8")
    (run_dir / "station.yaml").write_text(text.replace("settle: 2 s", "settle: 1 s"), encoding="utf-8")
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 1
    assert "error[E505]: station.yaml was changed after the run started" in r.stderr
    assert len(events(run_dir, "run_start")) == 1


def test_resume_refuses_a_journal_torn_in_the_middle_and_accepts_one_torn_at_its_tail(tmp_path):
    run_dir = aborted_run(tmp_path, step=5)
    path = run_dir / "journal.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if b'"step_end"' in ln and b'"step": 2' in ln)
    damaged = b"".join(lines[:k]) + lines[k][: len(lines[k]) // 2] + b"\n" + b"".join(lines[k + 1:])
    path.write_bytes(damaged)
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"{path}:{k + 1}:1: error[E504]: the journal is damaged at line {k + 1}" in r.stderr
    assert path.read_bytes() == damaged  # not repaired, not appended to
    # the same tear at the end of the file is what a kill leaves: cut, and the run continues
    path.write_bytes(b"".join(lines) + lines[k][: len(lines[k]) // 2])
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert events(run_dir, "run_start")[1]["resume_after_step"] == 4


# ---------------------------------------------------------------- item 23: the lock comes first


def test_resume_touches_nothing_while_another_process_holds_the_lock(tmp_path):
    import fcntl

    run_dir = aborted_run(tmp_path)
    with open(run_dir / "journal.jsonl", "ab") as f:  # the torn tails a kill leaves
        f.write(b'{"t": 9.0, "ev')
    with open(run_dir / "samples.rec", "ab") as f:
        f.write(b"\x0c\x00\x00")  # part of a record
    snapshot = {p.name: p.read_bytes() for p in run_dir.iterdir()}
    holder = open(run_dir / "journal.jsonl", "a")
    fcntl.flock(holder.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    try:
        r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    finally:
        holder.close()
    assert r.returncode == 1 and "error[E503]: the run is still going" in r.stderr
    assert "resuming" not in r.stdout
    assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == snapshot


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_concurrent_resumes_one_runs_the_others_refuse_before_touching_the_folder(tmp_path):
    """Three `tiltlab resume` started together: the one that takes the journal's lock first resumes;
    the others are refused (E503) and never get as far as announcing a resume. They used to pass the
    "still going" check, print "resuming", repair the folder, and only then fail on the lock."""
    # The resumed run holds the lock for its move back, the wait and home: ~2.5 s at --pace 4, much
    # longer than the three processes' start-ups differ by.
    proc = write_procedure(tmp_path, STEPS.replace("sample 1 s as second", "wait 4 s"))
    result, *_ = run(proc, tmp_path / "runs", observer=AbortAt(4))
    run_dir = result.run_dir
    procs = [start_cli(["resume", str(run_dir), "--pace", "4"], cwd=tmp_path) for _ in range(3)]
    outs = [p.communicate(timeout=120) for p in procs]
    codes = [p.returncode for p in procs]
    resumed = [i for i, (o, _) in enumerate(outs) if "resuming" in o]
    assert len(resumed) == 1, (codes, outs)
    winner = resumed[0]
    assert codes[winner] == 0, outs[winner]
    for i, (o, e) in enumerate(outs):
        if i != winner:
            assert codes[i] == 1 and "error[E503]: the run is still going" in e, (o, e)
    ev = events(run_dir)
    assert [e["event"] for e in ev].count("run_start") == 2
    assert ev[-1]["event"] == "run_end" and ev[-1]["status"] == "completed"


# ---------------------------------------------------------------- issue 13: a folder made before samples.rec


def test_a_folder_made_before_samples_rec_is_resumed_in_its_own_format(tmp_path):
    """An interrupted run whose folder holds samples.csv and its samples.bin twin (what tiltlab wrote
    before samples.rec), with the torn tails a kill leaves: resume appends to both, adds no samples.rec,
    and the report reads every sample of both segments."""
    from tiltlab.engine.record import run_folder as rf
    from tiltlab.reports.analysis.samples import load_samples, parse_csv
    from tiltlab.reports.render.export import csv_chunks
    from tiltlab.reports.render.write import write_all

    run_dir = aborted_run(tmp_path)
    before = rf.read_samples(run_dir / "samples.rec")
    (run_dir / "samples.csv").write_bytes(b"".join(csv_chunks(run_dir)))  # the same samples, as they were kept
    parsed = parse_csv(run_dir / "samples.csv")
    parsed.astype("<f8").tofile(run_dir / "samples.bin")
    (run_dir / "samples.rec").unlink()
    with open(run_dir / "samples.csv", "ab") as f:
        f.write(b"12,0.06")  # a kill inside a row
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert not (run_dir / "samples.rec").exists()
    after = parse_csv(run_dir / "samples.csv")
    n0 = len(before["seq"])
    assert np.array_equal(after[:n0], parsed) and len(after) > n0
    assert after[n0, 0] == 0 and after[n0, 1] > before["t"][-1]  # the second segment, its clock after the first
    twin = np.fromfile(run_dir / "samples.bin", "<f8").reshape(-1, 6)  # it followed: the same rows, unrounded
    assert np.array_equal(twin[:, :2], after[:, :2]) and np.allclose(twin[:, 2:], after[:, 2:], rtol=1e-9, atol=0)
    s = load_samples(run_dir)
    assert s.source == "samples.bin" and len(s) == len(after)
    assert write_all(run_dir, formats=("json",))["status"] == "completed"
    assert events(run_dir, "run_end")[-1]["samples"] == len(after)  # the journal vouches for every row


# ---------------------------------------------------------------- a station whose noise comes `from:` a result

NOISE_RESULT = {"noise": {a: {"white_density_g_rtHz": 2.5e-6, "bias_instability_g": 1.2e-7, "random_walk_g_rts": 1.5e-8,
                              "quantisation_g_s": 0.0} for a in ("x", "y", "z")},
                "header": {"start_wall": "2026-12-15T00:00:00Z"}}


def noise_from_station(tmp_path):
    (tmp_path / "noise").mkdir()
    result = tmp_path / "noise" / "fit.json"
    result.write_text(json.dumps(NOISE_RESULT), encoding="utf-8")
    station = station_variant(tmp_path, "from-station", {
        "    density: 2 ug/sqrt(Hz)      # white noise (the simulator generates this)\n":
        "    from: noise/fit.json\n    density: 2 ug/sqrt(Hz)\n"})
    return station, result


def test_a_run_keeps_the_noise_result_its_station_names_and_resume_and_report_read_that_copy(tmp_path):
    """`imu.noise.from:` is named relative to the station file; the run folder's station copy sits
    elsewhere. The run copies the result (noise-from.json, hashed in run_start), so that resume, which
    failed with E210 before, and the reports read the noise model the run was checked with, even after
    the original is moved away or changed."""
    from tiltlab.engine.model.station import load_station
    from tiltlab.engine.record.run_folder import STATION_INPUTS, load_run_station
    from tiltlab.reports.analysis.run import run_station_or_none as report_station

    station, result = noise_from_station(tmp_path)
    proc = write_procedure(tmp_path, STEPS, station=station)
    r, *_ = run(proc, tmp_path / "runs", observer=AbortAt(4))
    run_dir = r.run_dir
    assert (run_dir / STATION_INPUTS["noise_from"]).read_bytes() == result.read_bytes()
    (start,) = events(run_dir, "run_start")
    assert start["noise_from_file"] == str(result) and len(start["noise_from_sha256"]) == 64
    models = load_station(station).noise_models
    assert models["x"].density == 2.5e-6  # read from the result, not the station's own 2 ug/√Hz
    result.write_text(json.dumps({"noise": {}}), encoding="utf-8")  # the original changes…
    result.rename(tmp_path / "noise" / "moved.json")  # …and moves away
    assert load_run_station(run_dir).noise_models == models
    assert report_station(run_dir).noise_models == models
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert status_of(run_dir) == "completed"


def test_a_folder_from_before_the_copies_resumes_with_the_noise_result_beside_its_original_station(tmp_path):
    """A run folder made before noise-from.json was copied: its station copy names `from:` relative to
    the original station, which the copy's own place does not resolve (E210). Resume loads the copy as
    the reports do, as if it stood where the run found it (run_start's station_file)."""
    from tiltlab.engine.model.station import load_station
    from tiltlab.engine.record.run_folder import (
        JOURNAL,
        STATION_INPUTS,
        load_run_station,
    )

    station, _ = noise_from_station(tmp_path)
    proc = write_procedure(tmp_path, STEPS, station=station)
    r, *_ = run(proc, tmp_path / "runs", observer=AbortAt(4))
    (r.run_dir / STATION_INPUTS["noise_from"]).unlink()  # as such a folder is: no copy, no hash of one
    lines = [json.loads(x) for x in (r.run_dir / JOURNAL).read_text(encoding="utf-8").splitlines()]
    for key in ("noise_from_file", "noise_from_sha256"):
        del lines[0][key]
    (r.run_dir / JOURNAL).write_text("".join(json.dumps(e) + "\n" for e in lines), encoding="utf-8")
    assert load_run_station(r.run_dir).noise_models == load_station(station).noise_models
    done = session.resume(r.run_dir, reports=False)
    assert done.status == "completed", done.reason


def test_resume_refuses_an_edited_copy_of_the_noise_result(tmp_path):
    from tiltlab.engine.record.run_folder import STATION_INPUTS

    station, _ = noise_from_station(tmp_path)
    proc = write_procedure(tmp_path, STEPS, station=station)
    r, *_ = run(proc, tmp_path / "runs", observer=AbortAt(4))
    copy = r.run_dir / STATION_INPUTS["noise_from"]
    copy.write_text(copy.read_text(encoding="utf-8").replace("2.5e-06", "3e-06"), encoding="utf-8")
    r2 = run_cli(["resume", str(r.run_dir)], cwd=tmp_path)
    assert r2.returncode == 1
    assert f"error[E505]: {copy.name} was changed after the run started" in r2.stderr


def test_a_run_keeps_the_calibration_its_station_applies_and_resume_applies_that_copy(tmp_path):
    """`imu.calibration:` likewise: copied as imu-calibration.json, hashed in run_start; a resume after
    the original moved away corrects the readings with the copy (it failed with E211 before)."""
    from tiltlab.engine.record.run_folder import STATION_INPUTS

    (tmp_path / "cal").mkdir()
    original = tmp_path / "cal" / "c.json"
    original.write_text(json.dumps({"calibration": {
        "bias_g": {"x": 1e-4, "y": 0.0, "z": 0.0}, "scale_factor": {"x": 0.0, "y": 0.0, "z": 0.0},
        "misalignment_rad": {k: 0.0 for k in ("xy", "xz", "yx", "yz", "zx", "zy")},
        "k2_per_g": {"x": 0.0, "y": 0.0, "z": 0.0}}}), encoding="utf-8")
    station = station_variant(tmp_path, "cal-station", {"  rate: 200 Hz\n": "  rate: 200 Hz\n  calibration: cal/c.json\n"})
    proc = write_procedure(tmp_path, STEPS, station=station)
    r = session.start(str(proc), out=tmp_path / "runs", observer=AbortAt(4), reports=False)  # the station's own drivers
    assert r.status == "aborted"
    copy = r.run_dir / STATION_INPUTS["imu_calibration"]
    assert copy.read_bytes() == original.read_bytes()
    (start,) = events(r.run_dir, "run_start")
    assert start["imu_calibration_file"] == str(original) and len(start["imu_calibration_sha256"]) == 64
    original.rename(tmp_path / "cal" / "moved.json")
    r2 = run_cli(["resume", str(r.run_dir)], cwd=tmp_path)
    assert r2.returncode == 0, r2.stderr
    assert status_of(r.run_dir) == "completed"
    starts = events(r.run_dir, "run_start")
    assert starts[-1]["imu_calibration_file"] == str(copy)  # the resumed segment read the copy
    # the IMU driver of both segments was corrected by the same calibration, by its hash
    assert starts[-1]["drivers"]["imu"]["calibration_sha256"] == starts[0]["drivers"]["imu"]["calibration_sha256"] \
        == start["imu_calibration_sha256"]


def test_resume_applies_the_runs_param_values_again(tmp_path):
    """--param values are the run's: the resumed segment runs them too, not the copy's own values."""
    from tiltlab.engine.app.session import execute, load, prepare_resume, station_inputs
    from tiltlab.engine.record.run_folder import copy_sources, new_run_dir

    path = write_procedure(tmp_path, STEPS.replace("60 deg", "$step"), params="{step: 60 deg, dwell: 5 s}")
    proc, station = load(str(path), None, {"step": "50 deg"})
    run_dir = new_run_dir(tmp_path / "runs", proc.name)
    copy_sources(run_dir, proc.file, station.file, station_inputs(station))
    first = execute(proc, station, run_dir, observer=AbortAt(4), reports=False)
    assert first.status == "aborted"
    plan = prepare_resume(run_dir, reports=False)
    try:
        assert plan.proc.param("step").value.value == pytest.approx(np.radians(50))
        assert dict(plan.proc.params_given) == {"step": "50 deg"}
    finally:
        plan.close()


REALTIME_STEPS = ("  - start imu\n"
                  "  - sample 0.2 s as first\n"
                  "  - sample 0.2 s as second\n"
                  "  - sample 0.2 s as third\n")


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_a_real_time_run_resumes_in_real_time_without_being_told(tmp_path):
    from tiltlab.engine.app.session import (
        execute,
        load,
        prepare_resume,
        run_resume,
        station_inputs,
    )
    from tiltlab.engine.record.run_folder import copy_sources, new_run_dir

    path = write_procedure(tmp_path, REALTIME_STEPS)
    proc, station = load(str(path))
    run_dir = new_run_dir(tmp_path / "runs", proc.name)
    copy_sources(run_dir, proc.file, station.file, station_inputs(station))
    first = execute(proc, station, run_dir, realtime=True, observer=AbortAt(3), reports=False)
    assert first.status == "aborted"
    plan = prepare_resume(run_dir, reports=False)
    assert plan.realtime is True
    second = run_resume(plan, reports=False)  # no realtime=True given: the run's own mode
    assert second.status == "completed"
    assert [s["realtime"] for s in events(run_dir, "run_start")] == [True, True]


def test_resume_refuses_realtime_for_a_virtual_time_run_and_the_report_says_each_part(tmp_path):
    run_dir = aborted_run(tmp_path)
    r = run_cli(["resume", str(run_dir), "--realtime"], tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "ran in virtual time" in r.stderr and "Traceback" not in r.stderr
    assert len(events(run_dir, "run_start")) == 1  # refused before anything was appended
    done = run_cli(["resume", str(run_dir)], tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    report = (run_dir / "report.md").read_text(encoding="utf-8")
    assert "| Timing | virtual time (both parts: the run and its resume) |" in report


MEASURE_STEPS = ("  - start imu\n"
                 "  - move middle to 45 deg\n"
                 "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n"
                 "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n    repeat: 2\n"
                 "  - home\n")


class AbortInSecondRepeat(runtime.Observer):
    """Stops the run in step 4 once its first repeat's measurement is journalled."""
    tick_every, tick_seconds = 1, 0.0

    def __init__(self):
        self.seen = 0

    def event(self, rec):
        if rec.get("event") == "measurement" and rec.get("step") == 4:
            self.seen += 1

    def tick(self, ex):
        if self.seen:
            ex.request_abort("operator stop", "signal")


def test_resume_says_which_measurement_was_discarded_with_the_interrupted_step(tmp_path):
    proc = write_procedure(tmp_path, MEASURE_STEPS, params="{step: 20 arcsec, settle: 1 s, bound: 100 ug}")
    result, *_ = run(proc, tmp_path / "runs", observer=AbortInSecondRepeat())
    assert result.status == "aborted"
    r = run_cli(["resume", str(result.run_dir)], tmp_path, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((result.run_dir / "result.json").read_text())
    assert [(m["id"], m["step"]) for m in doc["superseded_measurements"]] == [(2, 4)]
    assert [m["id"] for m in doc["measurements"]] == [1, 3, 4]
    said = "measurement #2 (step 4) was discarded with its step"
    assert said in r.stdout and said in (result.run_dir / "report.md").read_text(encoding="utf-8")
