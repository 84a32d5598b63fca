"""A `calibrate:` on a station with two units (tests/data/stations/two-units.yaml with simulator errors of
each unit's own: bias, scale factor and misalignment differing): each unit's fit (result.json
`duts.<name>.calibration`), made from its own samples with the positions' inputs through its own mounting,
holds that unit's simulator truth within 4σ over a few seeds, and the two units' estimates differ as their
truths do. Its files are written per unit (units/<name>/calibration.json) and the report shows each fit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.imu import ImuSimParams, SimImu
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.app import session
from tiltlab.engine.core.devices import DriverFault
from tiltlab.engine.lang.parser import parse_procedure
from tiltlab.engine.model.station import load_station
from tiltlab.engine.record import run_folder as rf

ROOT = Path(__file__).resolve().parents[2]
STATION = ROOT / "tests/data/stations/two-units.yaml"
GROUPS = ("bias_g", "scale_factor", "misalignment_rad")
# each unit's own errors, far apart against the fit's σ (about 0.1 µg, 0.1 ppm, 0.03 arcsec here)
SIM = {
    "left": ("    sim:\n      breakaway_rate: 1 deg/s\n"
             "      bias: {x: 35 ug, y: -22 ug, z: 48 ug}\n"
             "      scale_factor: {x: 320 ppm, y: -180 ppm, z: 260 ppm}\n"
             "      misalignment: {xy: 8 arcsec, xz: -5 arcsec, yx: 4 arcsec, yz: 6 arcsec, zx: -7 arcsec, zy: 3 arcsec}\n"),
    "right": ("    sim:\n      breakaway_rate: 1 deg/s\n"
              "      bias: {x: -60 ug, y: 15 ug, z: -30 ug}\n"
              "      scale_factor: {x: -150 ppm, y: 400 ppm, z: -90 ppm}\n"
              "      misalignment: {xy: -12 arcsec, xz: 9 arcsec, yx: -3 arcsec, yz: -8 arcsec, zx: 5 arcsec, zy: -6 arcsec}\n"),
}


def station(tmp_path) -> Path:
    text = STATION.read_text()
    for name, density in (("left", "2 ug"), ("right", "1 ug")):
        line = f"    noise: {{density: {density}/sqrt(Hz)}}\n"
        head, tail = text.split(f"  {name}:\n", 1)
        assert line in tail
        text = head + f"  {name}:\n" + tail.replace(line, line + SIM[name], 1)
    path = tmp_path / "two-units-errors.yaml"
    path.write_text(text)
    return path


def procedure(tmp_path) -> Path:
    path = tmp_path / "two-tumble.yaml"
    path.write_text(f"""\
tiltlab: 1
procedure: two-tumble
station: {station(tmp_path)}
params: {{dwell: 10 s, settle: 2 s}}
steps:
  - start imu
  - calibrate: tumble 24
    fit: [bias, scale_factor, misalignment]
  - stop imu
