"""Rate mode in the dry run and on the simulated station: `rotate FRAME at RATE [for DURATION]`, `stop FRAME`."""

import math

import pytest
from runtime_helpers import events, run, station_variant, write_procedure

from tiltlab.engine.app import session
from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model.station import load_station

PAPER = "procedures/stations/paper.yaml"


@pytest.fixture(scope="module")
def paper():
    return load_station(PAPER)


def check(steps, station, params="{step: 2 arcsec, bound: 1 ug, dwell: 1 s, settle: 0.5 s}"):
    text = f"tiltlab: 1\nprocedure: t\nparams: {params}\nsteps:\n" + steps
    return checker.check(dsl.parse_procedure(text, "t.yaml"), station)


def errors(result):
    return [(d.code, d.line) for d in result.diagnostics if d.severity == "error"]


def test_a_timed_segment_ends_where_ramps_and_rate_put_it(paper):
    # 10 deg/s at 20 deg/s^2: 0.5 s ramps up and down (2.5 deg each), 3 s at the rate (30 deg)
    r = check("  - rotate outer at 10 deg/s for 3 s\n", paper)
    assert errors(r) == []
    assert math.degrees(r.step_poses[1]["outer"]) == pytest.approx(35.0, abs=1e-6)
    assert r.duration_s == pytest.approx(4.0, abs=0.03)  # the ramps and the rate, to the scan


def test_an_open_segment_lasts_until_its_stop(paper):
    r = check("  - rotate inner at -5 deg/s\n  - wait 2 s\n  - stop inner\n", paper)
    assert errors(r) == []
    # 0.25 s ramp up, 2 s, the brake (0.25 s): -5 * (0.25 + 2) deg, to the scan
    assert math.degrees(r.step_poses[3]["inner"]) == pytest.approx(-11.25, abs=0.06)
    assert [c["command"] for _, c in r.commands] == ["rotate", "brake"]


def test_a_rate_above_max_rate_and_a_zero_rate_are_e403(paper):
    r = check("  - rotate outer at 25 deg/s for 1 s\n  - rotate outer at 0 deg/s for 1 s\n", paper)
    assert errors(r) == [("E403", 5), ("E403", 6)]
    assert "max_rate 20 deg/s" in r.diagnostics[0].message


def test_a_refused_open_segment_is_one_error_not_a_second_at_its_stop(paper):
    r = check("  - rotate outer at -30 deg/s\n  - wait 1 s\n  - stop outer\n  - move outer to 0 deg\n", paper)
    assert errors(r) == [("E403", 5)]


def test_a_rate_segment_beyond_a_limited_travel_is_e414(tmp_path):
    st = load_station(station_variant(tmp_path, "limited", {
        "middle: {axis: x, travel: continuous": "middle: {axis: x, travel: [-90 deg, 90 deg]"}))
    timed = check("  - rotate middle at 10 deg/s for 10 s\n", st)
    assert errors(timed) == [("E414", 5)]
    assert "105 deg, beyond its travel [-90, 90] deg" in timed.diagnostics[0].message
    inside = check("  - rotate middle at 10 deg/s for 5 s\n", st)
    assert errors(inside) == []
    opened = check("  - rotate middle at -10 deg/s\n  - wait 9 s\n  - stop middle\n", st)
    assert errors(opened) == [("E414", 7)]


def test_no_motion_while_a_frame_rotates(paper):
    r = check("  - rotate outer at 5 deg/s\n  - move inner to 5 deg\n  - settle 1 s\n  - home\n  - stop outer\n", paper)
    assert errors(r) == [("E415", 6), ("E415", 7), ("E415", 8)]
    assert "stop outer" in r.diagnostics[0].hint


def test_the_angle_after_a_segment_is_the_runs_until_an_absolute_move(paper):
    r = check("  - start imu\n  - rotate inner at 5 deg/s for 1 s\n  - move inner by 2 arcsec\n"
              "  - measure: step middle by $step\n    axes: [y]\n  - move inner to 0 deg\n  - move inner by 2 arcsec\n",
              paper)
    assert errors(r) == [("E416", 7), ("E416", 8)]


def test_stop_of_a_frame_that_is_not_rotating_and_a_segment_never_stopped(paper):
    r = check("  - stop inner\n  - rotate outer at 5 deg/s\n", paper)
    assert errors(r) == [("E417", 5), ("E417", 6)]


