"""The dry run on a station with several units (`imus:`): each unit checked through its own
mounting, dead band and noise; a pose that serves one unit but not another is W470."""

import textwrap

import pytest

from tiltlab.engine.app.check import check_file

STATION = """\
tiltlab: 1
station: bench
table:
  frames:
    outer:  {{axis: z}}
    middle: {{axis: x}}
    inner:  {{axis: y}}
imus:
  left:
    unit: SN-L
    mounting: {{x: +x, y: +y, z: +z}}
    output: gravity-vector
    resolution: 10 ug
    noise: {{density: 2 ug/sqrt(Hz)}}
  right:
    unit: SN-R
    mounting: {right}
    output: gravity-vector
    resolution: 5 ug
    noise: {{density: {right_noise}}}
"""

# middle at 99.5 deg, a 10 arcsec step of middle: 8 ug on y for an IMU whose y is the inner frame's y
PROCEDURE = """\
tiltlab: 1
procedure: two
station: bench.yaml
params: {step: 10 arcsec, bound: 24 ug, dwell: 120 s, settle: 5 s}
steps:
  - start imu
  - move outer to 0 deg, inner to 0 deg
  - move middle to 1.736542107055 rad
  - measure: step middle by $step
    axes: [y]
    approach: true
  - stop imu
"""


def check(tmp_path, right, right_noise="2 ug/sqrt(Hz)"):
    (tmp_path / "bench.yaml").write_text(STATION.format(right=right, right_noise=right_noise))
    (tmp_path / "two.yaml").write_text(PROCEDURE)
    return check_file(str(tmp_path / "two.yaml"))


def test_a_pose_that_serves_one_unit_but_not_another_is_w470(tmp_path):
    # right's y is the inner frame's -x: a step of middle (about x) leaves it unchanged
    result = check(tmp_path, "{x: +y, y: -x, z: +z}")
    w = [d for d in result.diagnostics if d.code == "W470"]
    assert len(w) == 1 and w[0].severity == "warning" and w[0].line == 9
    assert "right" in w[0].message and "SN-R" in w[0].message and " y" in w[0].message
    assert "left" in w[0].message  # the unit it serves
    # each unit's own increments
    left, right = result.units["left"], result.units["right"]
    assert left.measurements[0].planned.expected_g["y"] == pytest.approx(8e-6, rel=1e-6)
    assert abs(right.measurements[0].planned.expected_g["y"]) < 1e-12
    assert right.measurements[0].status["y"] == "degenerate"
    # the unit's own W451, named as that unit's, and not twice
    w451 = [d for d in result.diagnostics if d.code == "W451"]
    assert len(w451) == 1 and w451[0].message.startswith("unit right (SN-R): ")
    j = result.to_json()
    assert set(j["units"]) == {"left", "right"} and j["units"]["right"]["unit"] == "SN-R"
    assert j["units"]["left"]["measurements"][0]["increments_g"]["y"] == pytest.approx(8e-6, rel=1e-6)


def test_a_pose_that_serves_every_unit_gives_no_w470(tmp_path):
    result = check(tmp_path, "{x: -x, y: -y, z: +z}")  # 180 deg about z: -8 ug on y
    assert "W470" not in [d.code for d in result.diagnostics]
    assert result.units["right"].measurements[0].planned.expected_g["y"] == pytest.approx(-8e-6, rel=1e-6)
    # diagnostics every unit shares are told once, without a unit's name
    assert not any(d.message.startswith("unit ") for d in result.diagnostics)


def test_the_noise_of_one_unit_alone_is_w470(tmp_path):
    # the same increments, but right's noise too large for 8 ug in 120 s
    result = check(tmp_path, "{x: -x, y: -y, z: +z}", right_noise="200 ug/sqrt(Hz)")
    w = [d for d in result.diagnostics if d.code == "W470"]
    assert len(w) == 1 and "right" in w[0].message and "noise" in w[0].message
    assert any(d.code == "W452" and d.message.startswith("unit right (SN-R): ") for d in result.diagnostics)


def test_a_single_unit_station_checks_as_before(tmp_path):
    (tmp_path / "bench.yaml").write_text(textwrap.dedent(STATION.format(right="{x: +x, y: +y, z: +z}",
                                                                        right_noise="1 ug/sqrt(Hz)"))
                                         .split("imus:")[0] + "imu: {output: gravity-vector}\n")
    (tmp_path / "two.yaml").write_text(PROCEDURE)
    result = check_file(str(tmp_path / "two.yaml"))
    assert result.units == {} and "units" not in result.to_json()


def test_one_table_motion_takes_one_default_design_for_every_unit(tmp_path):
    # the measure names no design: right declares its drift, left a white term only, and the one motion
    # of the table serves both, so both take before-after-back (docs/dsl.md), the run as the check
    result = check(tmp_path, "{x: -x, y: -y, z: +z}",
                   right_noise="2 ug/sqrt(Hz), bias_instability: 0.1 ug, random_walk: 0.01 ug/sqrt(s)")
    designs = {name: {m.planned.design for m in r.measurements} for name, r in result.units.items()}
    assert designs == {"left": {"before-after-back"}, "right": {"before-after-back"}}
    assert result.units["left"].duration_s == result.units["right"].duration_s


def test_a_pose_target_is_solved_once_for_the_one_table(tmp_path):
    # the target names the first unit's y: the run moves the table to that angle for every unit, so the
    # check of the other unit must plan the same pose (its own increment there is what it is)
    (tmp_path / "bench.yaml").write_text(STATION.format(right="{x: -y, y: +x, z: +z}", right_noise="2 ug/sqrt(Hz)"))
    (tmp_path / "two.yaml").write_text(PROCEDURE.replace(
        "params: {step: 10 arcsec,",
        "params: {at: {solve: middle, move: {middle: $step}, axis: y, target: 5 ug, near: 95 deg}, step: 10 arcsec,").replace(
        "  - move middle to 1.736542107055 rad\n", "  - move middle to $at\n"))
    result = check_file(str(tmp_path / "two.yaml"))
    assert not [d for d in result.diagnostics if d.severity == "error"], [d.message for d in result.diagnostics]
    left, right = (result.units[n].measurements[0].planned for n in ("left", "right"))
    assert left.pose_deg == right.pose_deg
    assert left.expected_g["y"] == pytest.approx(5e-6, rel=1e-9)
