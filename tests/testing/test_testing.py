"""tiltlab.testing: the public API for step tests (docs/testing.md)."""

from pathlib import Path

import pytest

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.testing import load

REPO = Path(__file__).resolve().parents[2]
EIGHT = REPO / "procedures" / "paper-triaxial-8step.yaml"


@pytest.mark.parametrize("example", ["tests/procedures/test_paper_triaxial_8step.py",
                                     "tests/testing/test_example_non_trivial_angle.py"])
def test_docs_testing_md_shows_the_test_files_ci_runs(example):
    doc = (REPO / "docs" / "testing.md").read_text(encoding="utf-8")
    assert "```python\n" + (REPO / example).read_text(encoding="utf-8") + "```" in doc, example


def test_a_range_runs_from_where_the_earlier_steps_leave_the_table():
    run = load(EIGHT).run(4, 6, dwell="2 s")
    assert run.status == "completed" and sorted(run.steps) == [4, 5, 6]
    assert run[5].measurements[0].pose_deg["middle"] == pytest.approx(90.0)
    assert run[6].pose_deg == {"outer": 0.0, "middle": 0.0, "inner": pytest.approx(2 / 3600)}  # step 5 stepped inner


def test_a_step_runs_from_a_given_pose_variables_and_imu_state(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(f"tiltlab: 1\nprocedure: p\nstation: {REPO / 'procedures' / 'stations' / 'paper.yaml'}\n"
                    "params: {dwell: 1 s, settle: 0.5 s}\nsteps:\n  - start imu\n  - move middle by a\n"
                    "  - expect table.middle > 10 deg\n  - measure: step inner by a\n    axes: [x]\n",
                    encoding="utf-8")
    p = load(path)
    step = p.step(2, pose={"middle": 20.0}, variables={"a": "2 arcsec"})
    assert step.commands["table"] == [{"command": "move_by", "frame": "middle", "delta_deg": pytest.approx(2 / 3600)}]
    assert step.pose_deg["middle"] == pytest.approx(20.0 + 2 / 3600)
    check = p.step(3, pose={"middle": 5.0}, variables={"a": "2 arcsec"})
    assert check.checks[0].passed is False and not check.passed and check.status == "completed"
    with_imu = p.step(4, pose={"middle": 45.0}, variables={"a": "2 arcsec"}, imu=True)
    (m,) = with_imu.measurements
    assert m.expected_g == pytest.approx(m.predicted_g, abs=1e-12) and m.window_n["after"] > 100
    without = p.step(4, pose={"middle": 45.0}, variables={"a": "2 arcsec"}, imu=False)
    assert without.status == "faulted" and "start imu" in without.reason


def test_a_fault_is_named_in_its_step_and_later_steps_are_not_reached(tmp_path):
    path = tmp_path / "f.yaml"
    path.write_text(f"tiltlab: 1\nprocedure: f\nstation: {REPO / 'procedures' / 'stations' / 'paper.yaml'}\n"
                    "interlocks: [\"table.middle < 10 deg\"]\nsteps:\n  - move middle to 20 deg\n  - home\n",
                    encoding="utf-8")
    run = load(path).run()
    assert run.status == "faulted" and run[1].status == "faulted" and "interlock" in run[1].reason
    assert run[2].status == "not reached"


def test_bad_input_is_an_error_with_its_place(tmp_path):
    with pytest.raises(ValueError, match="steps 1..8"):
        load(EIGHT).step(9)
    with pytest.raises(ValueError, match="unknown frame"):
        load(EIGHT).step(2, pose={"centre": 1.0})
    bad = tmp_path / "bad.yaml"
    bad.write_text("tiltlab: 1\nprocedure: b\nsteps:\n  - mvoe middle to 1 deg\n", encoding="utf-8")
    with pytest.raises(DiagnosticError):
        load(bad)
