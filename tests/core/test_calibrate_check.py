"""`calibrate:` in the language and in `tiltlab check`: the schemes expand to poses on the station's own
chain, the parser points at every mistake, and the check knows before the run what a scheme identifies."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from runtime_helpers import PAPER_STATION, station_variant, write_procedure

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import calibration_fit as cal
from tiltlab.engine.model import orientation_schemes as schemes
from tiltlab.engine.model.gimbal import Geometry
from tiltlab.engine.model.station import load_station

PAPER = load_station(PAPER_STATION)
TILTLAB = [sys.executable, "-m", "tiltlab.engine.cli.entry"]


def proc_text(block: str, station=PAPER_STATION) -> str:
    return (f"tiltlab: 1\nprocedure: cal\nstation: {station}\nparams: {{dwell: 60 s, settle: 5 s}}\n"
            f"steps:\n  - start imu\n{block}")


def check(block: str, station=PAPER_STATION):
    proc = dsl.parse_procedure(proc_text(block, station), "cal.yaml")
    return checker.check(proc, load_station(station))


def first_error(block: str):
    with pytest.raises(DiagnosticError) as e:
        dsl.parse_procedure(proc_text(block), "cal.yaml")
    return e.value.diagnostics[0]


@pytest.mark.parametrize("count", schemes.TUMBLES)
@pytest.mark.parametrize("chain,mounting", [
    ({"outer": "z", "middle": "x", "inner": "y"}, None),  # the paper's eq. (1)
    ({"outer": "z", "middle": "y", "inner": "x"}, None),  # the paper's text
    ({"outer": "-z", "middle": "x", "inner": "-y"}, np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]])),  # a turned IMU
])
def test_every_tumble_direction_is_solved_on_the_chain(count, chain, mounting):
    geom = Geometry.from_names(chain, "specific-force", mounting=mounting)
    for d in schemes.tumble_directions(count):
        pose = schemes.solve_up(geom, d)
        assert pose is not None
        assert schemes.up_vector(geom, pose) == pytest.approx(d, abs=1e-12)
        # "up" is away from the Earth: a specific-force triad reads +1 g along it
        assert schemes.reading(geom, pose) == pytest.approx(d, abs=1e-12)


def test_tumbles_are_the_documented_directions():
    six = schemes.tumble_directions(6)
    assert len(six) == 6 and {schemes.direction_label(d) for d in six} == {"+x up", "-x up", "+y up", "-y up",
                                                                             "+z up", "-z up"}
    twelve = np.array(schemes.tumble_directions(12))
    assert len(twelve) == 12 and np.all(np.sort(np.abs(twelve), axis=1)[:, 1:] == pytest.approx(math.sqrt(0.5)))
    assert len({tuple(np.round(d, 12)) for d in twelve}) == 12  # the twelve cube edges, once each
    t24 = np.array(schemes.tumble_directions(24))
    faces = [d for d in t24 if np.max(np.abs(d)) == pytest.approx(1)]
    assert len(t24) == 24 and len(faces) == 12  # each face twice ...
    assert len({tuple(np.round(d, 12)) for d in t24 if np.max(np.abs(d)) < 0.9}) == 12  # ... and every edge


def test_a_direction_outside_the_travel_is_found_elsewhere_or_refused():
    geom = PAPER.geometry
    limited = (None, (-math.radians(90), math.radians(90)), None)
    pose = schemes.solve_up(geom, [0, 0, -1], limited)  # -z up: middle 180° is out, inner 180° is not
    assert pose is not None and abs(pose[1]) <= math.radians(90) + 1e-12
    assert schemes.up_vector(geom, pose) == pytest.approx([0, 0, -1], abs=1e-12)
    both = (None, (-math.radians(90), math.radians(90)), (-math.radians(90), math.radians(90)))
    assert schemes.solve_up(geom, [0, 0, -1], both) is None


def test_of_two_equally_near_angles_the_smaller_is_taken():
    """x down after +x up (inner −90°): inner 90° and −270° are both half a turn away; 90° it is."""
    pose = schemes.solve_up(PAPER.geometry, [-1, 0, 0], near=np.radians([0, 0, -90]))
    assert np.degrees(pose) == pytest.approx([0, 0, 90])


def test_the_parser_builds_the_statement():
    proc = dsl.parse_procedure(proc_text('  - calibrate: positions\n    positions: ["+x up", "y down", "-z up", '
                                         '"middle to 90 deg, inner to $tilt"]\n    fit: [k2, bias]\n    dwell: 10 s\n'
                                         ).replace("settle: 5 s", "settle: 5 s, tilt: 45 deg"), "cal.yaml")
    s = proc.steps[1].stmt
    assert isinstance(s, ir.Calibrate) and s.scheme == "positions" and s.fit == ("bias", "k2")
    assert [o.up for o in s.positions[:3]] == [(1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0)]
    assert [t.frame for t in s.positions[3].targets] == ["middle", "inner"]
    d = dsl.parse_procedure(proc_text("  - calibrate: dividing inner 8\n"), "cal.yaml").steps[1].stmt
    assert (d.scheme, d.frame, d.count, d.fit) == ("dividing", "inner", 8, cal.GROUPS)


@pytest.mark.parametrize("block,code,line,col", [
    ("  - calibrate: tumbel 24\n", "E130", 7, 16),
    ("  - calibrate: tumble 7\n", "E130", 7, 23),
    ("  - calibrate: tumble 2.5\n", "E130", 7, 23),
    ("  - calibrate: dividing innr 8\n", "E106", 7, 25),
    ("  - calibrate: positions\n", "E103", 7, 5),
    ('  - calibrate: positions\n    positions: ["+x up", "y sideways"]\n', "E133", 8, 29),
    ('  - calibrate: positions\n    positions: ["+w up"]\n', "E133", 8, 19),
    ('  - calibrate: positions\n    positions: ["inner by 3 deg"]\n', "E117", 8, 18),
    ("  - calibrate: tumble 24\n    fit: [bias, k3]\n", "E132", 8, 17),
    ("  - calibrate: tumble 24\n    positions: [\"+x up\"]\n", "E131", 8, 5),
    ("  - calibrate: tumble 24\n    dwel: 3 s\n", "E102", 8, 5),
    ("  - calibrate: tumble 24\n    dwell: 3\n", "E110", 8, 12),
])
def test_mistakes_are_pointed_at(block, code, line, col):
    d = first_error(block)
    assert (d.code, d.line, d.column) == (code, line, col), d


def test_the_shipped_procedure_checks_with_its_predicted_sigma():
    proc = dsl.load_procedure("procedures/calibration-tumble.yaml")
    result = checker.check(proc, checker.resolve_station(proc, None))
    assert result.ok and not result.diagnostics
    (p,) = result.calibrations
    assert p.scheme == "tumble 24" and len(p.positions) == 24 and p.rank == p.needed == (5, 5, 5)
    assert p.dof == 24 * 3 - 15
    # σ of a position's mean N·√(rate/2)/√n, and the parameters' σ from the whitened design
    n = int(60 * 200) + 1
    assert p.sigma_position_g == pytest.approx({a: 2e-6 * math.sqrt(100) / math.sqrt(n) for a in "xyz"})
    a = np.array([[r["input_g"][k] for k in "xyz"] for r in p.positions])
    assert p.predicted_sigma == cal.identify(a, p.sigma_position_g["x"]).sigma
    # the poses are what the station's chain needs: each position's input is the direction asked for, in the
    # station's gravity-vector convention (−1 g along the axis that points up)
    for row in p.positions:
        pose = np.radians([row["pose_deg"][f] for f in ("outer", "middle", "inner")])
        assert schemes.reading(PAPER.geometry, pose) == pytest.approx(-schemes.up_vector(PAPER.geometry, pose))
    # frames turn literally: the next position is reached the short way (−180° after −135°, not 180°), and a
    # continuous frame stays within a turn of zero
    poses = np.array([[r["pose_deg"][f] for f in ("outer", "middle", "inner")] for r in p.positions])
    assert poses[6, 1] == pytest.approx(-180) and np.all(np.abs(poses) < 360)
    assert np.max(np.abs(np.diff(poses, axis=0))) <= 225 + 1e-9
    # 24 slews, settles and dwells: about 28 min of station time
    assert 24 * 65 < p.duration_s < 24 * 75


def test_a_four_point_tumble_about_one_axis_is_an_error():
    result = check("  - calibrate: dividing inner 4\n")
    (d,) = result.errors
    assert d.code == "E470" and (d.line, d.column) == (7, 16)
    assert "scale_factor.y" in d.message and "k2_per_g.y" in d.message


def test_fewer_groups_make_the_same_positions_enough():
    result = check("  - calibrate: dividing inner 4\n    fit: [bias]\n")
    assert result.ok and result.calibrations[0].unidentified == ()


def test_k2_from_an_axis_up_and_down_alone_is_an_error_but_six_positions_identify_it():
    result = check('  - calibrate: positions\n    positions: ["+x up", "x down", "+y up", "y down"]\n'
                   "    fit: [bias, scale_factor, k2]\n")
    assert [d.code for d in result.errors] == ["E470"] and "k2_per_g.z" in result.errors[0].message
    six = check("  - calibrate: tumble 6\n")
    assert six.ok and six.calibrations[0].dof == 3
    assert [d.code for d in six.warnings] == []


def test_no_redundancy_and_poor_conditioning_are_warned():
    exact = check('  - calibrate: positions\n    positions: ["+x up", "x down", "+y up", "y down", "+z up", "z down"]\n'
                  "    fit: [bias, scale_factor, misalignment, k2]\n")
    assert exact.ok  # six positions, 15 unknowns, 18 means: dof 3, no warning
    # all positions within 0.05° of z up: z's input is −1 g to within 4e-7, so its bias and scale factor
    # are nearly the same column (condition ~1e6)
    tight = check('  - calibrate: positions\n    positions: ["middle to 0 deg", "middle to 0.05 deg", '
                  '"middle to -0.05 deg", "inner to 0.05 deg", "inner to -0.05 deg"]\n    fit: [bias, scale_factor]\n')
    assert tight.ok and [d.code for d in tight.warnings] == ["W471"], tight.diagnostics
    assert tight.calibrations[0].condition[2] > cal.POOR_CONDITION


def test_an_exact_fit_is_warned():
    # two positions, bias and scale factor: six unknowns, six means
    result = check('  - calibrate: positions\n    positions: ["+z up", "middle to 45 deg, inner to 45 deg"]\n'
                   "    fit: [bias, scale_factor]\n")
    assert result.ok and [d.code for d in result.warnings] == ["W472"] and result.calibrations[0].dof == 0


def test_calibrate_needs_the_imu_and_happens_once():
    proc = dsl.parse_procedure(proc_text("  - stop imu\n  - calibrate: tumble 6\n"), "cal.yaml")
    assert "E413" in [d.code for d in checker.check(proc, PAPER).errors]
    result = check("  - calibrate: tumble 6\n  - calibrate: tumble 12\n")
    assert [d.code for d in result.errors] == ["E473"]


def test_unreachable_positions_are_errors(tmp_path):
    st = station_variant(tmp_path, "limited", {
        "middle: {axis: x, travel: continuous": "middle: {axis: x, travel: [-90 deg, 90 deg]",
        "inner:  {axis: y, travel: continuous": "inner:  {axis: y, travel: [-90 deg, 90 deg]"})
    result = check("  - calibrate: tumble 6\n", st)
    assert [d.code for d in result.errors] == ["E471"] and "'-z up'" in result.errors[0].message
    result = check("  - calibrate: dividing middle 8\n", st)
    assert [d.code for d in result.errors] == ["E401"]


ALL_WITH_TABLE = "    fit: [bias, scale_factor, misalignment, k2, table_tilt, table_non_orthogonality]\n"


def frame_positions(poses) -> str:
    items = ", ".join(f'"outer to {o:.6f} deg, middle to {m:.6f} deg, inner to {i:.6f} deg"'
                      for o, m, i in np.degrees(poses))
    return f"  - calibrate: positions\n    positions: [{items}]\n" + ALL_WITH_TABLE


def tumble_poses(count=24):
    out, near = [], None
    for d in schemes.tumble_directions(count):
        near = schemes.solve_up(PAPER.geometry, d, near=near)
        out.append(near)
    return np.array(out)


def test_the_tables_groups_are_fit_groups():
    c = dsl.parse_procedure(proc_text("  - calibrate: tumble 6\n    fit: [table_tilt, bias]\n"), "cal.yaml").steps[1].stmt
    assert c.fit == ("bias", "table_tilt")
    d = first_error("  - calibrate: tumble 6\n    fit: [table_tlit]\n")
    assert d.code == "E132" and "table_tilt" in (d.hint or "")


def test_a_tumble_that_never_turns_the_outer_frame_cannot_separate_tilt_from_non_orthogonality():
    result = check("  - calibrate: tumble 24\n" + ALL_WITH_TABLE)
    (d,) = result.errors
    assert d.code == "E472" and (d.line, d.column) == (7, 16)
    assert "tilt_rad.y" in d.message and "non_orthogonality_rad.outer_middle" in d.message
    assert "outer frame turned 90°" in d.hint and "table_tilt" in d.hint
    t = result.calibrations[0].to_json()["table"]
    assert t["rank"] == 18 and t["parameters"] == 19 and t["aliases"][0]["correlation"] is None


def test_the_tumble_and_its_outer_turned_twin_identify_the_table_and_predict_its_sigma():
    poses = tumble_poses()
    twin = poses.copy()
    twin[:, 0] += np.radians(90)
    result = check(frame_positions(np.vstack([poses, twin])))
    assert result.ok and not result.warnings, result.diagnostics
    t = result.calibrations[0].to_json()["table"]
    assert t["rank"] == t["parameters"] == 19 and t["aliases"] == []
    assert t["predicted_sigma"]["tilt_rad"]["y"] > 0 and t["predicted_sigma"]["non_orthogonality_rad"]["middle_inner"] > 0
    # the unit's σ come from the joint design: a little wider than without the table's terms
    plain = check(frame_positions(np.vstack([poses, twin])).replace(ALL_WITH_TABLE, "")).calibrations[0]
    joint = result.calibrations[0]
    assert joint.predicted_sigma["misalignment_rad"]["xy"] > plain.predicted_sigma["misalignment_rad"]["xy"]


def test_a_small_turn_of_the_outer_frame_separates_them_barely_and_is_warned():
    poses = tumble_poses()
    twin = poses.copy()
    twin[:, 0] += np.radians(2)
    result = check(frame_positions(np.vstack([poses, twin])))
    assert result.ok and [d.code for d in result.warnings] == ["W473"], result.diagnostics
    (w,) = result.warnings
    assert "tilt_rad.y" in w.message and "non_orthogonality_rad.outer_middle" in w.message and "-0.99" in w.message
    assert "outer frame turned 90°" in w.hint


def test_cli_text_and_json(tmp_path):
    p = write_procedure(tmp_path, "  - start imu\n  - calibrate: tumble 12\n    dwell: 30 s\n", name="c12")
    out = subprocess.run(TILTLAB + ["check", str(p)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "calibrate tumble 12" in out.stdout and "predicted σ" in out.stdout and "+x+y up" in out.stdout
    out = subprocess.run(TILTLAB + ["check", str(p), "--format", "json"], capture_output=True, text=True)
    (c,) = json.loads(out.stdout)["calibrations"]
    assert c["rank"] == [5, 5, 5] and c["dof"] == 21 and c["predicted_sigma"]["k2_per_g"]["y"] > 0
    bad = write_procedure(tmp_path, "  - start imu\n  - calibrate: dividing inner 4\n", name="c4")
    out = subprocess.run(TILTLAB + ["check", str(bad)], capture_output=True, text=True)
    assert out.returncode == 1 and "error[E470]" in out.stderr and "Traceback" not in out.stderr


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=15, deadline=None)
@given(q=st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(lambda v: sum(x * x for x in v) > 0.1),
       d=st.lists(st.floats(-1, 1, allow_nan=False), min_size=3, max_size=3).filter(lambda v: sum(x * x for x in v) > 0.1))
def test_any_direction_on_a_turned_imu_is_solved(q, d):
    """A mounting that is no axis map (a general rotation) has no 45° grid solution: the least-squares
    solve finds the pose, and the asked direction then points up to 1e-9."""
    w, x, y, z = np.array(q) / np.linalg.norm(q)
    m = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    geom = Geometry.from_names({"outer": "z", "middle": "x", "inner": "y"}, "specific-force", mounting=m)
    up = np.array(d) / np.linalg.norm(d)
    pose = schemes.solve_up(geom, up)
    assert pose is not None and np.all(np.abs(pose) < 2 * math.pi)
    assert np.linalg.norm(schemes.up_vector(geom, pose) - up) < 1e-9