""")
    return path


def flat(c: dict) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([c[g][k] for g in GROUPS for k in c[g]], dtype=float)
    s = np.array([c["sigma"][g][k] for g in GROUPS for k in c["sigma"][g]], dtype=float)
    return v, s


def truth(view) -> np.ndarray:
    p = ImuSimParams.from_station(view)
    m = p.misalignment
    return np.concatenate([p.bias, p.scale_factor, [m[0, 1], m[0, 2], m[1, 0], m[1, 2], m[2, 0], m[2, 1]]])


def run_folder(tmp_path, seed: int, monkeypatch) -> Path:
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    result = session.start(str(procedure(tmp_path)), out=tmp_path / "runs", seed=seed)
    assert result.status == "completed", result.reason
    return Path(result.run_dir)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_each_unit_recovers_its_own_truth_within_4_sigma(tmp_path, seed, monkeypatch):
    run = run_folder(tmp_path, seed, monkeypatch)
    res = json.loads((run / "result.json").read_text())
    st = load_station(tmp_path / "two-units-errors.yaml")
    fits = {}
    for name in ("left", "right"):
        c = res["duts"][name]["calibration"]
        assert c is not None and set(c) == set(res["calibration"]), name
        assert c["model"]["error"] is None and c["dof"] == 24 * 3 - 12 and len(c["positions"]) == 24
        v, s = flat(c)
        z = (v - truth(st.view(name))) / s
        assert np.all(np.abs(z) < 4), (name, z)
        fits[name] = v, s
    # the first unit's is the run's own calibration, as on a single-unit station
    assert res["duts"]["left"]["calibration"] == res["calibration"]
    # the units' estimates differ as their truths do
    (vl, sl), (vr, sr) = fits["left"], fits["right"]
    dt = truth(st.view("left")) - truth(st.view("right"))
    assert np.all(np.abs((vl - vr) - dt) < 4 * np.hypot(sl, sr)), ((vl - vr) - dt) / np.hypot(sl, sr)
    assert np.all(np.abs(vl - vr) > 20 * np.hypot(sl, sr))


def test_each_unit_has_its_calibration_files(tmp_path, monkeypatch):
    run = run_folder(tmp_path, 0, monkeypatch)
    res = json.loads((run / "result.json").read_text())
    assert json.loads((run / "calibration.json").read_text())["calibration"] == res["calibration"]
    doc = json.loads((run / "units" / "right" / "calibration.json").read_text())
    assert doc["schema"] == "tiltlab-calibration" and doc["unit"] == "SN-R2"
    assert doc["calibration"] == res["duts"]["right"]["calibration"]
    im = json.loads((run / "units" / "right" / "calibration-imucal.json").read_text())
    assert im["b_a"] == pytest.approx([res["duts"]["right"]["calibration"]["bias_g"][a] for a in "xyz"])
    assert not (run / "units" / "left").exists()  # the first unit's files are the folder's own


def test_the_reports_show_each_units_fit(tmp_path, monkeypatch):
    run = run_folder(tmp_path, 0, monkeypatch)
    res = json.loads((run / "result.json").read_text())
    md = (run / "report.md").read_text()
    right = md[md.index("### Unit right (SN-R2)"):]
    bias = res["duts"]["right"]["calibration"]["bias_g"]["x"] * 1e6
    right = right.split("\n## ")[0]
    assert f"Calibration bias K0 (µg): x {bias:+.4f}" in right  # its summary
    assert f"| bias K0 | x | {bias:+.4f} |" in right  # its table of parameters
    html = (run / "report.html").read_text()
    table = html[html.index('<table id="unit-right-calibration">'):]
    assert f"<td>{bias:+.4f}</td>" in table[:table.index("</table>")]


class FailingImu(SimImu):
    """A simulated unit whose driver fails from a station time on (a cable pulled mid-tumble)."""

    fail_at = 150.0  # s: about half of the 24 positions (12 s each and the moves)

    def read(self):
        if self.clock.now() >= self.fail_at:
            raise DriverFault("sim imu: link lost (test)")
        return super().read()


def test_a_unit_lost_mid_calibration_says_which_positions_it_lacks(tmp_path, monkeypatch):
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    path = procedure(tmp_path)
    path.write_text(path.read_text().replace("params:", "on_unit_fault: continue\nparams:"))
    st = load_station(tmp_path / "two-units-errors.yaml")
    clock = VirtualClock(0.0)
    table = SimTurntable(st, clock, seed=0)
    left = SimImu(st.view("left"), table, clock, seed=0, unit_stream=0)
    right = FailingImu(st.view("right"), table, clock, seed=0, unit_stream=1)
    proc = parse_procedure(path.read_text(), str(path))
    d = tmp_path / "run"
    d.mkdir()
    rf.copy_sources(d, proc.file, st.file)
    result = session.execute(proc, st, d, drivers=(table, left, clock, {"right": right}))
    assert result.status == "completed", result.reason
    res = json.loads((d / "result.json").read_text())
    c = res["duts"]["right"]["calibration"]
    lacking = [p for p in c["positions"] if p["n"] == 0]
    assert 0 < len(lacking) < 24
    # said first, before the fit's own failure on the positions that are left
    assert c["model"]["error"].startswith(f"{len(lacking)} of 24 positions have no samples of this unit; no fit:")
    assert res["calibration"]["model"]["error"] is None  # the first unit recorded every position
