"""The command line's shared options, through the real `tiltlab` process: `--out DIR` names the runs
folder on every command (`--runs` kept, with a warning), `--param NAME=VALUE` replaces a procedure
parameter, and a busy `--serve` port is said as such."""

from __future__ import annotations

import json
import os
import socket
import subprocess
from pathlib import Path

from runtime_helpers import TILTLAB, write_procedure

STEPS = ("  - start imu\n"
         "  - move middle to 45 deg\n"
         "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n"
         "  - home\n")
PARAMS = "{step: 20 arcsec, dwell: 2 s, settle: 1 s, bound: 100 ug}"


def cli(args, cwd, timeout=180):
    env = {k: v for k, v in os.environ.items() if k != "TILTLAB_DB"}
    env.update(PYTHONUNBUFFERED="1", TILTLAB_REPORT_PLOTS="0")
    return subprocess.run(TILTLAB + args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def test_runs_and_history_take_out_and_warn_on_the_old_runs_option(tmp_path):
    new = cli(["runs", "--out", "elsewhere", "--format", "json"], tmp_path)
    assert new.returncode == 0, new.stderr
    assert (tmp_path / "elsewhere" / "tiltlab.sqlite").is_file()
    assert "deprecated" not in new.stderr
    old = cli(["runs", "--runs", "older", "--format", "json"], tmp_path)
    assert old.returncode == 0, old.stderr
    assert (tmp_path / "older" / "tiltlab.sqlite").is_file()
    assert "--runs is deprecated" in old.stderr and "--out" in old.stderr
    hist = cli(["history", "--unit", "SN1", "--runs", "older"], tmp_path)
    assert "--runs is deprecated" in hist.stderr
    for cmd in ("runs", "history"):
        helptext = cli([cmd, "--help"], tmp_path).stdout
        assert "--out DIR" in helptext and "--runs" not in helptext


def test_param_replaces_a_procedure_parameter_and_is_recorded(tmp_path):
    proc = write_procedure(tmp_path, STEPS, name="p", params=PARAMS)
    checked = cli(["check", str(proc), "--format", "json", "--param", "step=10 arcsec"], tmp_path)
    assert checked.returncode == 0, checked.stderr
    (m,) = json.loads(checked.stdout)["measurements"]
    assert abs(m["move_deg"]["middle"] * 3600 - 10) < 1e-9
    ran = cli(["run", str(proc), "--out", "runs", "--param", "step=10 arcsec", "--param", "dwell=3 s",
               "--unit", "SN-77", "--operator", "A. Lee"], tmp_path)
    assert ran.returncode == 0, ran.stdout + ran.stderr
    (run_dir,) = (p.parent for p in (tmp_path / "runs").glob("*/journal.jsonl"))
    start = json.loads((run_dir / "journal.jsonl").read_text(encoding="utf-8").splitlines()[0])
    assert start["params_given"] == {"step": "10 arcsec", "dwell": "3 s"}
    report = (run_dir / "report.md").read_text(encoding="utf-8")
    assert "--param step=10 arcsec" in report and "--param dwell=3 s" in report
    # the unit and the operator open the header (issue 27 item 1), in result.json too
    rows = [line for line in report.splitlines() if line.startswith("| ") and not line.startswith("| |")]
    assert rows[0] == "| Unit | SN-77 |" and rows[1] == "| Operator | A. Lee |"
    header = json.loads((run_dir / "result.json").read_text(encoding="utf-8"))["header"]
    assert header["unit"] == "SN-77" and header["operator"] == "A. Lee"
    html = (run_dir / "report.html").read_text(encoding="utf-8")
    assert html.index("SN-77") < html.index("Procedure SHA-256")


def test_a_bad_param_is_a_clear_error(tmp_path):
    proc = write_procedure(tmp_path, STEPS, name="p", params=PARAMS)
    for value, words in (("step", "NAME=VALUE"), ("step=3 kg", "params.step"), ("nosuch=2 s", "nosuch")):
        r = cli(["check", str(proc), "--param", value], tmp_path)
        assert r.returncode in (1, 2), r.stderr
        assert words in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_busy_serve_port_is_said_as_such(tmp_path):
    proc = write_procedure(tmp_path, STEPS, name="p", params=PARAMS)
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        r = cli(["run", str(proc), "--out", "runs", "--serve", str(port)], tmp_path)
    assert r.returncode == 1
    assert f"port {port} on 127.0.0.1 is in use" in r.stderr, r.stderr
    assert "error while attempting" not in r.stderr
    assert not Path(tmp_path / "runs").exists() or not any((tmp_path / "runs").glob("*/journal.jsonl"))
