"""`calibrate:` over real links: the Modbus table emulator and the IMU on a pty (`tiltlab emulate`), against
the same station on the simulator. The fit of the hardware run agrees with the simulated one within the
noise of both (the emulators run the simulator's physics behind the protocols)."""

import json

import numpy as np
import pytest
from emulator_runs import Emulator, env_for, fast_station, folder, run, sim_twin

PROCEDURE = """\
tiltlab: 1
procedure: cal-hw
title: a six-position tumble over real links
station: {station}
params: {{dwell: 0.2 s, settle: 0.2 s}}
interlocks: ["not table.fault", "imu.alive"]
steps:
  - start imu
  - calibrate: tumble 6
    fit: [bias, scale_factor, misalignment]
"""


def flat(c):
    groups = ("bias_g", "scale_factor", "misalignment_rad")
    return (np.array([c[g][k] for g in groups for k in c[g]], dtype=float),
            np.array([c["sigma"][g][k] for g in groups for k in c["sigma"][g]], dtype=float))


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_a_tumble_over_modbus_and_a_pty_agrees_with_the_simulator(tmp_path):
    # Twice the fast frames' rate and four times their acceleration: the six poses' moves are most
    # of the wall time, and the fit compared here does not depend on how fast the table got there.
    station = fast_station(tmp_path, "lab-modbus")
    station.write_text(station.read_text().replace("max_rate: 180 deg/s, max_accel: 720 deg/s^2",
                                                   "max_rate: 360 deg/s, max_accel: 2880 deg/s^2"))
    twin = sim_twin(station)
    (tmp_path / "hw").mkdir()
    (tmp_path / "sim").mkdir()
    proc_hw, proc_sim = tmp_path / "hw" / "cal.yaml", tmp_path / "sim" / "cal.yaml"
    proc_hw.write_text(PROCEDURE.format(station=station))
    proc_sim.write_text(PROCEDURE.format(station=twin))
    sim = run(proc_sim, twin, tmp_path / "sim" / "runs", realtime=False, background=True)
    emu = Emulator("table-modbus", "imu", "--pty", "--port", 0, "--station", station)
    try:
        code, run_dir, output = run(proc_hw, station, tmp_path / "hw" / "runs", env_for(emu))
    finally:
        emu.stop()
    stdout, stderr = sim.communicate(timeout=120)
    assert sim.returncode == 0, stdout + stderr
    assert code == 0, output
    hw = json.loads((run_dir / "result.json").read_text())["calibration"]
    ref = json.loads((folder(tmp_path / "sim" / "runs") / "result.json").read_text())["calibration"]
    assert hw["model"]["error"] is None and len(hw["positions"]) == 6 and hw["dof"] == 6
    assert [p["pose_deg"] for p in hw["positions"]] == [p["pose_deg"] for p in ref["positions"]]
    (v_hw, s_hw), (v_sim, s_sim) = flat(hw), flat(ref)
    assert np.all(np.abs(v_hw - v_sim) < 5 * np.hypot(s_hw, s_sim) + 1e-9), (v_hw - v_sim) / np.hypot(s_hw, s_sim)
    assert (run_dir / "calibration.json").exists() and (run_dir / "calibration-imucal.json").exists()
