"""Runs over real links, shared by the end-to-end tests (tests/drivers/test_emulators_e2e.py,
tests/reports/test_calibration_e2e.py): `tiltlab emulate` in one process, `tiltlab run` in another,
on the shipped lab stations with faster frames and on their simulated twins."""

import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from runtime_helpers import fast_frames

from tiltlab.drivers.emulators import control

ROOT = Path(__file__).resolve().parents[1]
TILTLAB = [sys.executable, "-m", "tiltlab.engine.cli.entry"]
SHORT_8STEP = ROOT / "tests" / "data" / "paper-8step-short.yaml"

FAULT_PROCEDURE = """\
tiltlab: 1
procedure: hw-fault
title: a long move and a dwell, for fault tests over real links
station: {station}
params: {{dwell: 0.5 s, settle: 0.2 s}}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move middle to 90 deg
  - wait 0.5 s
  - move middle to 0 deg
  - wait 0.5 s
"""


def fast_station(tmp_path, name):
    # Ringing that dies out within 0.3 s rather than 0.5 s after each move: the sim twin has the same
    # physics, and the measure steps' own settle (0.3 s) still comes before every window.
    path = tmp_path / f"fast-{name}.yaml"
    path.write_text(fast_frames((ROOT / "procedures" / "stations" / f"{name}.yaml").read_text()))
    return path


def sim_twin(hw_station: Path) -> Path:
    """The same station on the sim drivers: drop the connection keys, keep frames, IMU model, sim."""
    out, skip_indent = [], None
    conn = re.compile(r"^  (transport|host|port|device_id|timeout|retries|baud|format|stale_after|axes|commands|"
                      r"status_bits|registers|reconnect_every):")
    for line in hw_station.read_text().splitlines():
        indent = len(line) - len(line.lstrip())
        if skip_indent is not None and (indent > skip_indent or not line.strip()):
            continue
        skip_indent = None
        if conn.match(line):
            skip_indent = 2
            continue
        out.append(re.sub(r"^  driver: (modbus|scpi|serial)", "  driver: sim", line))
    path = hw_station.with_name(hw_station.stem + "-sim.yaml")
    path.write_text("\n".join(out) + "\n")
    return path


class Emulator:
    """`tiltlab emulate ARGS` in its own process; `wait=False` returns at once (call ready() before
    use), so that several emulators start side by side."""

    def __init__(self, *args, env=None, wait=True):
        self.proc = subprocess.Popen(TILTLAB + ["emulate", *map(str, args)], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
        self.addr = {}
        self._lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if wait:
            self.ready()

    def _read(self):
        for line in self.proc.stdout:
            self._lines.append(line.strip())
            if line.strip() == "ready":
                return

    def ready(self):
        self._reader.join(30)
        lines = self._lines
        if not lines or lines[-1] != "ready":
            self.stop()
            pytest.fail(f"emulator did not start: {lines} {self.proc.stderr.read()}")
        for line in lines:
            k, _, v = line.partition(" ")
            self.addr[k] = v
        host, port = self.addr["control"].split(":")
        self.control = (host, int(port))
        return self

    def send(self, command):
        return control(*self.control, command)

    def pose(self):
        reply = self.send("status")
        return {k: float(v) for k, v in re.findall(r"(outer|middle|inner)=(\S+)", reply)}

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def env_for(emu: Emulator):
    env = dict(os.environ)
    env["TILTLAB_IMU_PORT"] = emu.addr["imu"]
    table = emu.addr.get("table-modbus") or emu.addr.get("table-scpi") or emu.addr.get("table-acutrol")
    env["TILTLAB_TABLE_PORT"] = table.rsplit(":", 1)[1] if "table-modbus" in emu.addr else table
    return env


def run(procedure, station, out, env=None, realtime=True, background=False, extra=()):
    cmd = TILTLAB + ["run", str(procedure), "--station", str(station), "--out", str(out), *extra]
    if realtime:
        cmd.append("--realtime")
    # No figures: these tests read result.json, the journal and samples.rec, and drawing the plots
    # costs ~0.7 s a run (tests/test_html_report.py checks the figures).
    env = dict(env or os.environ, TILTLAB_REPORT_PLOTS="0")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    if background:
        return p
    stdout, stderr = p.communicate(timeout=120)
    return p.returncode, folder(out), stdout + stderr


def folder(out):
    runs = sorted(p for p in Path(out).iterdir() if p.is_dir())  # not the history's tiltlab.sqlite
    assert len(runs) == 1, runs
    return runs[0]
