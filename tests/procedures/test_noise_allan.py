"""Step tests of procedures/noise-allan.yaml (an eight-hour hold for the Allan deviation).

One test per top-level step, on the station's simulation, with the public API only (tiltlab.testing,
docs/testing.md): what the step sends, where it leaves the table, and that the run does what
`tiltlab check` predicts (pose to 1e-9 deg, duration within 1 %, increments to 1e-12 g).
"""

from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "noise-allan.yaml")


def test_step_1_starts_the_imu():
    step = PROCEDURE.step(1)
    assert step.commands == {"table": [], "imu": [{"command": "imu_start"}]}
    assert_as_predicted(step)


def test_step_2_puts_every_frame_at_0_deg():
    step = PROCEDURE.step(2)
    assert [(c["frame"], c["angle_deg"]) for c in step.commands["table"]] == [("outer", 0.0), ("middle", 0.0), ("inner", 0.0)]
    assert_as_predicted(step)


def test_step_3_settles_for_the_settle_parameter():
    step = PROCEDURE.step(3)
    assert step.commands == {"table": [], "imu": []}
    assert step.duration_s == pytest.approx(30.0, abs=0.05)
    assert_as_predicted(step)


def test_step_4_holds_still_and_samples_for_the_hold_parameter():
    step = PROCEDURE.step(4, params={"hold": "20 s"})  # eight hours in the procedure; 20 s here
    assert step.commands == {"table": [], "imu": []}
    assert step.duration_s == pytest.approx(20.0, abs=0.05)
    assert_as_predicted(step)


def test_step_5_stops_the_imu():
    step = PROCEDURE.step(5)
    assert step.commands == {"table": [], "imu": [{"command": "imu_stop"}]}
    assert_as_predicted(step)
