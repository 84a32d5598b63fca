"""Step tests of procedures/paper-triaxial-8step.yaml (the paper's 8-step tri-axial process).

Each test runs one step on the station's simulation, from the pose the earlier steps leave, and
checks what the step sends to the drivers, where it leaves the table, and that the run does what
`tiltlab check` predicts. Only the public API (tiltlab.testing) is used: this file is the model for
a user's tests (docs/testing.md).
"""

from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "paper-triaxial-8step.yaml")


def test_step_1_starts_the_imu_and_moves_nothing():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_turns_the_outer_frame_to_0_deg():
    step = PROCEDURE.step(2)
    assert step.commands["table"] == [{"command": "move_to", "frame": "outer", "angle_deg": 0.0}]
    assert_as_predicted(step)


def test_step_3_turns_the_inner_frame_to_0_deg():
    step = PROCEDURE.step(3)
    assert step.commands["table"] == [{"command": "move_to", "frame": "inner", "angle_deg": 0.0}]
    assert_as_predicted(step)


def test_step_4_turns_the_middle_frame_to_90_deg():
    step = PROCEDURE.step(4)
    assert step.commands["table"] == [{"command": "move_to", "frame": "middle", "angle_deg": 90.0}]
    assert step.pose_deg == {"outer": 0.0, "middle": 90.0, "inner": 0.0}
    assert step.measured_deg["middle"] == pytest.approx(90.0, abs=1 / 3600)  # within the frame's accuracy
    assert_as_predicted(step)


def test_step_5_steps_inner_and_middle_by_2_arcsec_and_measures_x_and_y():
    step = PROCEDURE.step(5, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    assert [c["command"] for c in step.commands["table"]] == ["move_by", "move_by"]
    (m,) = step.measurements
    assert m.axes == ("x", "y") and m.pose_deg == {"outer": 0.0, "middle": 90.0, "inner": 0.0}
    # at the centre of the effective range the measured axes see second-order increments only (W451)
    assert abs(m.expected_g["x"]) < 1e-9 and abs(m.expected_g["y"]) < 1e-9
    assert [d.code for d in step.predicted.diagnostics] == ["W451"]
    assert_as_predicted(step)


def test_step_6_turns_the_middle_frame_back_to_0_deg():
    step = PROCEDURE.step(6)
    assert step.commands["table"] == [{"command": "move_to", "frame": "middle", "angle_deg": 0.0}]
    assert_as_predicted(step)


def test_step_7_steps_middle_by_2_arcsec_and_measures_z():
    step = PROCEDURE.step(7, dwell="5 s")
    (m,) = step.measurements
    assert m.axes == ("z",) and abs(m.expected_g["z"]) < 1e-9
    assert m.expected_g["y"] == pytest.approx(-9.696e-6, rel=1e-3)  # the unmeasured y axis sees 2 arcsec in full
    assert_as_predicted(step)


def test_step_8_homes_every_frame():
    step = PROCEDURE.step(8, pose={"middle": 30.0})  # from any pose
    assert [c["frame"] for c in step.commands["table"]] == ["outer", "middle", "inner"]
    assert all(c == {"command": "move_to", "frame": c["frame"], "angle_deg": 0.0} for c in step.commands["table"])
    assert step.pose_deg == {"outer": 0.0, "middle": 0.0, "inner": 0.0}
    assert_as_predicted(step)
