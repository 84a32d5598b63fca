"""The gyro rate transfer on the simulated rate table: every estimate within 4σ of the simulator's
truth, the earth's rate accounted for (docs/gyro.md)."""

import math
from pathlib import Path

import numpy as np
import pytest

from tiltlab.drivers.sim.settings import ImuSimParams
from tiltlab.engine.app import session
from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model.station import load_station
from tiltlab.reports.analysis.gyro import RatePoint, fit_axis
from tiltlab.reports.analysis.run import analyse_run

ROOT = Path(__file__).resolve().parents[2]
PROC = ROOT / "procedures/gyro-rate-transfer.yaml"
STATION = ROOT / "procedures/stations/rate-table.yaml"
KEYS = ("bias_dph", "scale_factor_ppm", "nonlinearity_ppm", "asymmetry_ppm")


def truth(axis: str, points) -> dict:
    """The estimates on the simulator's noise-free output at the run's points: (1 + s)·x + K2·x² + b
    + G·f, x the input along the axis (table and earth), f the specific force along it (1 g on z, which
    the outer frame keeps up; 0 on x and y, horizontal while their frame turns about them)."""
    p = ImuSimParams.from_station(load_station(STATION)).gyro
    i = AXES.index(axis)
    f = 1.0 if axis == "z" else 0.0
    rad = math.pi / 180
    exact = []
    for q in points:
        w = q.rate_dps * rad
        y = (1 + p.scale_factor[i]) * w + p.k2[i] * w * w + p.bias[i] + p.g_sensitivity[i] * f
        exact.append(RatePoint(q.rate_dps, y / rad, q.sigma_dps))
    t = fit_axis(axis, exact)
    return {k: getattr(t, k) for k in KEYS}


def run(tmp_path, seed):
    result = session.start(str(PROC), out=tmp_path / f"s{seed}", seed=seed, reports=False)
    assert result.status == "completed"
    return analyse_run(result.run_dir)[2].gyro


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_estimate_is_within_4_sigma_of_the_truth(tmp_path, seed):
    gyro = run(tmp_path, seed)
    assert sorted(gyro) == ["x", "y", "z"]
    p = ImuSimParams.from_station(load_station(STATION)).gyro
    for a, g in gyro.items():
        assert len(g.points) == 8
        # the scale factor is the simulator's own, the design symmetric in ± rates
        assert abs(g.scale_factor_ppm - p.scale_factor[AXES.index(a)] * 1e6) <= 4 * g.sigma["scale_factor_ppm"]
        t = truth(a, g.points)
        for k in KEYS:
            assert abs(getattr(g, k) - t[k]) <= 4 * g.sigma[k], (a, k, getattr(g, k), t[k], g.sigma[k])


def test_the_inputs_carry_the_earth_rate_along_each_axis(tmp_path):
    gyro = run(tmp_path, 0)
    earth = 15.041 / 3600  # deg/s
    lat = math.radians(48.1)
    # z vertical: Ω·sin φ; x north at zero on every frame: Ω·cos φ; y west: none
    for a, along in (("z", earth * math.sin(lat)), ("x", earth * math.cos(lat)), ("y", 0.0)):
        table = np.array([30, -30, 90, -90, 180, -180, 270, -270], float)
        np.testing.assert_allclose([q.rate_dps for q in gyro[a].points], table + along, atol=2e-6)


def test_result_json_has_the_gyro_section_with_its_documented_keys(tmp_path):
    import json

    result = session.start(str(PROC), out=tmp_path / "r", seed=4, reports=True)
    doc = json.loads((Path(result.run_dir) / "result.json").read_text())
    assert sorted(doc["gyro"]) == ["x", "y", "z"]
    g = doc["gyro"]["z"]
    assert set(g) == {*KEYS, "sigma", "points"} and set(g["sigma"]) == set(KEYS)
    assert [set(p) for p in g["points"]] == [{"rate_dps", "output_dps", "residual_dps"}] * 8
    assert g["scale_factor_ppm"] == pytest.approx(120.0, abs=4 * g["sigma"]["scale_factor_ppm"])


