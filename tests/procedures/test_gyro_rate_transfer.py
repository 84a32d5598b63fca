"""Step tests of procedures/gyro-rate-transfer.yaml (each gyro axis along a turning frame at ± rates).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): what the step sends, where it leaves the table, and that the run does what
`tiltlab check` predicts.
"""

from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "gyro-rate-transfer.yaml")
RATES = [30.0, -30.0, 90.0, -90.0, 180.0, -180.0, 270.0, -270.0]


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_homes_the_table():
    step = PROCEDURE.step(2)
    assert step.pose_deg == pytest.approx({"outer": 0.0, "middle": 0.0, "inner": 0.0})
    assert_as_predicted(step)


def _segments(step, frame):
    rotates = [c for c in step.commands["table"] if c["command"] == "rotate"]
    assert [c["frame"] for c in rotates] == [frame] * 8
    assert [c["rate_deg_s"] for c in rotates] == pytest.approx(RATES)
    assert all(c["sampled_as"] == "rate" for c in rotates)  # each a measured segment
    assert [c["command"] for c in step.commands["table"]].count("brake") == 8


def _turns(n, frame):
    step = PROCEDURE.step(n, params={"time": "12.1 s"})  # shorter: 1 whole turn at 30 deg/s
    _segments(step, frame)
    assert_as_predicted(step)


def test_step_3_turns_the_outer_frame():  # the z gyro
    _turns(3, "outer")


def test_step_4_places_the_outer_frame_at_0_deg_again():
    step = PROCEDURE.step(4)
    assert step.commands["table"] == [{"command": "move_to", "frame": "outer", "angle_deg": 0.0}]
    assert_as_predicted(step)


def test_step_5_turns_the_middle_frame():  # the x gyro
    _turns(5, "middle")


def test_step_6_places_the_middle_frame_at_0_deg_again():
    step = PROCEDURE.step(6)
    assert step.commands["table"] == [{"command": "move_to", "frame": "middle", "angle_deg": 0.0}]
    assert_as_predicted(step)


def test_step_7_turns_the_inner_frame():  # the y gyro
    _turns(7, "inner")


def test_step_8_homes_the_table():
    step = PROCEDURE.step(8)
    assert step.pose_deg == pytest.approx({"outer": 0.0, "middle": 0.0, "inner": 0.0})
    assert_as_predicted(step)


def test_step_9_stops_the_imu():
    step = PROCEDURE.step(9)
    assert step.commands == {"table": [], "imu": [{"command": "imu_stop"}]}
    assert_as_predicted(step)
