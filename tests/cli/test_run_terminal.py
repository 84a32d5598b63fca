"""What `tiltlab run` prints off a terminal (a pipe, a log): progress that ends at 100 %, the
reports announced while they are written, whole table rows, and after an abort the exact resume
command, with the first summary line saying that the run did not complete."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess

from runtime_helpers import TILTLAB, journal_lines, wait_for, wait_for_run_folder, write_procedure

STEPS = ("  - start imu\n"
         "  - move middle to 45 deg\n"
         "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n"
         "    label: a label long enough to push the measurement table past eighty columns\n"
         "  - home\n")
PARAMS = "{step: 20 arcsec, dwell: 2 s, settle: 1 s, bound: 100 ug}"


def _env():
    env = {k: v for k, v in os.environ.items() if k not in ("TILTLAB_DB", "COLUMNS")}
    env.update(PYTHONUNBUFFERED="1", TILTLAB_REPORT_PLOTS="0")
    return env


def test_a_completed_run_ends_its_progress_at_100_and_says_it_writes_the_reports(tmp_path):
    proc = write_procedure(tmp_path, STEPS, name="p", params=PARAMS)
    r = subprocess.run(TILTLAB + ["run", str(proc), "--out", "runs"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=180, env=_env())
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    progress = [i for i, line in enumerate(lines) if line.startswith("progress:")]
    assert lines[progress[-1]].startswith("progress: 100% ")
    writing = lines.index("writing reports…")
    assert writing > progress[-1]
    # off a terminal nothing is cut at 80 columns: the table's rows are whole
    assert not any(line.rstrip().endswith("…") for line in lines if "│" in line), r.stdout
    assert max(len(line) for line in lines) > 80


def test_an_aborted_run_says_so_first_and_prints_the_resume_command(tmp_path):
    proc = write_procedure(tmp_path, STEPS.replace("dwell: 2 s", "dwell: 6 s"), name="p", params=PARAMS)
    out = tmp_path / "runs"
    p = subprocess.Popen(TILTLAB + ["run", str(proc), "--out", str(out), "--pace", "8"], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: any(e["event"] == "window" for e in journal_lines(run_dir)), what="the first window")
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 1, stderr
    after = stdout[stdout.index("state: running -> aborted"):]
    first = next(line for line in after.splitlines()[1:] if line.strip() and not line.startswith(("safe state", "  ", "writing reports")))
    assert first.startswith("the run did not complete (aborted)"), after
    assert f"to continue it: tiltlab resume {shlex.quote(str(run_dir))}" in stdout


def test_steps_are_printed_with_their_parameters_values_and_angles_in_degrees(tmp_path):
    steps = ("  - start imu\n"
             "  - move middle to 1.587840463127 rad\n"
             "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n"
             "  - home\n")
    proc = write_procedure(tmp_path, steps, name="p", params=PARAMS)
    r = subprocess.run(TILTLAB + ["run", str(proc), "--out", "runs"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=180, env=_env())
    assert r.returncode == 0, r.stdout + r.stderr
    assert "step 2/4: move middle to 1.587840463127 rad (90.976557°)" in r.stdout
    assert "step 3/4: measure: step middle by $step (20 arcsec)" in r.stdout


def test_a_procedures_spec_verdict_is_the_first_line_of_the_summary(tmp_path):
    """`spec: {resolution: …}`: the terminal says PASS / FAIL / UNDECIDED per axis before any figure."""
    proc = write_procedure(tmp_path, STEPS, name="p", params=PARAMS)
    proc.write_text(proc.read_text(encoding="utf-8").replace("params:", "spec: {resolution: 1 mg}\nparams:", 1),
                    encoding="utf-8")
    r = subprocess.run(TILTLAB + ["run", str(proc), "--out", "runs"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=180, env=_env())
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    first = lines[lines.index("writing reports…") + 1]
    assert first.startswith("spec: y PASS (resolution ≤ ") and first.endswith(", limit 1 mg)"), r.stdout


def test_a_resumes_progress_runs_on_that_segments_own_clock_and_estimate(tmp_path):
    """The resumed part's progress lines count its own station time against the check's estimate of
    the steps it has left, from the step it starts with (they said `step 0/4` and had no total)."""
    from tiltlab.engine.app.progress import hms
    from tiltlab.engine.app.session import prepare_resume, resume_estimate

    proc = write_procedure(tmp_path, STEPS.replace("dwell: 2 s", "dwell: 6 s"), name="p", params=PARAMS)
    out = tmp_path / "runs"
    p = subprocess.Popen(TILTLAB + ["run", str(proc), "--out", str(out), "--pace", "8"], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: any(e["event"] == "window" for e in journal_lines(run_dir)), what="the first window")
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=120)
    finally:
        p.kill()
    plan = prepare_resume(run_dir)
    try:
        first, left = plan.point.step + 1, resume_estimate(plan)
    finally:
        plan.close()
    assert first == 3 and left is not None and 0 < left < 60
    r = subprocess.run(TILTLAB + ["resume", str(run_dir)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=180, env=_env())
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"resuming {run_dir} after step 2 of 4, about {hms(left)} of station time left" in r.stdout
    progress = [line for line in r.stdout.splitlines() if line.startswith("progress:")]
    assert progress[0].startswith(f"progress: 0% step 3/4 0:00:00/{hms(left)} "), progress
    assert all(f"/{hms(left)} " in line for line in progress), progress
    assert progress[-1].startswith("progress: 100% step 4/4 ") and progress[-1].endswith(": completed")
