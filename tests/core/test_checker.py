"""The dry run: symbolic execution of a procedure on a station, step by step."""

import math
import re

import numpy as np
import pytest

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.station import load_station

PAPER = "procedures/stations/paper.yaml"
TEXT_NAMING = "tests/data/stations/paper-text-naming.yaml"
EIGHT = "procedures/paper-triaxial-8step.yaml"
D = math.radians(2 / 3600)  # the paper's 2 arcsec


@pytest.fixture(scope="module")
def paper():
    return load_station(PAPER)


@pytest.fixture(scope="module")
def eight(paper):
    return checker.check(dsl.load_procedure(EIGHT), paper)


def run(steps, station, params="{step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}", **kw):
    text = f"tiltlab: 1\nprocedure: t\nparams: {params}\nsteps:\n" + steps
    return checker.check(dsl.parse_procedure(text, "t.yaml"), station, **kw)


def codes(result):
    return [d.code for d in result.diagnostics]


def pose(result, step):
    p = result.step_poses[step]
    return [p["outer"], p["middle"], p["inner"]]


# ---- the paper's 8 steps, one test each (pose after the step, increments it produces) ----

def test_step1_start_imu_leaves_the_table_at_rest(eight):
    # the estimate counts scans as the runtime does: `start imu` goes out on the first scan, and the
    # step ends on the next one (the runtime's step_end is at 0.01 s too)
    assert pose(eight, 1) == [0.0, 0.0, 0.0] and eight.step_times[1] == pytest.approx(0.01)


def test_step2_outer_to_0(eight):
    assert pose(eight, 2) == [0.0, 0.0, 0.0]


def test_step3_inner_to_0(eight):
    assert pose(eight, 3) == [0.0, 0.0, 0.0]


def test_step4_middle_to_90_deg_takes_a_trapezoidal_profile(eight):
    assert pose(eight, 4) == [0.0, pytest.approx(math.pi / 2, abs=1e-15), 0.0]
    # 90 deg at 20 deg/s and 20 deg/s^2: 90/20 + 20/20 = 5.5 s after the step's command (the trapezoid
    # alone: checker.check without the simulator's motion model, which adds the in-position time)
    assert eight.step_times[4] - eight.step_times[3] == pytest.approx(5.5)


def test_step5_inner_and_middle_by_2_arcsec_is_second_order_on_x_and_y(eight, paper):
    (m,) = [m for m in eight.measurements if m.planned.step == 5]
    assert m.planned.axes == ("x", "y")
    assert m.planned.pose_deg == {"outer": 0.0, "middle": pytest.approx(90.0), "inner": 0.0}
    assert m.moved == ("inner", "middle") and m.move_rad == pytest.approx({"inner": D, "middle": D}, rel=1e-15)
    # exact: Δx = sin(dβ)·cos(90°+dα) ≈ −dβ·dα, Δy = −(sin(90°+dα) − 1) = 1 − cos dα (gravity-vector output)
    assert m.planned.expected_g["x"] == pytest.approx(-math.sin(D) * math.sin(D), rel=1e-9)
    assert m.planned.expected_g["y"] == pytest.approx(1 - math.cos(D), rel=1e-6)
    assert m.planned.expected_g["z"] == pytest.approx(math.sin(D) * math.cos(D), rel=1e-9)  # unmeasured, first order
    assert m.status == {"x": "degenerate", "y": "degenerate"}
    assert pose(eight, 5) == [0.0, pytest.approx(math.pi / 2 + D), pytest.approx(D)]


def test_step6_middle_back_to_0_keeps_the_inner_step(eight):
    assert pose(eight, 6) == [0.0, 0.0, pytest.approx(D)]


def test_step7_middle_by_2_arcsec_is_second_order_on_z(eight):
    (m,) = [m for m in eight.measurements if m.planned.step == 7]
    assert m.planned.axes == ("z",) and m.moved == ("middle",) and m.move_rad == pytest.approx({"middle": D}, rel=1e-15)
    assert m.planned.expected_g["z"] == pytest.approx(math.cos(D) * (1 - math.cos(D)), rel=1e-6)
    assert m.planned.expected_g["y"] == pytest.approx(-math.sin(D), rel=1e-9)
    assert m.status == {"z": "degenerate"}
    assert pose(eight, 7) == [0.0, pytest.approx(D), pytest.approx(D)]


def test_step8_home_returns_every_frame_to_zero(eight):
    assert pose(eight, 8) == [0.0, 0.0, 0.0]
    assert eight.duration_s > 4 * 60  # two measurements of 2 × 60 s dwell plus motion and settling


def test_the_8_step_file_passes_with_the_two_degenerate_warnings(eight):
    assert eight.ok and codes(eight) == ["W451", "W451"]
    w5, w7 = eight.diagnostics
    assert w5.line == 23 and "second-order" in w5.message and "-9.40e-11" in w5.message and "+4.70e-11" in w5.message
    assert w7.line == 26 and "+4.70e-11" in w7.message


