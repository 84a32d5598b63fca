"""Step tests of procedures/resolution-staircase.yaml (the y rungs from 2 to 20 ug).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): what the step sends, where it leaves the table, and that the run does what
`tiltlab check` predicts (pose to 1e-9 deg, duration within 1 %, increments to 1e-12 g).
"""

import math
from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "resolution-staircase.yaml")


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_puts_outer_and_inner_at_0_deg():
    step = PROCEDURE.step(2)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("outer", 0.0), ("inner", 0.0)]
    assert_as_predicted(step)


def test_step_3_turns_the_middle_frame_to_92_362903_deg():
    step = PROCEDURE.step(3)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.612036757095)))]
    assert step.pose_deg["middle"] == pytest.approx(92.362903, abs=1e-6)
    assert_as_predicted(step)


def test_step_4_measures_the_2_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(4, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('y',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["y"]) == pytest.approx(2e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_5_turns_the_middle_frame_to_95_918188_deg():
    step = PROCEDURE.step(5)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.674088194285)))]
    assert step.pose_deg["middle"] == pytest.approx(95.918188, abs=1e-6)
    assert_as_predicted(step)


def test_step_6_measures_the_5_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(6, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('y',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["y"]) == pytest.approx(5e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_7_turns_the_middle_frame_to_99_496534_deg():
    step = PROCEDURE.step(7)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.736542107055)))]
    assert step.pose_deg["middle"] == pytest.approx(99.496534, abs=1e-6)
    assert_as_predicted(step)


def test_step_8_measures_the_8_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(8, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('y',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["y"]) == pytest.approx(8e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_9_turns_the_middle_frame_to_104_940012_deg():
    step = PROCEDURE.step(9)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.831548722423)))]
    assert step.pose_deg["middle"] == pytest.approx(104.940012, abs=1e-6)
    assert_as_predicted(step)


def test_step_10_measures_the_12_5_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(10, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('y',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["y"]) == pytest.approx(12.5e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_11_turns_the_middle_frame_to_114_362452_deg():
    step = PROCEDURE.step(11)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.996001320741)))]
    assert step.pose_deg["middle"] == pytest.approx(114.362452, abs=1e-6)
    assert_as_predicted(step)


def test_step_12_measures_the_20_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(12, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('y',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["y"]) == pytest.approx(20e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_13_homes_every_frame():
    step = PROCEDURE.step(13)
    assert [(c["command"], c["angle_deg"]) for c in step.commands["table"]] == [("move_to", 0.0)] * 3
    assert step.pose_deg == {"outer": 0.0, "middle": 0.0, "inner": 0.0}
    assert_as_predicted(step)


def test_step_14_stops_the_imu():
    step = PROCEDURE.step(14)
    assert step.commands == {"table": [], "imu": [{"command": "imu_stop"}]}
    assert_as_predicted(step)
