"""The gyro rate transfer over real links: the table on the Modbus emulator in rate mode (command 5),
the simulated IMU's binary frames with their gyro fields on the emulator's serial socket, and
`tiltlab run --realtime` in another process (docs/gyro.md, docs/stations.md "Rate mode"). Every
estimate within 4σ of the simulator's truth, the earth's rate accounted for."""

import json
import math
from pathlib import Path

import pytest
from emulator_runs import Emulator, env_for, run

from tiltlab.drivers.sim.settings import ImuSimParams
from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model.station import load_station
from tiltlab.reports.analysis.gyro import RatePoint, fit_axis
from tiltlab.reports.analysis.run import analyse_run

ROOT = Path(__file__).resolve().parents[2]
PROC = ROOT / "tests/data/procedures/gyro-rate-transfer-short.yaml"
STATION = ROOT / "tests/data/stations/rate-table-modbus.yaml"
KEYS = ("bias_dph", "scale_factor_ppm", "nonlinearity_ppm", "asymmetry_ppm")


@pytest.mark.slow  # real time over the emulators, about 45 s a format: CI runs it (.ci/run)
@pytest.mark.parametrize("fmt", ["binary", "ascii-gyro"])
def test_the_rate_transfer_runs_over_the_modbus_emulator_in_rate_mode(tmp_path, fmt):
    """Both serial formats with gyro fields: the binary frame and the `$IMG` line (docs/stations.md)."""
    station = tmp_path / "rate-table-modbus.yaml"
    station.write_text(STATION.read_text().replace("format: binary", f"format: {fmt}"))
    emu = Emulator("table-modbus", "imu", "--port", 0, "--imu-port", 0, "--station", station)
    try:
        code, run_dir, output = run(PROC, station, tmp_path / "runs", env_for(emu), realtime=True)
    finally:
        emu.stop()
    assert code == 0, output
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "completed", result["reason"]
    events = [json.loads(ln) for ln in (run_dir / "journal.jsonl").read_text().splitlines() if ln.strip()]
    assert [e["command"] for e in events if e.get("event") == "command" and e["command"] == "rotate"] == ["rotate"] * 12
    p = ImuSimParams.from_station(load_station(STATION)).gyro
    rad = math.pi / 180
    assert sorted(result["gyro"]) == ["x", "y", "z"]
    sigmas = {a: [q.sigma_dps for q in g.points] for a, g in analyse_run(run_dir)[2].gyro.items()}
    for a, g in result["gyro"].items():
        i = AXES.index(a)
        assert len(g["points"]) == 4, a
        assert sorted(round(q["rate_dps"]) for q in g["points"]) == [-270, -180, 180, 270], a
        # the simulator's own scale factor: the design is symmetric in ± rates
        assert abs(g["scale_factor_ppm"] - p.scale_factor[i] * 1e6) <= 4 * g["sigma"]["scale_factor_ppm"], a
        # the same fit on the simulator's noise-free output at the run's inputs (table and earth rate
        # along the axis): (1 + s)·x + K2·x² + b + G·f, f = 1 g on z (kept up by the outer frame), 0
        # on x and y (horizontal while their frame turns about them)
        f = 1.0 if a == "z" else 0.0
        exact = []
        for q, sigma in zip(g["points"], sigmas[a]):  # weighted as the run's fit: K2 bends the line
            w = q["rate_dps"] * rad
            y = (1 + p.scale_factor[i]) * w + p.k2[i] * w * w + p.bias[i] + p.g_sensitivity[i] * f
            exact.append(RatePoint(q["rate_dps"], y / rad, sigma))
        t = fit_axis(a, exact)
        for k in KEYS:
            assert abs(g[k] - getattr(t, k)) <= 4 * g["sigma"][k], (a, k, g[k], getattr(t, k), g["sigma"][k])
