"""End to end on `driver: acutrol`: `tiltlab emulate table-acutrol imu` in one process, `tiltlab run
--realtime` in another, over TCP and over a pty, in both dialects; and a run whose interlock opens."""

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from runtime_helpers import fast_frames

from tiltlab.drivers.emulators import control

ROOT = Path(__file__).resolve().parents[1].parent
TILTLAB = [sys.executable, "-m", "tiltlab.engine.cli.entry"]

PROCEDURE = """\
tiltlab: 1
procedure: acutrol-e2e
title: moves of every frame, 2-arcsec steps and rate segments on an ACUTROL controller
station: {station}
params: {{step: 2 arcsec, bound: 1 ug, dwell: 0.4 s, settle: 0.3 s}}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 10 deg
  - move outer to 0 deg
  - move inner to 5 deg
  - move inner to 0 deg
  - move middle to 90 deg
  - measure: step inner by $step, middle by $step
    axes: [x, y]
  - rotate outer at 5 deg/s for 1 s
  - move outer to 0 deg
  - rotate inner at -20 deg/s
  - sample 0.5 s
  - stop inner
  - move inner to 0 deg
  - move middle to 0 deg
  - wait 0.5 s
  - stop imu
"""

TURNING = """\
tiltlab: 1
procedure: acutrol-turning
title: a rate segment that an interlock cuts short
station: {station}
interlocks: ["not table.fault"]
steps:
  - start imu
  - rotate outer at 30 deg/s
  - wait 20 s
  - stop outer
  - stop imu
"""


