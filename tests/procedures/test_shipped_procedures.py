"""The shipped procedures: they check clean on the paper station, print every increment, and the
staircase's poses are what the model's inverse says."""

import json
import math
import re
from pathlib import Path

import pytest

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.schema import schema_json
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.pose_target import solve_params
from tiltlab.engine.model.station import load_station

REPO = Path(__file__).resolve().parents[2]

PROCEDURES = sorted((REPO / "procedures").glob("*.yaml"))
PAPER = load_station(REPO / "procedures/stations/paper.yaml")


def test_the_four_procedures_are_shipped():
    assert {p.stem for p in PROCEDURES} >= {"paper-triaxial-8step", "paper-xy-resolution", "paper-z-resolution",
                                            "resolution-staircase", "noise-allan", "triaxial-resolution"}


@pytest.mark.parametrize("path", PROCEDURES, ids=lambda p: p.stem)
def test_shipped_procedure_checks_without_errors(path):
    proc = dsl.load_procedure(path)
    result = checker.check(proc, checker.resolve_station(proc, None))
    assert result.ok, [d.message for d in result.errors]
    # noise-allan is a static hold: its result is the Allan deviation, not increments; a calibration procedure
    # (docs/calibration.md) calibrates, fully identified
    # the gyro procedures measure rates (measured rate segments) or sample a bias at rest
    assert (result.measurements or result.calibrations or result.rate_windows
            or path.stem in ("noise-allan", "gyro-bias-tumble"))
    assert all(set(m.planned.expected_g) == {"x", "y", "z"} for m in result.measurements)
    assert all("exceeds" not in m.status.values() for m in result.measurements)
    assert all(not c.unidentified and c.rank == c.needed for c in result.calibrations)


@pytest.mark.parametrize("path", PROCEDURES, ids=lambda p: p.stem)
def test_shipped_procedure_points_editors_at_the_schema(path):
    first = path.read_text(encoding="utf-8").splitlines()[0]
    m = re.fullmatch(r"# yaml-language-server: \$schema=(\S+)", first)
    assert m and (path.parent / m.group(1)).resolve() == Path(REPO / "procedures/tiltlab.schema.json").resolve()


def test_the_shipped_schema_file_is_what_tiltlab_schema_prints():
    assert Path(REPO / "procedures/tiltlab.schema.json").read_text(encoding="utf-8") == schema_json()


def _poses_and_rungs(proc):
    """(middle angle, rung label) for each measure, the pose from the move just before it (a pose
    target's angle as the check and the run solve it: engine/model/pose_target.py)."""
    out, middle = [], None
    solved, _ = solve_params({p.name: p.value for p in proc.params}, PAPER.geometry)
    for step in proc.steps:
        s = step.stmt
        if isinstance(s, ir.Move):
            for t in s.targets:
                if t.frame == "middle" and not t.relative:
                    middle = solved[t.value.name].value if isinstance(t.value, ir.Name) else t.value.value
        if isinstance(s, ir.Measure):
            out.append((middle, s.label, s))
    return out


def test_staircase_poses_are_the_models_inverse():
    proc = dsl.load_procedure(REPO / "procedures/resolution-staircase.yaml")
    step = proc.param("step").value.value
    rungs = _poses_and_rungs(proc)
    assert [label for _, label, _ in rungs] == ["2 ug", "5 ug", "8 ug", "12.5 ug", "20 ug"]
    for middle, label, measure in rungs:
        target = float(label.split()[0]) * 1e-6
        roots = model.angle_for_increment(PAPER.geometry, [0, 0, 0], [0, step, 0], "y", target, "middle")
        expected = min(r for r in roots if r > math.pi / 2)  # the root just above 90 deg, as the file says
        assert middle == pytest.approx(expected, abs=1e-11), label
        assert measure.axes == ("y",) and measure.move.targets[0].frame == "middle"


def test_staircase_increments_are_the_rungs_every_repeat():
    proc = dsl.load_procedure(REPO / "procedures/resolution-staircase.yaml")
    result = checker.check(proc, PAPER)
    assert result.ok and not result.diagnostics
    got = [m.planned.expected_g["y"] for m in result.measurements]
    want = [r * 1e-6 for r in (2, 5, 8, 12.5, 20) for _ in range(2)]
    assert got == pytest.approx(want, rel=1e-9)


def test_every_staircase_rung_is_decidable_by_the_reports_rule_with_margin():
    """No W452 (above), and with room: 3σ at most 80 % of half the rung, as the file's comment says, so
    the σ the report estimates from the samples may come out larger and still judge the rung."""
    from tiltlab.engine.model import criteria

    result = checker.check(dsl.load_procedure(REPO / "procedures/resolution-staircase.yaml"), PAPER)
    for m in result.measurements:
        e = m.planned.expected_g["y"]
        assert criteria.decidable(e, m.sigma_g / 0.8), (e, m.dwell_s)


def _first_repeat_poses(path):
    result = checker.check(dsl.load_procedure(path), PAPER)
    return [tuple(m.pose_rad[1:]) for m in result.measurements if m.planned.repeat == 1]  # (middle, inner)