def test_a_run_without_measured_rate_segments_has_an_empty_gyro_section(tmp_path):
    import json

    proc = tmp_path / "still.yaml"
    # an open segment with a sample while it turns is no measured segment (not whole revolutions)
    proc.write_text(f"tiltlab: 1\nprocedure: still\nstation: {STATION}\nsteps:\n  - start imu\n  - sample 2 s as still\n"
                    "  - rotate outer at 90 deg/s for 5 s\n  - repeat: 2\n    steps:\n      - rotate outer at 45 deg/s\n"
                    "      - sample 3 s as turning\n      - stop outer\n  - stop imu\n")
    result = session.start(str(proc), out=tmp_path / "r", seed=0, reports=True)
    assert json.loads((Path(result.run_dir) / "result.json").read_text())["gyro"] == {}


TUMBLE = ROOT / "procedures/gyro-bias-tumble.yaml"


def tumble_truth(run_dir) -> dict:
    """The bias estimate on the simulator's noise-free output at the tumble's poses: per pose
    (1 + s)·(I + M)·e + K2∘e² + b + G∘f, e = C·Ω_n and f = C·(0, 0, 1 g), less the earth's e_i."""
    from tiltlab.engine.model.earth import earth_rate_nav
    from tiltlab.engine.model.gimbal import dcm
    from tiltlab.reports.analysis.journal import read_run

    st = load_station(STATION)
    p = ImuSimParams.from_station(st).gyro
    run = read_run(run_dir)
    steps = {e["step"]: e["pose_deg"] for e in run.events if e["event"] == "step_end"}
    d = []
    for w in run.windows:
        if w["phase"] != "bias":
            continue
        c = dcm(st.geometry, np.radians([steps[w["step"]][f] for f in ("outer", "middle", "inner")]))
        e = c @ earth_rate_nav(st.latitude)
        f = c @ np.array([0.0, 0.0, 1.0])
        out = (1 + p.scale_factor) * ((np.eye(3) + p.misalignment) @ e) + p.k2 * e * e + p.bias + p.g_sensitivity * f
        d.append((out - e) * 180 / math.pi * 3600)
    return dict(zip(AXES, np.mean(d, axis=0)))  # equal dwells: equal weights


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_tumble_bias_is_within_4_sigma_of_the_truth(tmp_path, seed):
    result = session.start(str(TUMBLE), out=tmp_path / f"t{seed}", seed=seed, reports=False)
    gyro = analyse_run(result.run_dir)[2].gyro
    truth_b = tumble_truth(result.run_dir)
    for a in AXES:
        g = gyro[a]
        assert len(g.points) == 8 and g.scale_factor_ppm is None and g.sigma["scale_factor_ppm"] is None
        assert abs(g.bias_dph - truth_b[a]) <= 4 * g.sigma["bias_dph"], (a, g.bias_dph, truth_b[a])


def test_the_tumble_subtracts_the_earth_rate_at_each_pose(tmp_path):
    result = session.start(str(TUMBLE), out=tmp_path / "t", seed=0, reports=False)
    z = analyse_run(result.run_dir)[2].gyro["z"]
    up = 15.041 * math.sin(math.radians(48.1)) / 3600
    # z up at the first two poses, down at the next two
    np.testing.assert_allclose([q.rate_dps for q in z.points[:4]], [up, up, -up, -up], rtol=1e-4)


def test_both_reports_have_a_gyro_section_with_each_axis(tmp_path):
    result = session.start(str(PROC), out=tmp_path / "r", seed=5, reports=True)
    run = Path(result.run_dir)
    md = (run / "report.md").read_text()
    html = (run / "report.html").read_text()
    assert "## Gyro rate transfer" in md and 'id="gyro"' in html
    for a in AXES:
        assert f"| {a} | " in md
    assert md.count("| 30.00") + md.count("| -30.00") >= 6  # the points of the three axes, ± 30 deg/s
    assert "Gyro" in md.splitlines()[0]  # the title says what the report is of
