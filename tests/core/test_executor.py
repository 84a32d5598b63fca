"""The scan engine on the simulated station: the paper's 8-step procedure end to end, what the run
folder holds afterwards, and the semantics of statements, interlocks, timers and states."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from runtime_helpers import (
    EIGHT_STEP,
    PAPER_STATION,
    events,
    run,
    samples,
    sigma_difference,
    station_variant,
    window_mean,
    write_procedure,
)

from tiltlab.engine.core.run import executor as runtime
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Loc
from tiltlab.engine.model.gimbal import increment
from tiltlab.engine.model.station import load_station

K_SIGMA = 4.0  # 24 axis comparisons per run; a 4σ excursion is a real disagreement, not luck


@pytest.fixture(scope="module")
def eight_step(tmp_path_factory):
    out = tmp_path_factory.mktemp("eight")
    result, table, imu, clock = run(EIGHT_STEP, out)
    return result, table, imu, clock


def test_the_8_step_procedure_completes_on_the_simulated_station(eight_step):
    result, table, imu, clock = eight_step
    assert result.status == "completed", result.reason
    assert result.last_completed_step == 8
    ends = events(result.run_dir, "step_end")
    assert [e["step"] for e in ends] == list(range(1, 9))
    assert ends[-1]["pose_deg"] == {"outer": 0.0, "middle": 0.0, "inner": 0.0}  # step 8: home
    assert events(result.run_dir, "run_end")[-1]["status"] == "completed"
    assert (result.run_dir / "procedure.yaml").read_bytes() == EIGHT_STEP.read_bytes()
    assert (result.run_dir / "station.yaml").read_bytes() == PAPER_STATION.read_bytes()


def test_samples_csv_holds_every_sample_the_imu_produced(eight_step):
    result, table, imu, clock = eight_step
    s = samples(result.run_dir)
    assert len(s["seq"]) == imu.samples_produced == result.samples > 40_000
    assert np.array_equal(s["seq"], np.arange(len(s["seq"])))  # no gaps, in order
    assert np.all(np.diff(s["t"]) > 0)
    assert events(result.run_dir, "run_end")[-1]["samples"] == len(s["seq"])


def test_windows_are_the_dwell_at_the_imu_rate_and_lie_around_the_settling(eight_step):
    result, *_ = eight_step
    station = load_station(PAPER_STATION)
    s = samples(result.run_dir)
    wins = [w for w in events(result.run_dir, "window") if w["measurement"] is not None]
    assert len(wins) == 4
    for w in wins:
        assert w["t1"] - w["t0"] == pytest.approx(60.0)  # params.dwell of the file
        _, n = window_mean(s, w["t0"], w["t1"])
        assert n == w["n"] == 60 * int(station.imu_rate) + 1
        assert w["missing"] == 0
    for m in events(result.run_dir, "measurement"):
        # the move and the 5 s settle (params.settle) lie between the windows
        assert m["after"][0] - m["before"][1] >= 5.0


def test_the_journal_poses_give_back_the_expected_increment_to_full_precision(eight_step):
    """A reader (the reports, a user's script) recomputing expected_g from the journal's pose_deg and
    move_deg gets the runtime's own number: the angles are written in full, not rounded to 1e-9 deg
    (which is 9e-7 of a 2-arcsec move)."""
    result, *_ = eight_step
    station = load_station(PAPER_STATION)
    ms = events(result.run_dir, "measurement")
    assert len(ms) == 2
    for m in ms:
        assert m["move_deg"]["middle"] == pytest.approx(2 / 3600, rel=1e-14)  # as the procedure gives it
        pose = np.radians([m["pose_deg"][f] for f in ("outer", "middle", "inner")])
        move = np.radians([m["move_deg"][f] for f in ("outer", "middle", "inner")])
        recomputed = increment(station.geometry, pose, move)
        expected = np.array([m["expected_g"][a] for a in "xyz"])
        assert np.allclose(recomputed, expected, rtol=1e-12, atol=1e-20), (m["id"], recomputed - expected)


def test_measured_axes_agree_with_the_model_within_the_simulated_noise(eight_step):
    """On the paper's station (10 µg dead band) the measured axes of steps 5 and 7 see second-order
    increments (~1e-10 g): the dead band holds their output, and the difference is noise only."""
    result, *_ = eight_step
    station = load_station(PAPER_STATION)
    s = samples(result.run_dir)
    ms = events(result.run_dir, "measurement")
    assert [(m["step"], m["axes"]) for m in ms] == [(5, ["x", "y"]), (7, ["z"])]
    for m in ms:
        before, _ = window_mean(s, *m["before"])
        after, _ = window_mean(s, *m["after"])
        sigma = sigma_difference(station, m["before"][1] - m["before"][0], m["after"][0] - m["before"][0])
        for a in m["axes"]:
            i = "xyz".index(a)
            assert abs(m["expected_g"][a]) < 1e-9
            assert abs((after[i] - before[i]) - m["expected_g"][a]) < K_SIGMA * sigma, (m["id"], a)


def test_every_axis_agrees_with_the_exact_increment_without_the_dead_band(tmp_path):
    """The same procedure on the station without its resolution dead band: every axis, including the
    ~9.7 µg increments of the unmeasured ones, matches the model within K·σ of the simulated noise.
    (The station's scale-factor errors (≤ 120 ppm) and misalignments (≤ 8 arcsec) change a 9.7 µg
    increment by ~1 ng, three hundred times less than σ: they are not part of the bound.)"""
    st_path = station_variant(tmp_path, "paper-no-deadband", {"resolution: 10 ug": "resolution: 0 ug"})
    station = load_station(st_path)
    result, *_ = run(EIGHT_STEP, tmp_path / "runs", station_path=st_path, seed=3)
    assert result.status == "completed"
    s = samples(result.run_dir)
    big = 0
    for m in events(result.run_dir, "measurement"):
        pose = np.radians([m["pose_deg"][f] for f in ("outer", "middle", "inner")])
        move = np.radians([m["move_deg"][f] for f in ("outer", "middle", "inner")])
        assert np.allclose([m["expected_g"][a] for a in "xyz"], increment(station.geometry, pose, move), atol=1e-15)
        before, _ = window_mean(s, *m["before"])
        after, _ = window_mean(s, *m["after"])
        sigma = sigma_difference(station, m["before"][1] - m["before"][0], m["after"][0] - m["before"][0])
        assert 0.2e-6 < sigma < 0.4e-6  # 2 ug/sqrt(Hz) over 60 s, plus the drift: what the bound means
        for i, a in enumerate("xyz"):
            big += abs(m["expected_g"][a]) > 5e-6
            assert abs((after[i] - before[i]) - m["expected_g"][a]) < K_SIGMA * sigma, (m["id"], a)
    assert big == 2  # step 5's z and step 7's y: ~9.7 µg each, so the comparison has teeth


def test_the_journal_tells_the_run_in_order(eight_step):
    result, *_ = eight_step
    ev = events(result.run_dir)
    kinds = [e["event"] for e in ev]
    assert kinds[0] == "run_start" and kinds[-1] == "run_end"
    assert [(e["from"], e["to"]) for e in ev if e["event"] == "state"] == [("idle", "running"), ("running", "completed")]
    start = ev[0]
    for key in ("procedure", "procedure_file", "procedure_sha256", "station", "station_file", "seed", "realtime",
                "tiltlab_version", "drivers", "operator", "resumed_from"):
        assert key in start
    assert start["realtime"] is False and start["resumed_from"] is None
    cmds = [(e["command"], e["args"]) for e in ev if e["event"] == "command"]
    assert cmds[0] == ("enable", {})
    assert ("imu_start", {}) in cmds
    assert ("move_to", {"frame": "middle", "angle_deg": 90.0}) in cmds
    steps5 = [a for c, a in cmds if c == "move_by"]
    assert {a["frame"] for a in steps5} == {"inner", "middle"}
    assert all(a["delta_deg"] == pytest.approx(2 / 3600) for a in steps5)
    times = [e["t"] for e in ev]
    assert times == sorted(times)


def test_virtual_time_runs_far_faster_than_real_time(eight_step):
    result, *_ = eight_step
    assert result.station_time_s > 250
    assert result.scans == pytest.approx(result.station_time_s / 0.01, abs=2)
    assert result.overruns == 0


# ---------------------------------------------------------------- statements and SFC semantics


def test_wait_until_with_timeout_faults_and_settle_waits_in_position(tmp_path):
    proc = write_procedure(tmp_path, "  - move outer to 10 deg nowait\n"
                                     "  - wait until table.outer > 5 deg timeout 10 s\n"
                                     "  - settle 2 s\n"
                                     "  - wait until table.outer > 20 deg timeout 3 s\n")
    result, table, *_ = run(proc, tmp_path / "runs")
    assert result.status == "faulted" and "timeout" in result.reason and result.source == "timeout"
    ev = events(result.run_dir)
    starts = {e["step"]: e["t"] for e in ev if e["event"] == "step_start"}
    ends = {e["step"]: e["t"] for e in ev if e["event"] == "step_end"}
    # 5 deg at 20 deg/s^2 up to 20 deg/s: the condition holds at t = sqrt(2*5/20) ≈ 0.71 s
    assert ends[2] - starts[2] == pytest.approx(math.sqrt(0.5), abs=0.03)
    # settle: the table arrives at ~1.41 s, then in position, then 2 s more
    assert ends[3] >= 1.41 + 2.0
    assert ev[-1]["t"] - starts[4] == pytest.approx(3.0, abs=0.1)
    assert table.at_rest() or not table.status().moving


def test_set_log_for_if_repeat_and_checks(tmp_path):
    proc = write_procedure(tmp_path, '  - set n = 0\n'
                                     '  - repeat: 3\n'
                                     '    steps:\n'
                                     '      - set n = n + 1\n'
                                     '  - for: a in [1 deg, 2 deg]\n'
                                     '    steps:\n'
                                     '      - move outer to a\n'
                                     '  - if: table.outer > 1.5 deg\n'
                                     '    then:\n'
                                     '      - log "outer at {table.outer}, n = {n}"\n'
                                     '    else:\n'
                                     '      - log "wrong branch"\n'
                                     '  - expect n == 3\n'
                                     '  - expect n == 4, "deliberately false"\n'
                                     '  - assert abs(table.outer - 2 deg) < 1 arcsec\n')
    result, table, *_ = run(proc, tmp_path / "runs")
    assert result.status == "completed", result.reason
    logs = [e["message"] for e in events(result.run_dir, "log")]
    assert len(logs) == 1 and logs[0].startswith("outer at 2") and logs[0].endswith("n = 3")
    checks = events(result.run_dir, "check")
    assert [(c["passed"], c["hard"]) for c in checks] == [(True, False), (False, False), (True, True)]
    assert checks[1]["message"] == "deliberately false"
    assert result.step_results[6] == "fail" and result.step_results[5] == "pass"
    assert math.degrees(table.true_pose()[0]) == pytest.approx(2.0, abs=1 / 3600)


def test_a_failed_assert_aborts_through_the_safe_state(tmp_path):
    proc = write_procedure(tmp_path, "  - move outer to 30 deg nowait\n  - wait 1 s\n"
                                     "  - assert table.outer < 1 deg, \"outer moved\"\n  - move inner to 5 deg\n")
    result, table, *_ = run(proc, tmp_path / "runs")
    assert result.status == "aborted" and result.source == "assert" and "outer moved" in result.reason
    assert result.last_completed_step == 2
    assert events(result.run_dir, "safe_state")[0]["ok"] is True
    assert not table.status().moving  # stopped mid-move by the safe state, not at 30 deg
    assert math.degrees(table.true_pose()[0]) < 29


def test_measure_repeats_step_forward_and_return_goes_back(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n"
                                     "  - measure: step inner by $step\n    axes: [x]\n    repeat: 3\n    dwell: 2 s\n"
                                     "  - measure: step inner by 10 arcsec\n    axes: [x]\n    repeat: 2\n    return: true\n"
                                     "    label: back and forth\n")
    result, table, *_ = run(proc, tmp_path / "runs")
    assert result.status == "completed", result.reason
    ms = events(result.run_dir, "measurement")
    assert [m["repeat"] for m in ms] == [1, 2, 3, 1, 2]
    assert [m["id"] for m in ms] == [1, 2, 3, 4, 5]  # numbered from 1, as steps and repeats
    inner = [m["pose_deg"]["inner"] * 3600 for m in ms]
    assert inner == pytest.approx([0, 2, 4, 6, 6])  # forward each repeat; `return` comes back
    assert ms[3]["label"] == "back and forth"
    assert ms[0]["after"][1] - ms[0]["after"][0] == pytest.approx(2.0)  # dwell: 2 s
    assert ms[3]["after"][1] - ms[3]["after"][0] == pytest.approx(5.0)  # params.dwell
    assert math.degrees(table.true_pose()[2]) * 3600 == pytest.approx(6.0, abs=0.2)


def test_sampling_without_the_imu_faults(tmp_path):
    proc = write_procedure(tmp_path, "  - sample 1 s as noise\n")
    result, *_ = run(proc, tmp_path / "runs")
    assert result.status == "faulted" and result.source == "imu" and "start imu" in result.reason


def test_sample_window_is_journalled_with_its_name(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n  - sample 3 s as noise\n")
    result, *_ = run(proc, tmp_path / "runs")
    w = events(result.run_dir, "window")
    assert len(w) == 1 and w[0]["phase"] == "noise" and w[0]["n"] == 601
    assert w[0]["seq"][1] - w[0]["seq"][0] == 600


@pytest.mark.clock
def test_in_real_time_a_window_holds_the_samples_docs_run_folder_says(tmp_path):
    """In real time the IMU's sample grid is not aligned with the scan that opens a window, so a window
    of D s at R Hz holds D·R samples (floor(D·R) or floor(D·R) + 1 when D·R is not whole), not the
    aligned grid's D·R + 1; the window event's n is what samples.csv has in [t0, t1], both ends in."""
    from tiltlab.engine.app import session

    proc = write_procedure(tmp_path, "  - start imu\n  - wait 0.2 s\n  - sample 1 s as a\n  - sample 0.5025 s as b\n")
    result = session.start(str(proc), out=tmp_path / "runs", realtime=True, reports=False)
    assert result.status == "completed", result.reason
    s = samples(result.run_dir)
    wins = {w["phase"]: w for w in events(result.run_dir, "window")}
    for phase, d in (("a", 1.0), ("b", 0.5025)):
        w = wins[phase]
        assert round((w["t1"] - w["t0"]) * 1e6) == round(d * 1e6)
        in_window = (s["t"] >= w["t0"]) & (s["t"] <= w["t1"])
        assert w["n"] == int(in_window.sum())
        assert w["seq"] == [int(s["seq"][in_window][0]), int(s["seq"][in_window][-1])]
        assert w["n"] in (math.floor(d * 200), math.floor(d * 200) + 1), (phase, w["n"])
        assert w["missing"] == 0  # the alignment is not a loss
        on_grid = bool(np.any(np.abs(s["t"] - w["t0"]) < 0.5e-6))  # a sample on t0: the aligned case
        if d == 1.0:
            assert w["n"] == (201 if on_grid else 200)


@pytest.mark.clock
def test_the_once_a_second_flush_counts_from_the_runs_start_whatever_the_clocks_origin(tmp_path, monkeypatch):
    """Samples go to disk once a second of station time since the run started: a run whose clock starts
    at 1000 s (a resumed segment's offset, a real clock made before the run) flushes at the same moments
    of its run as one whose clock starts at 0, not at once on its first scan."""
    from runtime_helpers import sim_drivers

    from tiltlab.engine.app.session import load, start

    proc_path = write_procedure(tmp_path, "  - start imu\n  - sample 3.5 s\n")
    flushes: list[float] = []
    real = runtime.Executor._flush_samples
    monkeypatch.setattr(runtime.Executor, "_flush_samples", lambda self: (flushes.append(self.img.t), real(self))[1])
    seen = {}
    for t0 in (0.0, 1000.0):
        flushes.clear()
        proc, station = load(str(proc_path), None)
        result = start(str(proc_path), out=tmp_path / f"runs{t0:g}", proc=proc, station=station,
                       drivers=sim_drivers(station, 0, t0), reports=False)
        assert result.status == "completed", result.reason
        seen[t0] = [round(t - t0, 6) for t in flushes]
    assert seen[0.0] == seen[1000.0]


@pytest.mark.clock
def test_pause_waits_at_the_step_boundary_and_scans_go_on(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 2 s\n  - wait 1 s\n")

    class PauseAfterStep2(runtime.Observer):
        tick_every, tick_seconds = 1, 0.0
        ex = None
        paused_at = None

        def step_end(self, step):
            if step.index == 2:
                self.ex.request_pause()

        def state(self, old, new, reason):
            if new == "paused":
                self.paused_at = self.ex.img.t

        def tick(self, ex_):
            self.ex = ex_
            if self.paused_at is not None and ex_.img.t - self.paused_at >= 4.0:
                ex_.request_resume()

    obs = PauseAfterStep2()
    # the executor reaches the observer through tick before step 2 ends
    result, *_ = run(proc, tmp_path / "runs", observer=obs)
    assert result.status == "completed"
    states = [(e["from"], e["to"]) for e in events(result.run_dir, "state")]
    assert states == [("idle", "running"), ("running", "paused"), ("paused", "running"), ("running", "completed")]
    ev = events(result.run_dir)
    t_pause = next(e["t"] for e in ev if e["event"] == "state" and e["to"] == "paused")
    t_go = next(e["t"] for e in ev if e["event"] == "state" and e["from"] == "paused")
    assert t_go - t_pause == pytest.approx(4.0, abs=0.02)
    s = samples(result.run_dir)
    assert np.any((s["t"] > t_pause) & (s["t"] < t_go))  # the IMU is still recorded while paused


# ---------------------------------------------------------------- conditions

def test_a_condition_that_is_not_boolean_is_an_error_at_its_place():
    img = runtime.Image()
    env = ex.Env({}, None, img.signal)
    node = ir.Binary("+", ir.Name("table.outer", "signal", Loc("p.yaml", 7, 9)), ir.Num(1.0, u.ANGLE, Loc("p.yaml", 7, 23)),
                     Loc("p.yaml", 7, 21))
    with pytest.raises(ex.EvalError) as e:
        runtime.condition(node, env)
    assert (e.value.loc.line, e.value.loc.column) == (7, 9) or e.value.diagnostics[0].line == 7
    assert "condition" in e.value.diagnostics[0].message


def test_every_step_is_active_for_at_least_one_scan(tmp_path):
    proc = write_procedure(tmp_path, "  - set a = 1\n  - set b = a + 1\n  - log \"b = {b}\"\n")
    result, *_ = run(proc, tmp_path / "runs")
    assert result.status == "completed"
    starts = [e["t"] for e in events(result.run_dir, "step_start")]
    assert np.diff(starts) == pytest.approx([0.01, 0.01])  # one scan each, on the 10 ms grid
    assert events(result.run_dir, "log")[0]["message"] == "b = 2"


_stmt = st.one_of(
    st.builds(lambda d: (f"wait {d} s", ("wait", d)), st.sampled_from([0.01, 0.5, 1.25, 3])),
    st.builds(lambda f, a: (f"move {f} to {a} deg", ("move", f, a)), st.sampled_from(["outer", "middle", "inner"]),
              st.integers(-90, 90)),
    st.builds(lambda f, a: (f"move {f} by {a} arcsec", ("step", f, a)), st.sampled_from(["outer", "middle", "inner"]),
              st.integers(-20, 20)),
    st.builds(lambda d: (f"settle {d} s", ("settle", d)), st.sampled_from([0.2, 1])),
)


@settings(max_examples=12, deadline=None)
@given(st.lists(_stmt, min_size=1, max_size=5))
def test_any_sequence_of_moves_and_waits_keeps_the_journal_and_the_table_consistent(tmp_path_factory, stmts):
    tmp = tmp_path_factory.mktemp("prop")
    text = "  - start imu\n" + "".join(f"  - {s}\n" for s, _ in stmts)
    proc = write_procedure(tmp, text)
    result, table, imu, clock = run(proc, tmp / "runs")
    assert result.status == "completed", result.reason
    ev = events(result.run_dir)
    assert [e["t"] for e in ev] == sorted(e["t"] for e in ev)
    bounds = [(e["event"], e["step"]) for e in ev if e["event"] in ("step_start", "step_end")]
    assert bounds == [(k, i) for i in range(1, len(stmts) + 2) for k in ("step_start", "step_end")]
    starts = {e["step"]: e["t"] for e in ev if e["event"] == "step_start"}
    ends = {e["step"]: e["t"] for e in ev if e["event"] == "step_end"}
    target = {"outer": 0.0, "middle": 0.0, "inner": 0.0}
    for i, (_, what) in enumerate(stmts, start=2):
        if what[0] in ("wait", "settle"):
            assert ends[i] - starts[i] >= what[1] - 1e-6
        elif what[0] == "move":
            target[what[1]] = float(what[2])
        else:
            target[what[1]] += what[2] / 3600
        assert ends[i] - starts[i] >= 0.01 - 1e-9  # every step lasts at least one scan
    assert ev[-2]["event"] == "state" and ev[-2]["to"] == "completed"
    assert events(result.run_dir, "step_end")[-1]["pose_deg"] == pytest.approx(target, abs=1e-9)
    # the table is where the setpoints say, to its accuracy (the last step may leave it ringing)
    assert np.degrees(table.true_pose()) == pytest.approx([target[f] for f in ("outer", "middle", "inner")],
                                                          abs=5 / 3600)
    s = samples(result.run_dir)
    assert np.array_equal(s["seq"], np.arange(len(s["seq"]))) and len(s["seq"]) == imu.samples_produced


def test_the_runtime_and_the_checker_serve_every_signal_the_language_names():
    """engine/lang/signals.py declares the signals once; the scan's process image and the checker's
    symbolic station serve each of them with its declared dimension (or a boolean)."""
    from tiltlab.engine.core.check import checker
    from tiltlab.engine.core.run import executor as runtime
    from tiltlab.engine.lang import parser as dsl
    from tiltlab.engine.lang import statement_parser
    from tiltlab.engine.lang.signals import SIGNALS
    from tiltlab.engine.model.station import load_station

    assert statement_parser.SIGNALS is SIGNALS and set(runtime.Image.__slots__) >= {s.attr for s in SIGNALS.values()}
    proc = dsl.parse_procedure("tiltlab: 1\nprocedure: p\nsteps: [home]\n", "p.yaml")
    symbolic = checker._Checker(proc, load_station(PAPER_STATION), 0.01, 3.0)
    img = runtime.Image()
    for name, sig in SIGNALS.items():
        for v in (img.signal(name), symbolic.signal(name)):
            assert isinstance(v, bool) if sig.dim is None else (isinstance(v, u.Quantity) and v.dim == sig.dim), name


def test_a_slow_move_the_long_way_round_is_given_the_time_it_needs(tmp_path):
    """The motion timeout is the trapezoid of the move as commanded: at its `at` rate, over the whole
    way (from -90.25 deg to 180 deg a continuous frame turns 270.25 deg, not -89.75 deg): 54 s at
    5 deg/s, beyond the 41 s the wrapped distance at max_rate gave."""
    proc = write_procedure(tmp_path, "  - move middle to -90.25 deg\n  - move middle to 180 deg at 5 deg/s\n")
    result, table, *_ = run(proc, tmp_path / "runs")
    assert result.status == "completed", result.reason
    assert math.degrees(table.setpoints()["middle"]) == pytest.approx(180.0)