def _table_poses(table):
    seen = []
    for row in table["rows"]:
        if (row[0], row[1]) not in seen:
            seen.append((row[0], row[1]))
    return seen


def test_paper_experiment_poses_are_the_papers_alpha_middle_beta_inner():
    tables = json.loads(Path(REPO / "tests/data/paper_tables.json").read_text())
    for name, table in (("paper-xy-resolution", "table3_xy_experiment"), ("paper-z-resolution", "table4_z_experiment")):
        got, want = _first_repeat_poses(REPO / f"procedures/{name}.yaml"), _table_poses(tables[table])
        assert len(got) == len(want) and all(g == pytest.approx(w, rel=1e-15, abs=1e-15) for g, w in zip(got, want))


def test_the_8_step_file_cites_each_of_the_papers_steps():
    tables = json.loads(Path(REPO / "tests/data/paper_tables.json").read_text())
    text = Path(REPO / "procedures/paper-triaxial-8step.yaml").read_text(encoding="utf-8")
    for i, _ in enumerate(tables["eight_step_process"], 1):
        assert f"# Step {i}:" in text
    assert len(dsl.load_procedure(REPO / "procedures/paper-triaxial-8step.yaml").steps) == len(tables["eight_step_process"])


def test_the_xy_files_third_pose_is_too_short_a_move_to_re_centre_the_dead_band():
    """As its comment says: a move re-centres the simulated dead band only when its peak rate
    √(max_accel·d) exceeds breakaway_rate; the second pose's reposition does, the third's does not."""
    from tiltlab.drivers.sim.imu import ImuSimParams

    text = Path(REPO / "procedures/paper-xy-resolution.yaml").read_text(encoding="utf-8")
    assert "breakaway_rate^2/max_accel" in text and "= 0.05 deg on this station" in text
    breakaway = ImuSimParams.from_station(PAPER).breakaway_rate
    result = checker.check(dsl.load_procedure(REPO / "procedures/paper-xy-resolution.yaml"), PAPER)
    firsts = [m.planned for m in result.measurements if m.planned.repeat == 1]
    lasts = [m.planned for m in result.measurements if m.planned.repeat == 3]

    def recentres(before, after):
        return any(math.sqrt(PAPER.gimbals[k].max_accel
                             * math.radians(abs(after.pose_deg[f] - before.pose_deg[f] - before.move_deg[f])))
                   > breakaway for k, f in enumerate(("outer", "middle", "inner")))

    assert math.degrees(breakaway ** 2 / PAPER.gimbals[1].max_accel) == pytest.approx(0.05)
    assert recentres(lasts[0], firsts[1]) and not recentres(lasts[1], firsts[2])
    moved = [abs(firsts[2].pose_deg[f] - lasts[1].pose_deg[f] - lasts[1].move_deg[f]) for f in ("middle", "inner")]
    assert moved == pytest.approx([0.0442, 0.0475], abs=5e-4)


def test_triaxial_poses_are_the_models_inverse_inside_the_papers_ranges():
    """x, y together (inner and middle stepped), then z (middle stepped): each pose gives the measured
    axes the rung as a first-order increment, inside the paper's printed eq. (17)/(18) (no W458)."""
    proc = dsl.load_procedure("procedures/triaxial-resolution.yaml")
    step = proc.param("step").value.value
    rungs = _poses_and_rungs(proc)
    labels = [label for _, label, _ in rungs]
    assert labels == [f"x y {e} ug" for e in ("5", "8", "12.5", "20")] + [f"z {e} ug" for e in ("5", "8", "12.5", "20")]
    for middle, label, measure in rungs:
        target = float(label.split()[-2]) * 1e-6
        if measure.axes == ("x", "y"):
            move, axis, lo = [0, step, step], "y", math.pi / 2
        else:
            move, axis, lo = [0, step, 0], "z", 0.0
        roots = model.angle_for_increment(PAPER.geometry, [0, 0, 0], move, axis, target, "middle")
        assert middle == pytest.approx(min(r for r in roots if r > lo), abs=1e-11), label
    result = checker.check(proc, PAPER)
    assert result.ok and not result.diagnostics
    for m in result.measurements:
        e = float(m.planned.label.split()[-2]) * 1e-6
        for a in m.planned.axes:  # first order: the linearised increment is the exact one within 0.1 ug
            assert abs(m.planned.expected_g[a]) == pytest.approx(e, rel=0.01)
            assert m.linear_g[a] == pytest.approx(m.planned.expected_g[a], abs=0.1e-6)


def test_the_resolution_procedures_make_every_repeat_a_first_step_and_cancel_drift():
    for path in ("procedures/triaxial-resolution.yaml", "procedures/resolution-staircase.yaml"):
        result = checker.check(dsl.load_procedure(path), PAPER)
        assert result.measurements
        for m in result.measurements:
            p = m.planned
            assert p.design == "before-after-back" and set(p.history.values()) == {"first-step"}, (path, p.step)
        assert not [d for d in result.diagnostics if d.code in ("W452", "W460")]


def test_the_main_job_takes_under_an_hour_of_station_time():
    result = checker.check(dsl.load_procedure("procedures/triaxial-resolution.yaml"), PAPER)
    assert result.duration_s < 3600