class Emulator:
    def __init__(self, *args):
        self.proc = subprocess.Popen(TILTLAB + ["emulate", *map(str, args)], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.addr, lines = {}, []

        def read():
            for line in self.proc.stdout:
                lines.append(line.strip())
                if line.strip() == "ready":
                    return

        t = threading.Thread(target=read, daemon=True)
        t.start()
        t.join(30)
        if not lines or lines[-1] != "ready":
            self.stop()
            pytest.fail(f"emulator did not start: {lines} {self.proc.stderr.read()}")
        for line in lines:
            k, _, v = line.partition(" ")
            self.addr[k] = v.split(" ")[0]
        host, port = self.addr["control"].split(":")
        self.control = (host, int(port))

    def send(self, command):
        return control(*self.control, command)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _station(tmp_path, dialect):
    text = fast_frames((ROOT / "procedures" / "stations" / "lab-acutrol.yaml").read_text())
    path = tmp_path / f"fast-acutrol-{dialect}.yaml"
    path.write_text(text.replace("dialect: acl3000", f"dialect: {dialect}"))
    return path


def _run(tmp_path, station, emu, background=False, text=PROCEDURE):
    proc = tmp_path / "acutrol-e2e.yaml"
    proc.write_text(text.format(station=station))
    env = dict(os.environ, TILTLAB_REPORT_PLOTS="0", TILTLAB_IMU_PORT=emu.addr["imu"],
               TILTLAB_TABLE_PORT=emu.addr["table-acutrol"])
    p = subprocess.Popen(TILTLAB + ["run", str(proc), "--station", str(station), "--out", str(tmp_path / "runs"),
                                    "--realtime"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=ROOT, env=env)
    if background:
        return p
    out, err = p.communicate(timeout=180)
    return p.returncode, out + err


def _result(tmp_path):
    runs = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    assert len(runs) == 1
    return runs[0], json.loads((runs[0] / "result.json").read_text())


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
@pytest.mark.parametrize("dialect,transport", [("acl3000", "tcp"), ("act2000", "pty")])
def test_a_procedure_runs_end_to_end(tmp_path, dialect, transport):
    station = _station(tmp_path, dialect)
    args = ["table-acutrol", "imu", "--port", 0, "--imu-port", 0, "--station", station]
    if transport == "pty":
        args.append("--scpi-pty")
    emu = Emulator(*args)
    try:
        assert emu.addr["table-acutrol"].startswith("/dev/" if transport == "pty" else "socket://127.0.0.1:")
        code, output = _run(tmp_path, station, emu)
    finally:
        emu.stop()
    assert code == 0, output
    _, result = _result(tmp_path)
    assert result["status"] == "completed", result["reason"]
    assert len(result["measurements"]) == 1
    run_dir, _ = _result(tmp_path)
    ev = [json.loads(x) for x in (run_dir / "journal.jsonl").read_text().splitlines()]
    sent = [(e["command"], {k: round(v, 9) if isinstance(v, float) else v for k, v in e["args"].items()})
            for e in ev if e["event"] == "command" and e["command"] in ("rotate", "brake")]
    assert sent == [("rotate", {"frame": "outer", "rate_deg_s": 5.0}), ("brake", {"frame": "outer"}),
                    ("rotate", {"frame": "inner", "rate_deg_s": -20.0}), ("brake", {"frame": "inner"})]
    # the timed segment: 5 deg/s for 1 s plus its ramp at 720 deg/s^2: the engine never brakes before
    # that time (by its own clock), and the controller's frame comes to rest where that rate for that
    # time puts it. The rate is low so that what the real-time link's latency does to the two commands
    # (tens of ms on a loaded machine) stays a small part of the 0.5 deg allowed.
    t_rotate, t_brake = [e["t"] for e in ev if e["event"] == "command" and e["command"] in ("rotate", "brake")][:2]
    assert t_brake - t_rotate >= 1 + 5 / 720 - 1e-3
    rested = next(e["pose_deg"] for e in ev if e["event"] == "step_end" and e["step"] == 8)
    assert abs(rested["outer"] - 5 * (1 + 5 / 720)) < 0.5, rested


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_an_interlock_that_opens_mid_run_faults_naming_it(tmp_path):
    station = _station(tmp_path, "acl3000")
    emu = Emulator("table-acutrol", "imu", "--port", 0, "--imu-port", 0, "--station", station)
    try:
        p = _run(tmp_path, station, emu, background=True)
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and p.poll() is None:
            if re.search(r"middle=([1-9]\d)", emu.send("status")):
                emu.send("interlock open 2")
                break
            time.sleep(0.05)
        out, err = p.communicate(timeout=60)
        after = emu.send("status")
    finally:
        emu.stop()
    assert p.returncode != 0, out + err
    run_dir, result = _result(tmp_path)
    assert result["status"] == "faulted"
    assert re.search(r"middle axis \(2\): .*INTLK1", result["reason"]), result["reason"]
    safe = [json.loads(x) for x in (run_dir / "journal.jsonl").read_text().splitlines()
            if '"safe_state"' in x]
    assert len(safe) == 1 and safe[0]["ok"] is True, safe
    assert "moving=0" in after, after


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_an_interlock_that_opens_mid_segment_brings_the_turning_axis_to_rest(tmp_path):
    """The safe state during a rate segment: every rate demand to zero before Mode Off, so the turning
    outer axis stops although another axis's interlock opened."""
    station = _station(tmp_path, "acl3000")
    emu = Emulator("table-acutrol", "imu", "--port", 0, "--imu-port", 0, "--station", station)
    try:
        p = _run(tmp_path, station, emu, background=True, text=TURNING)
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and p.poll() is None:
            m = re.search(r"outer=(\S+)", emu.send("status"))
            if m and float(m.group(1)) > 60:  # two seconds into the segment
                emu.send("interlock open 2")
                break
            time.sleep(0.05)
        out, err = p.communicate(timeout=60)
        time.sleep(0.3)
        after = emu.send("status")
    finally:
        emu.stop()
    assert p.returncode != 0, out + err
    run_dir, result = _result(tmp_path)
    assert result["status"] == "faulted"
    fault = [json.loads(x) for x in (run_dir / "journal.jsonl").read_text().splitlines() if '"fault"' in x]
    assert [e["step"] for e in fault if e["event"] == "fault"] == [3], fault  # mid-segment: the wait
    assert re.search(r"middle axis \(2\): .*INTLK1", result["reason"]), result["reason"]
    safe = [json.loads(x) for x in (run_dir / "journal.jsonl").read_text().splitlines() if '"safe_state"' in x]
    assert len(safe) == 1 and safe[0]["ok"] is True, safe
    assert "moving=0" in after, after
