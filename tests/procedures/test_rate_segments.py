"""Step tests of procedures/rate-segments.yaml (a timed and an open rate segment between two 8 ug
measurements on y).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): what the step sends, where it leaves the table, and that the run does what
`tiltlab check` predicts.
"""

import math
from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "rate-segments.yaml")
MIDDLE = math.degrees(1.736542107055)


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_puts_outer_and_inner_at_0_deg():
    step = PROCEDURE.step(2)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("outer", 0.0), ("inner", 0.0)]
    assert_as_predicted(step)


def test_step_3_turns_the_middle_frame_to_99_496534_deg():
    step = PROCEDURE.step(3)
    assert step.pose_deg["middle"] == pytest.approx(99.496534, abs=1e-6)
    assert_as_predicted(step)


def test_step_4_measures_8_ug_on_y_before_the_segments():
    step = PROCEDURE.step(4, dwell="5 s")  # a shorter dwell keeps the test short; the increment is the same
    (m,) = step.measurements
    assert m.axes == ("y",) and abs(m.expected_g["y"]) == pytest.approx(8e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_5_turns_the_outer_frame_once_at_the_rate_parameter_and_brakes():
    step = PROCEDURE.step(5)
    assert step.commands["table"] == [{"command": "rotate", "frame": "outer", "rate_deg_s": pytest.approx(10.0)},
                                      {"command": "brake", "frame": "outer"}]
    # 36 s at 10 deg/s and the two ramps at 20 deg/s^2 (0.5 s each, 2.5 deg each): 365 deg
    assert step.pose_deg["outer"] == pytest.approx(365.0, abs=1e-3)
    assert step.duration_s == pytest.approx(37.0, abs=0.7)  # the ramps, the turn, the servo settling
    assert_as_predicted(step)


def test_step_6_places_the_outer_frame_at_0_deg_again():
    step = PROCEDURE.step(6)
    assert step.commands["table"] == [{"command": "move_to", "frame": "outer", "angle_deg": 0.0}]
    assert_as_predicted(step)


def test_step_7_samples_while_the_inner_frame_turns_until_its_stop():
    step = PROCEDURE.step(7)
    assert step.commands["table"] == [{"command": "rotate", "frame": "inner", "rate_deg_s": pytest.approx(-10.0)},
                                      {"command": "brake", "frame": "inner"}]
    # the ramp (0.5 s), the 30 s window, the brake (0.5 s): -10 deg/s for 30.5 s, to the scan
    assert step.pose_deg["inner"] == pytest.approx(-305.0, abs=0.2)
    assert_as_predicted(step)


def test_step_8_places_the_inner_frame_at_0_deg_again():
    step = PROCEDURE.step(8)
    assert step.commands["table"] == [{"command": "move_to", "frame": "inner", "angle_deg": 0.0}]
    assert_as_predicted(step)


def test_step_9_returns_the_middle_frame_to_the_same_pose():
    step = PROCEDURE.step(9)
    assert step.pose_deg == pytest.approx({"outer": 0.0, "middle": MIDDLE, "inner": 0.0})
    assert_as_predicted(step)


def test_step_10_measures_8_ug_on_y_after_the_segments():
    step = PROCEDURE.step(10, dwell="5 s")
    (m,) = step.measurements
    assert abs(m.expected_g["y"]) == pytest.approx(8e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_11_homes_the_table():
    step = PROCEDURE.step(11)
    assert step.pose_deg == pytest.approx({"outer": 0.0, "middle": 0.0, "inner": 0.0})
    assert_as_predicted(step)


def test_step_12_stops_the_imu():
    step = PROCEDURE.step(12)
    assert step.commands == {"table": [], "imu": [{"command": "imu_stop"}]}
    assert_as_predicted(step)


def test_a_range_cannot_start_while_a_frame_turns(tmp_path):
    text = (Path(__file__).resolve().parents[2] / "procedures" / "rate-segments.yaml").read_text(encoding="utf-8")
    text = text.replace("  - repeat: 1                              # one step: the segment, what runs during it, its stop\n"
                        "    steps:\n      - rotate inner at -$rate\n      - sample 30 s as turning            # the IMU while the inner frame turns\n"
                        "      - stop inner\n",
                        "  - rotate inner at -$rate\n  - sample 30 s\n  - stop inner\n")
    text = text.replace("station: stations/paper.yaml",
                        f"station: {Path(__file__).resolve().parents[2] / 'procedures' / 'stations' / 'paper.yaml'}")
    path = tmp_path / "split.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match="step 8 begins with the inner frame turning"):
        load(path).step(8)
