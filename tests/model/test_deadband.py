"""The dead band's history in the dry run (engine/model/deadband.py, W460) and the measure options that make
a repeat test what it claims: `approach` (every repeat a first step) and `design: before-after-back`."""

from __future__ import annotations

import math

import pytest

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import deadband
from tiltlab.engine.model.station import load_station

PAPER = load_station("procedures/stations/paper.yaml")
Y125 = 1.8315487224227387  # middle angle (rad) where `middle by 10 arcsec` gives y 12.5 ug (the staircase)
PARAMS = "{step: 10 arcsec, bound: 24 ug, dwell: 20 s, settle: 5 s}"


def check(measure_keys: str, repeat: int = 3):
    text = (f"tiltlab: 1\nprocedure: t\nparams: {PARAMS}\nsteps:\n  - start imu\n"
            f"  - move outer to 0 deg, inner to 0 deg, middle to {Y125} rad\n"
            f"  - measure: step middle by $step\n    axes: [y]\n    repeat: {repeat}\n{measure_keys}")
    return checker.check(dsl.parse_procedure(text, "t.yaml"), PAPER)


def test_play_history_classifies_a_step_by_the_path_since_the_slew():
    p = deadband.PlayHistory(half=5e-6)
    assert p.kind(0, 8e-6) == "first-step"
    p.move([8e-6, 0, 0])  # forward: the play is taken up on the forward side
    assert p.kind(0, 8e-6) == "continuation" and p.kind(0, -8e-6) == "reversal"
    p.move([-8e-6, 0, 0])  # back by 8 ug: the play is dragged over to the other side
    assert p.kind(0, 8e-6) == "reversal"
    p.slew()
    assert p.kind(0, -8e-6) == "first-step"
    q = deadband.PlayHistory(half=5e-6)
    q.move([2e-6, 0, 0])  # a step inside the band leaves the play nearly centred
    assert q.kind(0, 2e-6) == "first-step"


def test_a_slew_is_a_move_whose_peak_rate_exceeds_the_breakaway_rate():
    g = PAPER.gimbals[1]  # 20 deg/s², breakaway 1 deg/s: a triangle of 0.05 deg peaks at exactly 1 deg/s
    assert deadband.breakaway_rate(PAPER) == pytest.approx(math.radians(1.0))
    assert not deadband.is_slew(PAPER, [0, math.radians(0.04), 0])
    assert deadband.is_slew(PAPER, [0, math.radians(0.06), 0])
    assert not deadband.is_slew(PAPER, [0, math.radians(5), 0], rate=math.radians(0.5))  # `at 0.5 deg/s`
    assert deadband.peak_rate(g, math.radians(30)) == pytest.approx(g.max_rate)
    e = deadband.excursion(PAPER, [0, math.radians(10 / 3600), 0])
    assert e[1] == pytest.approx(math.radians(0.2)) and e[0] == e[2] == 0.0  # 4 b²/a, signed like the step
    assert deadband.peak_rate(g, e[1]) == pytest.approx(2 * deadband.breakaway_rate(PAPER))


def test_forward_repeats_are_continuations_and_warned():
    r = check("")
    assert [m.planned.history["y"] for m in r.measurements] == ["first-step", "continuation", "continuation"]
    (w,) = [d for d in r.diagnostics if d.code == "W460"]
    assert "repeat 2/3" in w.message and "continuation" in w.message and "a step smaller than the resolution passes" in w.message
    assert "since the last slew (step 2)" in w.message and "approach: true" in w.hint


def test_return_repeats_are_reversals_and_warned():
    r = check("    return: true\n")
    assert [m.planned.history["y"] for m in r.measurements] == ["first-step", "reversal", "reversal"]
    (w,) = [d for d in r.diagnostics if d.code == "W460"]
    assert "reversal" in w.message and "up to twice the resolution fails" in w.message


@pytest.mark.parametrize("keys", ["    approach: true\n", "    approach: true\n    return: true\n",
                                  "    approach: 0.5 deg\n", "    approach: true\n    design: before-after-back\n"])
def test_approach_makes_every_repeat_a_first_step(keys):
    r = check(keys)
    assert [m.planned.history["y"] for m in r.measurements] == ["first-step"] * 3
    assert not [d for d in r.diagnostics if d.code == "W460"]


def test_approach_costs_its_excursions_in_the_duration():
    plain, approached = check(""), check("    approach: true\n")
    # per repeat: out and back 0.2 deg (two triangles of 2·√(0.2/20) s) and a settle of 5 s
    per = 2 * 2 * math.sqrt(0.2 / 20) + 5.0
    # the estimate counts scans as the runtime does (tests/test_equivalence.py): each leg and the
    # settle end on a 10 ms scan, the settle's timer starting on the scan after the second leg
    assert approached.duration_s - plain.duration_s == pytest.approx(3 * per, abs=3 * 3 * 0.01)
    assert approached.duration_s - plain.duration_s >= 3 * per
    assert approached.measurements[0].to_json()["approach_deg"] == {"middle": pytest.approx(0.2)}
    sized = check("    approach: 0.5 deg\n")
    assert sized.measurements[0].planned.approach_deg == {"middle": pytest.approx(0.5)}


def test_the_back_design_has_a_third_window_and_returns_to_the_start_pose():
    r = check("    approach: true\n    design: before-after-back\n")
    assert [m.planned.pose_deg["middle"] for m in r.measurements] == [pytest.approx(math.degrees(Y125))] * 3
    m = r.measurements[0]
    assert m.planned.design == "before-after-back" and m.back_dead_s > m.dead_s > 0
    # three windows of 20 s with weights −w1, 1, −w2: less white noise than two (0.75 vs 1, times N²/T)
    ba = check("    approach: true\n").measurements[0]
    assert m.sigma_g < ba.sigma_g
    j = m.to_json()
    assert j["design"] == "before-after-back" and j["history"] == {"y": "first-step"}


def test_the_back_design_with_return_is_an_error():
    with pytest.raises(DiagnosticError) as e:
        check("    return: true\n    design: before-after-back\n")
    assert e.value.diagnostics[0].code == "E121"


@pytest.mark.parametrize("keys, code", [("    design: abba\n", "E108"), ("    approach: 3\n", "E108"), ("    approach: \"3\"\n", "E110"),
                                        ("    approach: -1 deg\n", "E119")])
def test_bad_option_values_are_diagnosed(keys, code):
    try:
        r = check(keys)
    except DiagnosticError as e:
        assert e.diagnostics[0].code == code
        return
    assert code in [d.code for d in r.diagnostics]