def test_under_the_text_naming_step_4s_pose_leaves_eq17():
    result = checker.check(dsl.load_procedure(EIGHT), load_station(TEXT_NAMING))
    (w,) = [d for d in result.diagnostics if d.code == "W458"]
    assert w.line == 23 and "eq. (17)" in w.message and "step 4" in w.message
    assert "α = 0.0000 rad (inner, about x)" in w.message and "β = 1.5708 rad (middle, about y)" in w.message
    assert result.ok  # the exact increments stay second order on this chain too: a warning, not an error


def test_w458_on_the_papers_own_chain_points_at_the_pose_not_at_the_naming(paper):
    r = run("  - start imu\n  - move middle to 90 deg\n  - measure: step middle by $step\n    axes: [z]\n", paper)
    (w,) = [d for d in r.diagnostics if d.code == "W458"]
    assert "eq. (18)" in w.message and "name the frames" not in w.hint and "naming" not in w.hint
    assert "tiltlab region --station procedures/stations/paper.yaml" in w.hint
    assert '--move "middle=2arcsec" --axis z --at "outer=0deg,middle=90deg,inner=0deg" --target 0.5ug' in w.hint


def test_w458_on_a_chain_named_the_other_way_round_also_mentions_the_naming():
    result = checker.check(dsl.load_procedure(EIGHT), load_station(TEXT_NAMING))
    (w,) = [d for d in result.diagnostics if d.code == "W458"]
    assert "eq. (1)'s naming" in w.hint and "--target 0.5ug" in w.hint


def test_w458_is_not_given_where_the_procedures_own_bound_is_not_the_papers(paper):
    """With a 24 µg bound the paper's printed eq. (18) (derived for 1 µg) says nothing: the exact check
    against 24 µg judges the pose (here: a first-order 9.7 µg, inside the bound, no finding at all)."""
    r = run("  - start imu\n  - move middle to 90 deg\n  - measure: step middle by $step\n    axes: [z]\n", paper,
            params="{step: 2 arcsec, bound: 24 ug, dwell: 60 s}")
    assert not [d for d in r.diagnostics if d.code in ("W458", "E410", "W451")]


def test_strict_turns_warnings_into_errors(paper):
    result = checker.check(dsl.load_procedure(EIGHT), paper, strict=True)
    assert not result.ok and {d.severity for d in result.diagnostics} == {"error"}


# ---- judging increments ----

def test_exceeds_is_an_error_with_the_reason(paper):
    r = run("  - start imu\n  - move middle to 45 deg\n  - measure: step middle by $step\n    axes: [y]\n", paper)
    assert not r.ok and codes(r) == ["E410"]
    (m,) = r.measurements
    assert m.status == {"y": "exceeds"}
    assert m.planned.expected_g["y"] == pytest.approx(-(math.sin(math.pi / 4 + D) - math.sin(math.pi / 4)), rel=1e-9)
    assert "first order" in r.diagnostics[0].message and "effective range" in r.diagnostics[0].message


def white_only(station_file=PAPER):
    """The paper station with white noise alone in its noise model."""
    from tiltlab.engine.model.station import parse_station

    text = open(station_file, encoding="utf-8").read()
    for line in ("    bias_instability: 0.12 ug\n", "    random_walk: 0.015 ug/sqrt(s)\n"):
        assert line in text
        text = text.replace(line, "")
    return parse_station(text, station_file)


def test_noise_sufficiency_with_the_stations_drift_says_which_dwell_would_do(paper):
    """σ from the paper station's fitted model (white, bias instability, random walk) with the dead time
    of the move and settle (engine/model/noise.py): the same σ the report uses."""
    from tiltlab.engine.model import criteria, noise

    r = run("  - start imu\n  - move middle to 88 deg\n  - measure: step middle by $step\n    axes: [y]\n", paper)
    (m,) = r.measurements
    assert m.dead_s > 5.0  # the 2-arcsec move and the settle of 5 s
    assert m.sigma_g == pytest.approx(noise.difference_sigma(paper.noise_models["y"], 60.0, m.dead_s))
    (w,) = r.diagnostics
    need = criteria.dwell_for_sigma(m.planned.expected_g["y"],
                                    lambda t: noise.difference_sigma(paper.noise_models["y"], t, m.dead_s))
    assert w.code == "W452" and "bias instability 0.12 µg" in w.message
    # the random walk makes a longer dwell worse past σ's minimum: here no dwell decides 0.34 ug
    assert need == math.inf and "no dwell suffices" in w.hint and "before-after-back" in w.hint


