"""A run over the emulators on a station with several units: `tiltlab emulate` streams each unit on
its own port, `tiltlab run --realtime` reads both serial IMUs while one Modbus table moves, and each
unit's samples and result are its own."""

import json
import os
from pathlib import Path

import pytest
from emulator_runs import ROOT, Emulator, run

from tiltlab.engine.record import run_folder as rf

STATION = ROOT / "tests/data/stations/two-units-modbus.yaml"

PROCEDURE = """\
tiltlab: 1
procedure: hw-two-units
station: {station}
params: {{step: 10 arcsec, bound: 60 ug, dwell: 0.5 s, settle: 0.3 s}}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move middle to 1.996001320741 rad
  - measure: step middle by $step
    axes: [y]
  - stop imu
"""


@pytest.mark.slow  # seconds of real time: .ci/run runs it after the suite
def test_a_run_over_the_emulators_reads_two_imu_ports(tmp_path):
    emu = Emulator("table-modbus", "imu", "--station", STATION, "--port", 0, "--imu-port", 0, "--seed", 3)
    try:
        env = dict(os.environ, TILTLAB_TABLE_PORT=emu.addr["table-modbus"].rsplit(":", 1)[1],
                   TILTLAB_IMU_PORT_LEFT=emu.addr["imu-left"], TILTLAB_IMU_PORT_RIGHT=emu.addr["imu-right"])
        proc = tmp_path / "two.yaml"
        proc.write_text(PROCEDURE.format(station=STATION))
        code, folder, out = run(proc, STATION, tmp_path / "runs", env=env)
    finally:
        emu.stop()
    assert code == 0, out
    left = rf.read_samples(folder / "samples.rec")
    right = rf.read_samples(folder / "units" / "right" / "samples.rec")
    span = left["t"][-1] - left["t"][0]
    assert span > 1.0
    # each at its own rate over the same run: 200 Hz and 100 Hz (the links' frames, none lost)
    assert left["t"].shape[0] / span == pytest.approx(200, rel=0.1)
    assert right["t"].shape[0] / (right["t"][-1] - right["t"][0]) == pytest.approx(100, rel=0.1)
    events = rf.read_journal(folder / "journal.jsonl")
    start = next(e for e in events if e["event"] == "run_start")
    assert all(u["imu"]["name"].startswith("serial") for u in start["units"].values()) and len(start["units"]) == 2
    (m,) = [e for e in events if e["event"] == "measurement"]
    assert m["units"]["right"]["expected_g"]["y"] == pytest.approx(-m["units"]["left"]["expected_g"]["y"])
    res = json.loads((folder / "result.json").read_text())
    assert set(res["duts"]) == {"left", "right"} and res["duts"]["right"]["unit"] == "SN-R2"
    # the one table move is seen by both: the 20 ug step on left's y is -20 ug on right's
    dl = res["duts"]["left"]["measurements"][0]["difference_g"]["y"]
    dr = res["duts"]["right"]["measurements"][0]["difference_g"]["y"]
    assert dl > 5e-6 and dr < -5e-6
    assert Path(folder / "units" / "right" / "samples.rec").stat().st_size > 128
