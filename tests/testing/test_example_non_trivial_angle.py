"""A step at a non-trivial angle, compared with a tolerance; σ and the repeats of a measure.

docs/testing.md shows this file verbatim, and CI runs it (tests/testing/test_testing.py holds the two
equal). It uses the public API only (tiltlab.testing), as a user's tests would.
"""

import math
from pathlib import Path

import pytest

from tiltlab.testing import assert_as_predicted, assert_commands, assert_pose, load

PROCEDURE = load(Path(__file__).resolve().parents[2] / "procedures" / "paper-xy-resolution.yaml")


def test_step_2_turns_middle_to_1_5698_rad_and_inner_to_0_0002_rad():
    step = PROCEDURE.step(2)
    middle_deg, inner_deg = math.degrees(1.5698), math.degrees(0.0002)  # 89.9429146796..., 0.0114591559...
    # the angles went through radians: compare them with a tolerance, never with ==
    assert_commands(step.commands["table"], [
        {"command": "move_to", "frame": "outer", "angle_deg": 0.0},
        {"command": "move_to", "frame": "middle", "angle_deg": middle_deg},
        {"command": "move_to", "frame": "inner", "angle_deg": inner_deg},
    ], tol_deg=1e-9)
    assert_pose(step.pose_deg, {"outer": 0.0, "middle": 89.942915, "inner": 0.011459}, tol_deg=1e-6)
    # the encoders read the table within its accuracy (1 arcsec), in steps of its resolution
    assert_pose(step.measured_deg, {"middle": middle_deg, "inner": inner_deg}, tol_deg=1 / 3600)
    assert step.pose_deg["middle"] == pytest.approx(89.942915, abs=1e-6)  # pytest.approx works as well
    assert_as_predicted(step)


def test_step_3_measures_x_and_y_three_times_within_the_noise():
    step = PROCEDURE.step(3, dwell="5 s")  # a shorter dwell keeps the test short; the increments are the same
    assert [m.repeat for m in step.measurements] == [1, 2, 3]
    for m in step.measurements:
        assert m.axes == ("x", "y") and set(m.sigma_g) == {"x", "y"}
        assert m.move_deg == pytest.approx({"outer": 0.0, "middle": 2 / 3600, "inner": 2 / 3600})
        # near the centre of eq. (17) x and y see almost nothing of 2 arcsec (W451), z sees it in full
        assert abs(m.expected_g["x"]) < 1e-8 and m.expected_g["z"] == pytest.approx(9.696e-6, rel=1e-3)
        # what the IMU gave is the model's increment within 4 σ of the noise (here the increments are
        # far below the IMU's 10 ug dead band, so the output does not follow them: both are about 0)
        for axis in m.axes:
            assert abs(m.observed_g[axis] - m.expected_g[axis]) < 4 * m.sigma_g[axis]
    assert [d.code for d in step.predicted.diagnostics] == ["W451"]
    assert step.predicted.measurements[0].status == {"x": "degenerate", "y": "degenerate"}
    assert_as_predicted(step)