def test_noise_sufficiency_says_which_dwell_would_do():
    # at middle = 88° the y increment of 2 arcsec is g·cos(88°)·dα ≈ 0.34 ug: inside the bound, but
    # 3σ is not below half of it (the reports' below-noise rule, engine/model/criteria.py)
    paper = white_only()
    r = run("  - start imu\n  - move middle to 88 deg\n  - measure: step middle by $step\n    axes: [y]\n"
            "    design: before-after\n", paper)
    (m,) = r.measurements
    sigma = paper.noise.density / math.sqrt(60.0)
    assert m.status == {"y": "ok"} and m.sigma_g == pytest.approx(sigma)
    # a white-only model without first-step repeats also gets W462, and its before-after design W463
    # (tests/core/test_noise_trust.py)
    assert codes(r) == ["W452", "W462", "W463"]
    w = r.diagnostics[0]
    need = (3 * paper.noise.density / (0.5 * abs(m.planned.expected_g["y"]))) ** 2
    assert w.code == "W452" and 20 * 60 < need < 21 * 60 and "longer than 21 min" in w.hint


def test_measure_repeats_step_forward_unless_return(paper):
    r = run("  - start imu\n  - measure: step middle by $step\n    axes: [z]\n    repeat: 3\n", paper)
    assert [m.planned.pose_deg["middle"] for m in r.measurements] == [0.0, math.degrees(D), math.degrees(2 * D)]
    r = run("  - start imu\n  - measure: step middle by $step\n    axes: [z]\n    repeat: 3\n    return: true\n", paper)
    assert [m.planned.pose_deg["middle"] for m in r.measurements] == [0.0, 0.0, 0.0]


# ---- limits, loops, types ----

def test_step_below_the_tables_resolution(paper):
    r = run("  - move inner by 0.05 arcsec\n", paper)
    assert codes(r) == ["E402"] and "0.1 arcsec" in r.diagnostics[0].message


def test_rate_above_the_station_limit(paper):
    r = run("  - move inner to 10 deg at 30 deg/s\n", paper)
    assert codes(r) == ["E403"]


def test_measure_needs_the_imu(paper):
    r = run("  - measure: step middle by $step\n    axes: [z]\n", paper)
    assert codes(r) == ["E413"]


def test_loops_unroll_with_variables(paper):
    r = run("  - start imu\n  - for: a in [1 deg, 2 deg, 3 deg]\n    steps:\n      - move middle to a\n"
            "      - measure: step middle by $step\n        axes: [y]\n", paper)
    assert [round(m.planned.pose_deg["middle"], 9) for m in r.measurements] == [1, 2, 3]


def test_huge_loop_is_an_error_not_a_hang(paper):
    r = run("  - repeat: 1000000000\n    steps:\n      - wait 1 s\n", paper)
    assert codes(r) == ["E404"] and r.diagnostics[0].line == 5


def test_wait_until_a_condition_that_never_holds(paper):
    r = run("  - wait until table.inner > 1 deg\n", paper)
    assert codes(r) == ["E405"]
    r = run("  - wait until clock.t > 30 s timeout 60 s\n", paper)
    # the first scan on which it holds, as the runtime sees it: `>` is strict, so 30.01 s on 10 ms scans
    assert r.ok and r.duration_s == pytest.approx(30.01, abs=1e-6)


def test_types_and_dimensions_of_computed_values(paper):
    assert codes(run("  - set a = 1 s\n  - move inner to a\n", paper)) == ["E111"]
    assert codes(run("  - move inner to $nope\n", paper)) == ["E301"]
    assert codes(run("  - wait 1 s + 1 deg\n", paper)) == ["E305"]
    assert codes(run("  - if: 3 deg\n    then: [home]\n", paper)) == ["E304"]
    assert codes(run("  - assert table.inner > 1 deg\n", paper)) == ["E407"]


@pytest.mark.parametrize("steps, hint", [
    ("  - set a = 1 ug + 1\n", "give the number a unit, e.g. 1 ug"),  # was cut to "e.g. 1 u"
    ("  - set a = 2 s - 1\n", "give the number a unit, e.g. 60 s"),
    ("  - set a = 1 m^2 + 1\n", "give the number a unit"),  # a dimension without an example
])
def test_a_number_added_to_a_quantity_gets_a_whole_example_unit(paper, steps, hint):
    (d,) = run(steps, paper).errors
    assert (d.code, d.hint) == ("E305", hint)


def test_if_on_a_live_signal_checks_both_branches(paper):
    r = run("  - start imu\n  - if: imu.temp > 30 degC\n    then:\n      - move inner by 0.01 arcsec\n"
            "    else:\n      - move outer by 0.01 arcsec\n", paper)
    assert codes(r) == ["E402", "E402"]


