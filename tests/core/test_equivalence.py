"""One meaning for a procedure: what `tiltlab check` predicts is what the simulated run journals.

Hypothesis writes procedures (moves, measures with their options, rate segments, repeats, fors, ifs,
sets, waits, settles) for random
simulated stations (chains, rates, accelerations, servo ringing, IMU and scan rates). Each is checked
and run; per step the checker's commanded pose equals the journal's step_end pose (1e-9 deg), per
measurement its expected increment equals the runtime's (1e-12 g), and its estimated duration is
within 1 % of the run's station time. The number of examples is bounded for CI; set
TILTLAB_EQUIVALENCE_EXAMPLES for a longer search (bench/bench_equivalence.py does).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from runtime_helpers import events, run

from tiltlab.engine.app import session
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model.station import load_station

EXAMPLES = int(os.environ.get("TILTLAB_EQUIVALENCE_EXAMPLES", "12"))
FRAMES = ("outer", "middle", "inner")

STATION = """tiltlab: 1
station: random
title: a random simulated station
scan_period: {scan} ms
table:
  driver: sim
  settle: {settle} s
  sim:
    settle_tau: {tau} s
    settle_freq: 4 Hz
    overshoot: {overshoot} %
    max_overshoot: {max_overshoot} arcsec
    tolerance: {tolerance} arcsec
    dwell: {inpos} s
  frames:
    outer:  {{axis: {a0}, travel: continuous, max_rate: {r0} deg/s, max_accel: {c0} deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}}
    middle: {{axis: {a1}, travel: continuous, max_rate: {r1} deg/s, max_accel: {c1} deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}}
    inner:  {{axis: {a2}, travel: continuous, max_rate: {r2} deg/s, max_accel: {c2} deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}}
imu:
  driver: sim
  mounting: {{x: +x, y: +y, z: +z}}
  output: {output}
  local_g: 9.80665 m/s^2
  rate: {rate} Hz
  resolution: 1 ug
  noise:
    density: 2 ug/sqrt(Hz)
