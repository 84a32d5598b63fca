"""The dry run of a `calibrate:` on a station with several units (engine/core/check/units_check.py): one
table visits one set of poses, the run's (the first unit's), and each unit's rank, condition and
predicted σ are those of these poses read through its own mounting and noise model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tiltlab.engine.app import session
from tiltlab.engine.cli.main import main
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model import gimbal
from tiltlab.engine.model.station import load_station

ROOT = Path(__file__).resolve().parents[2]
TWO_UNITS = ROOT / "tests/data/stations/two-units.yaml"


def setup(tmp_path, scheme: str, right_mounting: str = "{x: -x, y: -y, z: +z}") -> tuple[Path, Path]:
    st = tmp_path / "two.yaml"
    st.write_text(TWO_UNITS.read_text().replace("mounting: {x: -x, y: -y, z: +z}", f"mounting: {right_mounting}"))
    proc = tmp_path / "cal.yaml"
    proc.write_text(f"""\
tiltlab: 1
procedure: cal
station: {st}
params: {{dwell: 10 s, settle: 2 s}}
steps:
  - start imu
  - calibrate: {scheme}
    fit: [bias, scale_factor, misalignment]
""")
    return proc, st


def check(proc: Path, st: Path):
    return session.check(dsl.load_procedure(proc), load_station(st))


def test_every_unit_is_planned_at_the_runs_poses_through_its_own_mounting(tmp_path):
    # right turned 90° about z: a tumble's "+x up" of the first unit is right's "-y up"
    proc, st = setup(tmp_path, "tumble 24", "{x: +y, y: -x, z: +z}")
    result = check(proc, st)
    assert result.ok, [d.message for d in result.diagnostics]
    left, right = (result.units[n].calibrations[0] for n in ("left", "right"))
    assert [p["pose_deg"] for p in right.positions] == [p["pose_deg"] for p in left.positions]
    view = load_station(st).view("right")
    for p in right.positions:
        a = gimbal.reading(view.geometry, np.radians([p["pose_deg"][f] for f in gimbal.FRAMES]))
        assert [p["input_g"][x] for x in "xyz"] == list(a)
    assert right.positions[1]["input_g"] != left.positions[1]["input_g"]
    assert right.rank == left.rank == (4, 4, 4)
    # right's density is half left's: every σ about half (not exactly: n = rate·dwell + 1 samples)
    assert right.predicted_sigma["bias_g"]["x"] == pytest.approx(left.predicted_sigma["bias_g"]["x"] / 2, rel=1e-3)


def test_a_scheme_one_unit_cannot_identify_is_e470_for_that_unit(tmp_path):
    # directions of the first unit: its y never points up or down; right, turned 90° about z, has its
    # x along the table's y, so at the same poses it is right's x that sees no input
    proc, st = setup(tmp_path, 'positions\n    positions: ["+x up", "x down", "+z up", "z down"]',
                     "{x: +y, y: -x, z: +z}")
    result = check(proc, st)
    e470 = sorted(d.message for d in result.diagnostics if d.code == "E470")
    assert len(e470) == 2 and not result.ok, e470
    assert e470[0].startswith("unit left (SN-L1): ") and "scale_factor.y" in e470[0]
    assert e470[1].startswith("unit right (SN-R2): ") and "scale_factor.x" in e470[1]
    assert "scale_factor.x" not in e470[0] and "scale_factor.y" not in e470[1]


def test_the_json_gives_each_units_calibration_plan(tmp_path):
    proc, st = setup(tmp_path, "tumble 24")
    out = CliRunner().invoke(main, ["check", str(proc), "--format", "json"])
    assert out.exit_code == 0, out.output
    doc = json.loads(out.output)
    units = doc["units"]
    assert doc["calibrations"] == units["left"]["calibrations"]
    (right,) = units["right"]["calibrations"]
    assert right["rank"] == [4, 4, 4] and right["sigma_position_g"]["x"] == pytest.approx(
        doc["calibrations"][0]["sigma_position_g"]["x"] / 2, rel=1e-3)
    assert [p["input_g"]["y"] for p in right["positions"]] == [-p["input_g"]["y"] for p in doc["calibrations"][0]["positions"]]


def test_the_text_gives_each_units_calibration_plan(tmp_path):
    proc, st = setup(tmp_path, 'positions\n    positions: ["+x up", "x down", "+z up", "z down"]',
                     "{x: +y, y: -x, z: +z}")
    out = CliRunner().invoke(main, ["check", str(proc)])
    text = out.output
    left, right = text.index("calibrations of unit left (SN-L1)"), text.index("calibrations of unit right (SN-R2)")
    assert left < right
    assert "not identified: misalignment_rad.xy, scale_factor.y" in text[left:right]
    assert "not identified: scale_factor.x, misalignment_rad.yx" in text[right:]