def test_rate_state_after_an_if_on_a_live_signal(paper):
    # a segment left open in one branch only: E417 at the `if`; a frame one branch left unplaced
    # stays so after it (E416 at the measure)
    r = check("  - start imu\n  - if: imu.x > 0 g\n    then:\n      - wait 1 s\n    else:\n"
              "      - rotate inner at 3 deg/s\n  - move outer to 0 deg\n", paper)
    assert ("E417", 6) in errors(r)
    r = check("  - start imu\n  - if: imu.x > 0 g\n    then:\n      - wait 1 s\n    else:\n"
              "      - rotate middle at 3 deg/s for 1 s\n  - measure: step inner by $step\n    axes: [x]\n", paper)
    assert errors(r) == [("E416", 11)]


def test_a_negative_duration_is_e119(paper):
    r = check("  - rotate outer at 5 deg/s for -1 s\n", paper)
    d = r.diagnostics[0]
    assert (d.code, d.line, d.column) == ("E119", 5, 33)


RATE_STEPS = """\
  - start imu
  - move outer to 10 deg
  - move middle to 90 deg
  - move inner by 2 arcsec
  - rotate outer at 10 deg/s for 3 s
  - move outer to 0 deg
  - rotate inner at -5 deg/s
  - sample 1 s
  - stop inner
  - move inner to 0 deg
  - measure: step inner by $step, middle by $step
    axes: [x, y]
  - stop imu
"""


def test_the_simulated_run_turns_where_the_check_says(tmp_path, paper):
    proc = write_procedure(tmp_path, RATE_STEPS, params="{step: 2 arcsec, dwell: 1 s, settle: 0.5 s}")
    predicted = session.check(dsl.load_procedure(proc), paper)
    assert predicted.ok
    result, table, _, _ = run(proc, tmp_path / "runs")
    assert result.status == "completed", result.reason
    ev = events(result.run_dir)
    ends = {e["step"]: e["pose_deg"] for e in ev if e["event"] == "step_end"}
    assert ends[5]["outer"] == pytest.approx(45.0, abs=1e-3)  # 10 + 10 deg/s * (3 s + 0.5 s of ramps)
    for i, pose in predicted.step_poses.items():
        for f in ("outer", "middle", "inner"):
            assert math.degrees(pose[f]) == pytest.approx(ends[i][f], abs=1e-9), (i, f)
    sent = [(e["command"], e["args"]) for e in ev if e["event"] == "command" and e["command"] in ("rotate", "brake")]
    assert sent == [("rotate", {"frame": "outer", "rate_deg_s": 10.0}), ("brake", {"frame": "outer"}),
                    ("rotate", {"frame": "inner", "rate_deg_s": -5.0}), ("brake", {"frame": "inner"})]
    assert predicted.duration_s == pytest.approx(ev[-1]["t"] - ev[0]["t"], rel=1e-6)


def test_an_interlock_that_trips_mid_segment_brings_the_rate_to_zero(tmp_path):
    """The interlock trips 1.5 s into a 10 s segment at 15 deg/s: the safe state brakes the frame."""
    proc = write_procedure(tmp_path, "  - start imu\n  - rotate outer at 15 deg/s for 10 s\n",
                           interlocks='["not table.fault", "clock.t < 2 s"]')
    result, table, _, clock = run(proc, tmp_path / "runs")
    assert result.status == "faulted" and result.source == "interlock", result.reason
    ev = events(result.run_dir)
    fault = next(e for e in ev if e["event"] == "fault")
    assert fault["step"] == 2
    safe = next(e for e in ev if e["event"] == "safe_state")
    assert safe["ok"] is True and safe["table"]["moving"] is False
    assert abs(math.degrees(table.rate()[0])) < 1e-3
    p = table.true_pose()[0]
    clock.advance(10.0)
    assert table.true_pose()[0] == pytest.approx(p, abs=1e-5)  # held, not turning on


def test_a_run_that_stopped_inside_an_open_segment_is_not_resumed(tmp_path):
    from tiltlab.engine.lang.diagnostics import DiagnosticError

    proc = write_procedure(tmp_path, "  - start imu\n  - rotate outer at 15 deg/s\n  - wait 5 s\n  - stop outer\n",
                           interlocks='["not table.fault", "clock.t < 2 s"]')
    result, *_ = run(proc, tmp_path / "runs")
    assert result.status == "faulted" and result.last_completed_step == 2
    with pytest.raises(DiagnosticError) as e:
        session.prepare_resume(result.run_dir)
    d = e.value.diagnostics[0]
    assert (d.code, d.line, d.column) == ("E507", 9, 5)
    assert "step 3, where it would resume, begins with the outer frame turning" in d.message
    assert events(result.run_dir)[-1]["event"] == "run_end"  # nothing written
