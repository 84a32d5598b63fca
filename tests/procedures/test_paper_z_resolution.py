"""Step tests of procedures/paper-z-resolution.yaml (the paper's Table 4: z at three poses).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): what the step sends, where it leaves the table, and that the run does what
`tiltlab check` predicts (pose to 1e-9 deg, duration within 1 %, increments to 1e-12 g).
"""

import math
from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "paper-z-resolution.yaml")


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_goes_to_the_first_pose_of_table_4():
    step = PROCEDURE.step(2)
    targets = [("outer", 0), ("middle", math.degrees(0.0005)), ("inner", math.degrees(0.0002))]
    assert [c["frame"] for c in step.commands["table"]] == [f for f, _ in targets]
    assert [c["angle_deg"] for c in step.commands["table"]] == pytest.approx([a for _, a in targets])
    for frame, angle in targets:
        assert step.pose_deg[frame] == pytest.approx(angle, abs=1e-9)
    assert_as_predicted(step)


def test_step_3_measures_z_three_times_at_the_first_pose():
    step = PROCEDURE.step(3, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    assert [(c["command"], c["frame"]) for c in step.commands["table"]][:2] == [('move_by', 'inner'), ('move_by', 'middle')]
    assert [m.repeat for m in step.measurements] == [1, 2, 3]
    assert all(m.axes == ('z',) for m in step.measurements)
    assert all(min(m.window_n.values()) > 0 for m in step.measurements)  # every window holds samples
    assert_as_predicted(step)


def test_step_4_goes_to_the_second_pose():
    step = PROCEDURE.step(4)
    targets = [("middle", math.degrees(0.0003)), ("inner", math.degrees(0.0003))]
    assert [c["frame"] for c in step.commands["table"]] == [f for f, _ in targets]
    assert [c["angle_deg"] for c in step.commands["table"]] == pytest.approx([a for _, a in targets])
    for frame, angle in targets:
        assert step.pose_deg[frame] == pytest.approx(angle, abs=1e-9)
    assert_as_predicted(step)


def test_step_5_measures_z_three_times_at_the_second_pose():
    step = PROCEDURE.step(5, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    assert [(c["command"], c["frame"]) for c in step.commands["table"]][:2] == [('move_by', 'inner'), ('move_by', 'middle')]
    assert [m.repeat for m in step.measurements] == [1, 2, 3]
    assert all(m.axes == ('z',) for m in step.measurements)
    assert all(min(m.window_n.values()) > 0 for m in step.measurements)  # every window holds samples
    assert_as_predicted(step)


def test_step_6_goes_to_the_third_pose():
    step = PROCEDURE.step(6)
    targets = [("middle", math.degrees(0.0003)), ("inner", math.degrees(-0.0004))]
    assert [c["frame"] for c in step.commands["table"]] == [f for f, _ in targets]
    assert [c["angle_deg"] for c in step.commands["table"]] == pytest.approx([a for _, a in targets])
    for frame, angle in targets:
        assert step.pose_deg[frame] == pytest.approx(angle, abs=1e-9)
    assert_as_predicted(step)


def test_step_7_measures_z_three_times_at_the_third_pose():
    step = PROCEDURE.step(7, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    assert [(c["command"], c["frame"]) for c in step.commands["table"]][:2] == [('move_by', 'inner'), ('move_by', 'middle')]
    assert [m.repeat for m in step.measurements] == [1, 2, 3]
    assert all(m.axes == ('z',) for m in step.measurements)
    assert all(min(m.window_n.values()) > 0 for m in step.measurements)  # every window holds samples
    assert_as_predicted(step)


def test_step_8_homes_every_frame():
    step = PROCEDURE.step(8)
    assert [(c["command"], c["angle_deg"]) for c in step.commands["table"]] == [("move_to", 0.0)] * 3
    assert step.pose_deg == {"outer": 0.0, "middle": 0.0, "inner": 0.0}
    assert_as_predicted(step)


def test_step_9_stops_the_imu():
    step = PROCEDURE.step(9)
    assert step.commands == {"table": [], "imu": [{"command": "imu_stop"}]}
    assert_as_predicted(step)
