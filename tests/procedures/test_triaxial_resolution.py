"""Step tests of procedures/triaxial-resolution.yaml (x, y and z rungs from 5 to 20 ug).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): what the step sends, where it leaves the table, and that the run does what
`tiltlab check` predicts (pose to 1e-9 deg, duration within 1 %, increments to 1e-12 g).
"""

import math
from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "triaxial-resolution.yaml")


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_puts_outer_and_inner_at_0_deg():
    step = PROCEDURE.step(2)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("outer", 0.0), ("inner", 0.0)]
    assert_as_predicted(step)


def test_step_3_turns_the_middle_frame_to_90_976557_deg():
    step = PROCEDURE.step(3)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.587840463127)))]
    assert step.pose_deg["middle"] == pytest.approx(90.976557, abs=1e-6)
    assert_as_predicted(step)


def test_step_4_measures_xy_at_the_5_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(4, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:2]] == ['middle', 'inner']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('x', 'y') and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["x"]) == pytest.approx(5e-6, rel=0.01)
        assert abs(m.expected_g["y"]) == pytest.approx(5e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_5_turns_the_middle_frame_to_91_567612_deg():
    step = PROCEDURE.step(5)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.598156325027)))]
    assert step.pose_deg["middle"] == pytest.approx(91.567612, abs=1e-6)
    assert_as_predicted(step)


def test_step_6_measures_xy_at_the_8_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(6, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:2]] == ['middle', 'inner']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('x', 'y') and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["x"]) == pytest.approx(8e-6, rel=0.01)
        assert abs(m.expected_g["y"]) == pytest.approx(8e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_7_turns_the_middle_frame_to_92_45453_deg():
    step = PROCEDURE.step(7)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.613635953623)))]
    assert step.pose_deg["middle"] == pytest.approx(92.45453, abs=1e-6)
    assert_as_predicted(step)


def test_step_8_measures_xy_at_the_12_5_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(8, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:2]] == ['middle', 'inner']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('x', 'y') and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["x"]) == pytest.approx(12.5e-6, rel=0.01)
        assert abs(m.expected_g["y"]) == pytest.approx(12.5e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_9_turns_the_middle_frame_to_93_934145_deg():
    step = PROCEDURE.step(9)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(1.639460104101)))]
    assert step.pose_deg["middle"] == pytest.approx(93.934145, abs=1e-6)
    assert_as_predicted(step)


def test_step_10_measures_xy_at_the_20_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(10, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:2]] == ['middle', 'inner']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('x', 'y') and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["x"]) == pytest.approx(20e-6, rel=0.01)
        assert abs(m.expected_g["y"]) == pytest.approx(20e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_11_turns_the_middle_frame_to_0_976557_deg():
    step = PROCEDURE.step(11)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(0.017044136332)))]
    assert step.pose_deg["middle"] == pytest.approx(0.976557, abs=1e-6)
    assert_as_predicted(step)


def test_step_12_measures_z_at_the_5_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(12, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('z',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["z"]) == pytest.approx(5e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_13_turns_the_middle_frame_to_1_567612_deg():
    step = PROCEDURE.step(13)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(0.027359998232)))]
    assert step.pose_deg["middle"] == pytest.approx(1.567612, abs=1e-6)
    assert_as_predicted(step)


def test_step_14_measures_z_at_the_8_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(14, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('z',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["z"]) == pytest.approx(8e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_15_turns_the_middle_frame_to_2_45453_deg():
    step = PROCEDURE.step(15)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(0.042839626828)))]
    assert step.pose_deg["middle"] == pytest.approx(2.45453, abs=1e-6)
    assert_as_predicted(step)


def test_step_16_measures_z_at_the_12_5_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(16, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('z',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["z"]) == pytest.approx(12.5e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_17_turns_the_middle_frame_to_3_934145_deg():
    step = PROCEDURE.step(17)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("middle", pytest.approx(math.degrees(0.068663777307)))]
    assert step.pose_deg["middle"] == pytest.approx(3.934145, abs=1e-6)
    assert_as_predicted(step)


def test_step_18_measures_z_at_the_20_ug_rung_twice_after_an_approach_with_a_back_window():
    step = PROCEDURE.step(18, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    # the approach: out by the excursion and back on each stepped frame, before the first repeat
    assert [c["frame"] for c in step.commands["table"][:1]] == ['middle']
    assert [m.repeat for m in step.measurements] == [1, 2]
    for m in step.measurements:
        assert m.axes == ('z',) and set(m.window_n) == {"before", "after", "back"}
        assert abs(m.expected_g["z"]) == pytest.approx(20e-6, rel=0.01)
    assert_as_predicted(step)


def test_step_19_homes_every_frame():
    step = PROCEDURE.step(19)
    assert [(c["command"], c["angle_deg"]) for c in step.commands["table"]] == [("move_to", 0.0)] * 3
    assert step.pose_deg == {"outer": 0.0, "middle": 0.0, "inner": 0.0}
    assert_as_predicted(step)


def test_step_20_stops_the_imu():
    step = PROCEDURE.step(20)
    assert step.commands == {"table": [], "imu": [{"command": "imu_stop"}]}
    assert_as_predicted(step)
