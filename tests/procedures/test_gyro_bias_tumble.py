"""Step tests of procedures/gyro-bias-tumble.yaml (eight static poses, each sampled as `bias`).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): where the step leaves the table, and that the run does what `tiltlab check` predicts.
"""

from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "gyro-bias-tumble.yaml")
POSES = [(0, 0, 0), (180, 0, 0), (0, 180, 0), (180, 180, 0), (0, 0, 90), (0, 0, -90), (0, 90, 0), (0, -90, 0)]
SHORT = {"dwell": "2 s", "settle": "1 s"}  # shorter windows keep the tests short; the poses are the same


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def _pose(n):
    step = PROCEDURE.step(n, params=SHORT)
    o, m, i = POSES[n - 2]
    assert step.pose_deg == pytest.approx({"outer": o, "middle": m, "inner": i})
    assert not [c for c in step.commands["table"] if c["command"] == "rotate"]  # at rest
    assert_as_predicted(step)


def test_step_2_samples_x_north_z_up():
    _pose(2)


def test_step_3_samples_x_south_z_up():
    _pose(3)


def test_step_4_samples_x_north_z_down():
    _pose(4)


def test_step_5_samples_x_south_z_down():
    _pose(5)


def test_step_6_samples_x_down():
    _pose(6)


def test_step_7_samples_x_up():
    _pose(7)


def test_step_8_samples_y_up():
    _pose(8)


def test_step_9_samples_y_down():
    _pose(9)


def test_step_10_homes_the_table():
    step = PROCEDURE.step(10)
    assert step.pose_deg == pytest.approx({"outer": 0.0, "middle": 0.0, "inner": 0.0})
    assert_as_predicted(step)


def test_step_11_stops_the_imu():
    step = PROCEDURE.step(11)
    assert step.commands == {"table": [], "imu": [{"command": "imu_stop"}]}
    assert_as_predicted(step)
