"""tiltlab.testing, issue by issue: what a user writing step tests from docs/testing.md relies on."""

import math
from pathlib import Path

import pytest

import tiltlab.testing as tt
from tiltlab.testing import load

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "procedures" / "stations" / "paper.yaml"

BODY = """\
tiltlab: 1
procedure: p
station: {station}
params: {{dwell: 1 s, settle: 0.5 s, target: 30 deg}}
steps:
  - start imu
  - move middle to $target
  - repeat: 3
    steps:
      - measure: step inner by 2 arcsec
        axes: [y]
  - 'log "middle at {{table.middle / 1 deg}} deg"'
  - if: table.middle > 10 deg
    then:
      - log "high"
    else:
      - log "low"
  - stop imu
  - repeat: 1
    steps:
      - measure: step inner by 2 arcsec
        axes: [y]
  - expect imu.z < 0 g
"""


@pytest.fixture(scope="module")
def proc(tmp_path_factory):
    path = tmp_path_factory.mktemp("p") / "p.yaml"
    path.write_text(BODY.format(station=PAPER), encoding="utf-8")
    return load(path)


def test_a_run_measurement_has_sigma_per_measured_axis_and_the_prediction_is_in_degrees(proc):
    step = proc.step(3)
    m = step.measurements[0]
    assert set(m.sigma_g) == {"y"} and 0 < m.sigma_g["y"] < 1e-5
    p = step.predicted.measurements[0]
    assert p.pose_deg["middle"] == pytest.approx(30.0) and p.move_deg["inner"] == pytest.approx(2 / 3600)
    assert p.sigma_g == m.sigma_g and p.increments_g == m.predicted_g


def test_measures_in_a_repeat_block_are_numbered_1_to_n(proc):
    assert [m.repeat for m in proc.step(3).measurements] == [1, 2, 3]


def test_a_nested_statements_diagnostic_is_in_the_prediction(proc):
    assert "E413" in [d.code for d in proc.step(7).predicted.diagnostics]


def test_params_on_one_step_change_the_state_the_earlier_steps_leave(proc):
    alone = proc.step(3, params={"target": "45 deg"})
    ranged = proc.run(1, 3, params={"target": "45 deg"})[3]
    assert alone.measurements[0].pose_deg["middle"] == pytest.approx(45.0)
    assert alone.pose_deg == ranged.pose_deg


def test_a_step_result_has_its_logs_and_the_branch_an_if_took(proc):
    assert proc.step(4).logs == ["middle at 30 deg"]
    step = proc.step(5)
    assert step.logs == ["high"]
    assert step.branches == [tt.Branch(line=step.branches[0].line, taken="then")]
    assert proc.step(5, pose={"middle": 5.0}).branches[0].taken == "else"


def test_a_run_is_a_sequence_of_step_results(proc):
    run = proc.run(4, 6)
    assert len(run) == 3 and [s.index for s in run] == [4, 5, 6] and run[5].index == 5


def test_diagnostic_error_is_importable_from_tiltlab_testing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tiltlab: 1\nprocedure: b\nsteps:\n  - move sideways to 3 deg\n", encoding="utf-8")
    with pytest.raises(tt.DiagnosticError):
        load(bad, PAPER)


def _forged(step, **changes):
    import dataclasses
    return dataclasses.replace(step, **changes)


def test_assert_as_predicted_compares_commands_and_the_measurement_count_in_a_sentence(proc):
    step = proc.step(3)
    tt.assert_as_predicted(step)
    with pytest.raises(AssertionError, match=r"step 3: 3 measurements predicted, the run made 2"):
        tt.assert_as_predicted(_forged(step, measurements=step.measurements[:2]))
    moved = proc.step(2)
    wrong = {"table": [{"command": "move_to", "frame": "middle", "angle_deg": 31.0}], "imu": []}
    with pytest.raises(AssertionError, match=r"step 2: table command 1 .*angle_deg.* predicted 30.*got 31"):
        tt.assert_as_predicted(_forged(moved, commands=wrong))


def test_commands_and_poses_compare_with_a_tolerance_at_a_non_trivial_angle(proc):
    step = proc.step(2, params={"target": "30.000001 deg"})
    tt.assert_commands(step.commands["table"], [{"command": "move_to", "frame": "middle", "angle_deg": 30.000001}])
    tt.assert_pose(step.pose_deg, {"outer": 0.0, "middle": 30.000001, "inner": 0.0})
    with pytest.raises(AssertionError, match=r"middle: expected 30\.1 deg, got 30\.000001 deg"):
        tt.assert_pose(step.pose_deg, {"outer": 0.0, "middle": 30.1, "inner": 0.0})
    with pytest.raises(AssertionError, match=r"command 1 angle_deg: expected 30 deg, got 30.000001 deg"):
        tt.assert_commands(step.commands["table"], [{"command": "move_to", "frame": "middle", "angle_deg": 30.0}],
                           tol_deg=1e-9)


def test_variables_take_text_values(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(f"tiltlab: 1\nprocedure: t\nstation: {PAPER}\nsteps:\n  - set mode = \"slow\"\n"
                    "  - 'log \"mode {mode}\"'\n", encoding="utf-8")
    assert load(path).step(2, variables={"mode": "fast"}).logs == ["mode fast"]


def test_an_expect_on_the_imu_with_the_imu_stopped_is_warned_by_the_dry_run(proc):
    codes = [d.code for d in proc.step(8).predicted.diagnostics]
    assert "W461" in codes