def test_travel_limits():
    from tiltlab.engine.model.station import parse_station

    text = open(PAPER).read().replace("middle: {axis: x, travel: continuous", "middle: {axis: x, travel: [-90 deg, 90 deg]")
    limited = parse_station(text, "limited.yaml")
    r = run("  - move middle to 95 deg\n", limited)
    assert codes(r) == ["E401"] and "[-90, 90]" in r.diagnostics[0].message


def test_json_is_the_external_contract(eight):
    j = eight.to_json()
    assert set(j) >= {"ok", "diagnostics", "measurements", "duration_s"}
    d = j["diagnostics"][0]
    assert set(d) >= {"severity", "code", "message", "file", "line", "column"}
    m = j["measurements"][0]
    assert set(m) >= {"step", "line", "pose_deg", "move_deg", "axes", "increments_g", "bound_g", "status"}
    assert m["pose_deg"]["middle"] == pytest.approx(90.0) and m["move_deg"] == {"inner": 2 / 3600, "middle": 2 / 3600}
    assert [s["step"] for s in j["steps"]] == list(range(1, 9)) and j["steps"][3]["t_s"] - j["steps"][2]["t_s"] == pytest.approx(5.5)


def test_increments_agree_with_the_model_for_random_poses(paper):
    rng = np.random.default_rng(1)
    geom = paper.geometry
    for _ in range(5):
        a, b = rng.uniform(-math.pi, math.pi, 2)
        r = run(f"  - start imu\n  - move middle to {a} rad, inner to {b} rad\n"
                "  - measure: step inner by $step\n    axes: [x]\n", paper, params="{step: 2 arcsec, bound: 1 g}")
        (m,) = r.measurements
        expect = model.increment(geom, [0.0, a, b], [0.0, 0.0, D])
        assert [m.planned.expected_g[k] for k in "xyz"] == pytest.approx(list(expect), rel=1e-12, abs=1e-20)


def test_imu_interlocks_are_armed_only_while_the_imu_runs(paper):
    text = ("tiltlab: 1\nprocedure: t\ninterlocks: [\"imu.alive\", \"table.middle < 45 deg\"]\nsteps:\n"
            "  - start imu\n  - stop imu\n  - move middle to 90 deg\n  - home\n")
    r = checker.check(dsl.parse_procedure(text, "t.yaml"), paper)
    (d,) = r.diagnostics
    col = text.splitlines()[2].index("table.middle") + 1
    assert (d.code, d.line, d.column) == ("E409", 3, col) and "step 4" in d.message


def test_hints_give_a_pose_for_half_the_bound(paper):
    r = run("  - start imu\n  - move middle to 45 deg\n  - measure: step middle by $step\n    axes: [y]\n", paper)
    hint = r.diagnostics[0].hint
    angle = float(re.search(r"middle to (-?[\d.]+) deg", hint).group(1))
    r2 = run(f"  - start imu\n  - move middle to {angle} deg\n  - measure: step middle by $step\n    axes: [y]\n", paper)
    (m,) = r2.measurements
    assert m.status == {"y": "ok"} and abs(m.planned.expected_g["y"]) == pytest.approx(0.5e-6, rel=1e-6)


def test_only_steps_5_and_7_measure(eight):
    assert [(m.planned.step, m.planned.repeat) for m in eight.measurements] == [(5, 1), (7, 1)]
    assert [eight.step_times[i] for i in range(1, 9)] == sorted(eight.step_times[i] for i in range(1, 9))


def test_nowait_moves_run_on_while_the_procedure_goes_on(paper):
    r = run("  - start imu\n  - move middle to 90 deg nowait\n  - sample 1 s\n"
            "  - wait until table.in_position timeout 30 s\n  - sample 1 s\n", paper)
    assert codes(r) == ["W459"] and r.diagnostics[0].line == 7
    assert r.duration_s == pytest.approx(0.01 + 5.5 + 1.0)  # the wait ends when the 5.5 s move does (after
    # the scan of `start imu`)
    r = run("  - move middle to 90 deg nowait\n  - settle 2 s\n", paper)
    assert r.ok and not r.diagnostics and r.duration_s == pytest.approx(7.5)


@pytest.mark.parametrize("name", ["resolution-staircase", "triaxial-resolution", "paper-xy-resolution"])
def test_increments_remembered_per_pose_give_the_result_computed_every_time(name, paper, monkeypatch):
    """checker._per_pose (the model once per pose and move) is the model itself, to the bit."""
    from tiltlab.engine.base import strict_json as jsonout

    proc = dsl.load_procedure(f"procedures/{name}.yaml")
    fast = checker.check(proc, paper)
    monkeypatch.setattr(checker, "_per_pose", lambda fn: fn)
    slow = checker.check(proc, paper)
    assert jsonout.dumps(fast.to_json()) == jsonout.dumps(slow.to_json())
    assert [d.render(None) for d in fast.diagnostics] == [d.render(None) for d in slow.diagnostics]
    assert len(fast.measurements) > 1
