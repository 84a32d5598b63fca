"""Step tests of procedures/calibration-tumble.yaml (the 24-position tumble calibration).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): what the step sends, where it leaves the table, and that the run does what
`tiltlab check` predicts. The procedure's dwell (60 s at each position) is shortened with `params=`.
"""

from pathlib import Path

from tiltlab.testing import assert_as_predicted, assert_commands, assert_pose, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "calibration-tumble.yaml")
SHORT = {"dwell": "1 s", "settle": "1 s"}
HOME = [{"command": "move_to", "frame": f, "angle_deg": 0.0} for f in ("outer", "middle", "inner")]


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_homes_every_frame():
    step = PROCEDURE.step(2, pose={"middle": 30.0, "inner": -12.5})
    assert_commands(step.commands["table"], HOME)
    assert_pose(step.pose_deg, {"outer": 0.0, "middle": 0.0, "inner": 0.0})
    assert_as_predicted(step)


def test_step_3_visits_the_three_circles_in_45_deg_steps_and_dwells_at_each_of_the_24_positions():
    step = PROCEDURE.step(3, params=SHORT)
    table = step.commands["table"]
    assert all(c["command"] == "move_to" for c in table) and step.commands["imu"] == []
    assert {c["frame"] for c in table} == {"middle", "inner"}  # outer stays home: the chain turns the body
    assert all(abs(c["angle_deg"] / 45.0 - round(c["angle_deg"] / 45.0)) < 1e-9 for c in table)
    assert_as_predicted(step)
    # one dwell per position: a dwell 1 s longer makes the step 24 s longer
    longer = PROCEDURE.step(3, params=dict(SHORT, dwell="2 s"))
    assert abs(longer.duration_s - step.duration_s - 24.0) < 0.05
    assert_as_predicted(longer)


def test_step_4_homes_from_where_the_tumble_leaves_the_table():
    step = PROCEDURE.step(4, params=SHORT)
    assert_commands(step.commands["table"], HOME)
    assert_pose(step.pose_deg, {"outer": 0.0, "middle": 0.0, "inner": 0.0})
    assert_as_predicted(step)
