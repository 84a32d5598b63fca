"""Truth on two simulated units on one table, mounted differently and of different dead bands
(tests/data/stations/two-units.yaml: left 10 ug, right 5 ug, right turned 180 deg about z): one
staircase serves both, and each unit's result (result.json `duts.<name>`) brackets that unit's own
dead band, the simulator's truth, over a few seeds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tiltlab.engine.app import session
from tiltlab.engine.model import gimbal
from tiltlab.engine.model.station import load_station

ROOT = Path(__file__).resolve().parents[2]
STATION = ROOT / "tests/data/stations/two-units.yaml"
STEP = math.radians(10 / 3600)
RUNGS_UG = (3, 8, 14, 20)  # left (10 ug) fails 3 and 8; right (5 ug) fails 3 only


def middle_for(rung_ug: float) -> float:
    """The middle angle just above 90 deg at which a 10 arcsec step of middle gives left's y the rung."""
    geom = load_station(STATION).view("left").geometry
    roots = gimbal.angle_for_increment(geom, (0.0, 0.0, 0.0), (0.0, STEP, 0.0), "y", rung_ug * 1e-6, "middle")
    return min(r for r in roots if r > math.pi / 2)


def procedure(tmp_path) -> Path:
    steps = ["  - start imu", "  - move outer to 0 deg, inner to 0 deg"]
    for rung in RUNGS_UG:
        steps += [f"  - move middle to {middle_for(rung):.12f} rad",
                  "  - measure: step middle by $step", "    axes: [y]", "    approach: true",
                  f"    label: {rung} ug"]
    steps += ["  - stop imu"]
    path = tmp_path / "two-staircase.yaml"
    path.write_text(f"""\
tiltlab: 1
procedure: two-staircase
station: {STATION}
params: {{step: 10 arcsec, bound: 24 ug, dwell: 120 s, settle: 5 s}}
steps:
""" + "\n".join(steps) + "\n")
    return path


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_each_unit_brackets_its_own_dead_band(tmp_path, seed, monkeypatch):
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    result = session.start(str(procedure(tmp_path)), out=tmp_path / "runs", seed=seed)
    assert result.status == "completed", result.reason
    res = json.loads((Path(result.run_dir) / "result.json").read_text())
    duts = res["duts"]
    assert set(duts) == {"left", "right"}
    assert (duts["left"]["unit"], duts["right"]["unit"]) == ("SN-L1", "SN-R2")
    for name, r_ug in (("left", 10), ("right", 5)):
        y = duts[name]["resolution"]["y"]
        assert y["configured_g"] == pytest.approx(r_ug * 1e-6)
        assert y["lower_g"] < r_ug * 1e-6 <= y["upper_g"], (name, y["statement"])
        assert y["brackets_configured"] is True
        assert len(duts[name]["measurements"]) == len(RUNGS_UG)
    # each unit's own increments: right sees the staircase reversed
    assert [m["expected_g"]["y"] for m in duts["right"]["measurements"]] == pytest.approx(
        [-m["expected_g"]["y"] for m in duts["left"]["measurements"]])
    # the brackets differ: left between 8 and 14 ug, right between 3 and 8 ug
    assert duts["left"]["resolution"]["y"]["upper_g"] == pytest.approx(14e-6, rel=1e-3)
    assert duts["right"]["resolution"]["y"]["upper_g"] == pytest.approx(8e-6, rel=1e-3)
    # the run's own top level is the first unit's, as on a single-unit station
    assert res["resolution"]["y"]["upper_g"] == duts["left"]["resolution"]["y"]["upper_g"]


def test_the_reports_have_a_section_per_unit(tmp_path, monkeypatch):
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    result = session.start(str(procedure(tmp_path)), out=tmp_path / "runs", seed=0)
    run = Path(result.run_dir)
    md = (run / "report.md").read_text()
    assert "## Units on the table" in md
    left, right = md.index("### Unit left (SN-L1)"), md.index("### Unit right (SN-R2)")
    assert left < right
    assert "lies between 3 µg and 8 µg" in md[right:md.index("## ", right + 4)]
    html = (run / "report.html").read_text()
    assert 'id="unit-left-resolution"' in html and 'id="unit-right-measurements"' in html
    assert html.count('id="resolution"') == 1  # the first unit's own table, once


def test_the_report_header_names_every_unit(tmp_path, monkeypatch):
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    result = session.start(str(procedure(tmp_path)), out=tmp_path / "runs", seed=0)
    run = Path(result.run_dir)
    res = json.loads((run / "result.json").read_text())
    assert res["header"]["units"] == {"left": "SN-L1", "right": "SN-R2"} and res["header"]["unit"] is None
    assert "| Unit | left: SN-L1, right: SN-R2 |" in (run / "report.md").read_text()