"""


@st.composite
def stations(draw):
    axes = draw(st.permutations(["x", "y", "z"]))
    signs = [draw(st.sampled_from(["", "-"])) for _ in range(3)]
    return STATION.format(
        scan=draw(st.sampled_from([5, 10, 20])), settle=draw(st.sampled_from([0.5, 1, 2])),
        tau=draw(st.sampled_from([0.05, 0.1, 0.2])), overshoot=draw(st.sampled_from([0, 0.1, 1])),
        max_overshoot=draw(st.sampled_from([2, 5, 20])), tolerance=draw(st.sampled_from([0.2, 0.5, 1])),
        inpos=draw(st.sampled_from([0, 0.05, 0.1])),
        a0=signs[0] + axes[0], a1=signs[1] + axes[1], a2=signs[2] + axes[2],
        r0=draw(st.sampled_from([10, 20, 60])), r1=draw(st.sampled_from([10, 20, 60])), r2=draw(st.sampled_from([10, 20, 60])),
        c0=draw(st.sampled_from([10, 20, 100])), c1=draw(st.sampled_from([10, 20, 100])), c2=draw(st.sampled_from([10, 20, 100])),
        output=draw(st.sampled_from(["gravity-vector", "specific-force"])), rate=draw(st.sampled_from([100, 200, 400])))


frame = st.sampled_from(FRAMES)
angle = st.sampled_from([0, 1.5, -30, 45, 90, 120, -90.25, 180])
arcsec = st.sampled_from([1, 2, 5, -3, 10, 3600])
seconds = st.sampled_from([0, 0.01, 0.25, 0.5, 1, 1.5])
rates = st.sampled_from([-5, 2.5, 8])  # deg/s, within every drawn station's max_rate


def line(text: str) -> list[str]:
    return [text]


def simple():
    return st.one_of(
        st.builds(lambda f, a: line(f"move {f} to {a} deg"), frame, angle),
        st.builds(lambda f, a: line(f"move {f} by {a} arcsec"), frame, arcsec),
        st.builds(lambda f, a, g, b: line(f"move {f} to {a} deg, {g} by {b} arcsec"),
                  st.sampled_from(["outer"]), angle, st.sampled_from(["middle", "inner"]), arcsec),
        st.builds(lambda a: line(f"move middle to {a} deg at 5 deg/s"), angle),
        st.builds(lambda f, a: line(f"move {f} to {a} deg nowait"), frame, angle),
        st.just(line("wait until table.in_position timeout 60 s")),
        st.builds(lambda d: line(f"wait {d} s"), seconds),
        st.builds(lambda d: line(f"settle {d} s"), seconds),
        st.builds(lambda a: line(f"set v = {a} deg"), angle),
        st.builds(lambda f: line(f"move {f} to v"), frame),
        st.builds(lambda d: line(f"sample {d} s"), st.sampled_from([0.1, 0.5])),
        st.just(line("home")),
        # rate segments, each ended by an absolute move that places the frame again
        st.builds(lambda f, r, d, a: [f"repeat: 1", "steps:"] + block([line(f"rotate {f} at {r} deg/s for {d} s"),
                                                                      line(f"move {f} to {a} deg")]),
                  frame, rates, st.sampled_from([0, 0.3, 1]), angle),
        st.builds(lambda f, r, w, a: [f"repeat: 1", "steps:"] + block([line(f"rotate {f} at {r} deg/s"), line(w),
                                                                      line(f"stop {f}"), line(f"move {f} to {a} deg")]),
                  frame, rates, st.sampled_from(["wait 0.5 s", "sample 0.1 s", "log \"turning\""]), angle),
        st.builds(measure, st.lists(st.tuples(frame, arcsec), min_size=1, max_size=2, unique_by=lambda t: t[0]),
                  st.sampled_from([1, 2]), st.sampled_from([0.1, 0.5]), st.sampled_from([0, 0.2]), st.booleans(),
                  st.sampled_from([None, "true", "0.5 deg"]), st.sampled_from(["before-after", "before-after-back"]),
                  st.sampled_from([None, "3 arcsec"]), st.sampled_from([None, 0.9])),
    )


def measure(moves, repeat, dwell, settle, back, approach, design, spread=None, stop=None):
    what = ", ".join(f"{f} by {a} arcsec" for f, a in moves)
    return ([f"measure: step {what}", "axes: [x, y, z]", f"repeat: {repeat}", f"dwell: {dwell} s",
             f"settle: {settle} s", f"design: {design}"]
            + ([f"return: {'true' if back else 'false'}"] if design == "before-after" else [])
            + ([f"approach: {approach}"] if approach else [])
            # the repeats' starting points spread along the step (E127 with one repeat or the back design)
            + ([f"spread: {spread}"] if spread and repeat > 1 and design == "before-after" else [])
            # a sequential after window (E128 with the back design): the run may end it at a look
            + ([f"stop_when_decided: {stop}"] if stop and design == "before-after" else []))


def block(lines: list[list[str]]) -> list[str]:
    out = []
    for stmt in lines:
        out.append("  - " + stmt[0])
        out += ["    " + s for s in stmt[1:]]
    return out


def compound(children):
    body = st.lists(children, min_size=1, max_size=3)
    return st.one_of(
        st.builds(lambda n, b: [f"repeat: {n}", "steps:"] + block(b), st.integers(0, 2), body),
        st.builds(lambda vs, b: [f"for: v in [{', '.join(f'{a} deg' for a in vs)}]", "steps:"] + block(b),
                  st.lists(angle, min_size=1, max_size=2), body),
        st.builds(lambda a, t, e: [f"if: v > {a} deg", "then:"] + block(t) + (["else:"] + block(e) if e else []),
                  angle, body, st.lists(children, max_size=2)),
    )


statement = st.recursive(simple(), compound, max_leaves=6)


@st.composite
def procedures(draw):
    steps = draw(st.lists(statement, min_size=1, max_size=5))
    text = ["tiltlab: 1", "procedure: generated", "station: station.yaml", "params: {v: 10 deg, bound: 1 g}",
            'interlocks: ["not table.fault"]', "steps:", "  - start imu"] + block(steps)
    return "\n".join(text) + "\n"


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(station_text=stations(), proc_text=procedures())
def test_the_checker_predicts_what_the_simulated_run_journals(tmp_path_factory, station_text, proc_text):
    tmp = tmp_path_factory.mktemp("eq")
    (tmp / "station.yaml").write_text(station_text, encoding="utf-8")
    path = tmp / "generated.yaml"
    path.write_text(proc_text, encoding="utf-8")
    proc = dsl.load_procedure(path)
    station = load_station(tmp / "station.yaml")
    predicted = session.check(proc, station)
    assert not predicted.errors, [d.message for d in predicted.errors]

    result, *_ = run(path, tmp / "runs")
    assert result.status == "completed", result.reason
    ev = events(result.run_dir)

    ends = {e["step"]: e["pose_deg"] for e in ev if e["event"] == "step_end"}
    assert sorted(ends) == sorted(predicted.step_poses)
    for i, pose in predicted.step_poses.items():
        for f in FRAMES:
            assert abs(math.degrees(pose[f]) - ends[i][f]) <= 1e-9, (i, f, proc_text)

    journalled = [e for e in ev if e["event"] == "measurement"]
    assert len(journalled) == len(predicted.measurements)
    for m, e in zip(predicted.measurements, journalled):
        assert (m.planned.step, m.planned.repeat) == (e["step"], e["repeat"])
        for a in ("x", "y", "z"):
            assert abs(m.planned.expected_g[a] - e["expected_g"][a]) <= 1e-12, (a, proc_text)
        for f in FRAMES:  # where each repeat starts (a `spread` moves it)
            assert abs(m.planned.pose_deg[f] - e["pose_deg"][f]) <= 1e-9, (f, proc_text)
        assert m.planned.spread_deg == e.get("spread_deg"), proc_text
        assert (m.sequential is None) == ("sequential" not in e), proc_text

    # the check walks a sequential after window whole (the longest); the run's ended at a look
    saved = sum(e["sequential"]["dwell_s"] - (e["after"][1] - e["after"][0]) for e in journalled if "sequential" in e)
    assert saved >= -1e-6
    t_run = ev[-1]["t"] - ev[0]["t"]
    assert abs(predicted.duration_s - saved - t_run) <= 0.01 * t_run, (predicted.duration_s, saved, t_run, proc_text)


def test_the_8_step_estimate_includes_the_time_the_table_takes_to_come_into_position(tmp_path):
    """Issue 11: the 8-step with 3 s dwells was estimated at 33.03 s and ran 34.74 s (−4.9 %): the
    estimate left out the ringing decay to the tolerance, the in-position dwell and the scans."""
    repo = Path(__file__).resolve().parents[2]
    text = (repo / "procedures" / "paper-triaxial-8step.yaml").read_text(encoding="utf-8")
    text = text.replace("dwell: 60 s", "dwell: 3 s").replace("station: stations/paper.yaml",
                                                             f"station: {repo / 'procedures' / 'stations' / 'paper.yaml'}")
    path = tmp_path / "eight.yaml"
    path.write_text(text, encoding="utf-8")
    proc = dsl.load_procedure(path)
    predicted = session.check(proc, load_station(repo / "procedures" / "stations" / "paper.yaml"))
    result, *_ = run(path, tmp_path / "runs")
    ev = events(result.run_dir)
    t_run = ev[-1]["t"] - ev[0]["t"]
    assert result.status == "completed" and t_run > 34.0
    assert abs(predicted.duration_s - t_run) <= 0.01 * t_run, (predicted.duration_s, t_run)
