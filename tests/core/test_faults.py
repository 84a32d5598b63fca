"""Faults end in the station's safe state with the reason recorded and every sample kept; `resume`
then completes the procedure.

In-process tests drive the executor on the simulated station and look at the simulator afterwards;
the signal tests run a real `tiltlab run` process. Those use the hidden `--pace F` option (virtual
time at F times wall time) so that the run is slow enough to be signalled in the middle of a
measurement, and `tiltlab resume` on the same folder afterwards.
"""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest
from runtime_helpers import (
    events,
    journal_lines,
    run,
    run_cli,
    samples,
    segments,
    sim_drivers,
    start_cli,
    station_variant,
    wait_for,
    wait_for_run_folder,
    write_procedure,
)

from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.app import session
from tiltlab.engine.core.devices import DriverFault, LinkLost
from tiltlab.engine.core.run import executor as runtime
from tiltlab.engine.model.station import load_station


@pytest.fixture(autouse=True)
def _no_plots(monkeypatch):  # the reports' figures are not what these tests are about (and cost ~0.7 s a
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")  # run; tests/test_html_report.py checks them)


STEPS = ("  - start imu\n"
         "  - move middle to 90 deg\n"
         "  - measure: step inner by $step, middle by $step\n    axes: [x, y]\n    dwell: 4 s\n"
         "  - move middle to 0 deg\n"
         "  - measure: step middle by $step\n    axes: [z]\n    dwell: 4 s\n"
         "  - home\n")


class At(runtime.Observer):
    """Calls `action(executor)` once, on the first scan where `when(executor)` holds."""

    tick_every, tick_seconds = 1, 0.0

    def __init__(self, when, action):
        self.when, self.action, self.done = when, action, False

    def tick(self, ex):
        if not self.done and self.when(ex):
            self.done = True
            self.action(ex)


def in_safe_state(table, clock) -> None:
    """What the simulator says after the safe state [stop, hold]: braked to rest and holding there."""
    st = table.status()
    assert not st.moving
    assert all(st.in_position.values())
    # what is left is the servo's ringing inside the in-position window: |rate| <= 2π f · window
    p = table.params
    assert np.all(np.abs(table.rate()) <= 2 * math.pi * p.settle_freq * p.tolerance)
    pose = table.true_pose()
    clock.advance(30.0)
    assert table.at_rest()
    assert np.allclose(table.true_pose(), pose, atol=5e-6)  # held, not drifting away


def record_intact(run_dir, status, source) -> list[dict]:
    ev = events(run_dir)
    assert ev[0]["event"] == "run_start"
    fault = [e for e in ev if e["event"] == "fault"]
    assert len(fault) == 1 and fault[0]["source"] == source
    safe = [e for e in ev if e["event"] == "safe_state"]
    assert len(safe) == 1 and safe[0]["ok"] is True and safe[0]["actions"] == ["stop", "hold"]
    assert safe[0]["table"]["moving"] is False
    end = ev[-1]
    assert end["event"] == "run_end" and end["status"] == status and end["reason"] == fault[0]["reason"]
    s = samples(run_dir)
    assert len(s["seq"]) > 0 and np.all(np.diff(s["seq"]) == 1)  # no gaps (a real device need not start at 0)
    assert end["samples"] == len(s["seq"])
    return ev


def resume_and_complete(run_dir, seed=1):
    station = load_station(run_dir / "station.yaml")
    table, imu, clock = sim_drivers(station, seed)
    result = session.resume(run_dir, drivers=(table, imu, clock), reports=False)
    assert result.status == "completed", result.reason
    ev = events(run_dir)
    starts = [e for e in ev if e["event"] == "run_start"]
    assert len(starts) == 2 and starts[1]["resumed_from"] == str(run_dir)
    after = ev[ev.index(starts[1]):]
    first_step = after[[e["event"] for e in after].index("step_start")]
    assert first_step["step"] == starts[1]["resume_after_step"] + 1
    assert [e["step"] for e in after if e["event"] == "step_end"][-1] == 6
    assert ev[-1]["event"] == "run_end" and ev[-1]["status"] == "completed"
    for seg in segments(run_dir):  # each device session numbers its samples from 0, without gaps
        assert np.array_equal(seg["seq"], np.arange(len(seg["seq"])))
    assert np.all(np.diff(samples(run_dir)["t"]) > 0)  # the resumed clock continues after the first
    return result, table, ev


def test_table_fault_mid_move(tmp_path):
    proc = write_procedure(tmp_path, STEPS)
    obs = At(lambda ex: ex.step_index == 2 and ex.img.moving and math.degrees(ex.img.middle) > 30,
             lambda ex: ex.table.inject_fault("amplifier overcurrent on middle"))
    result, table, imu, clock = run(proc, tmp_path / "runs", observer=obs)
    assert obs.done
    assert result.status == "faulted" and result.source == "table"
    assert "amplifier overcurrent on middle" in result.reason
    assert result.last_completed_step == 1
    in_safe_state(table, clock)
    assert 30 < math.degrees(table.true_pose()[1]) < 89  # braked where it was, not at the target
    record_intact(result.run_dir, "faulted", "table")
    assert len(samples(result.run_dir)["seq"]) == imu.samples_produced
    _, table2, ev = resume_and_complete(result.run_dir)
    resumed = ev[[e["event"] for e in ev].index("run_start", 1):]
    moves = [e["args"] for e in resumed if e["event"] == "command" and e["command"] == "move_to"]
    assert moves[:3] == [{"frame": f, "angle_deg": 0.0} for f in ("outer", "middle", "inner")]  # step 1's pose


def test_an_interlock_that_trips(tmp_path):
    """The IMU warms up at 36 °C/h; the interlock allows 25.25 °C, so it trips after 24.5 s, in step 5."""
    hot = station_variant(tmp_path, "hot", {"drift: 0.05 degC/h": "drift: 36 degC/h"})
    proc = write_procedure(tmp_path, STEPS, station=hot, interlocks='["not table.fault", "imu.temp < 25.25 degC"]')
    result, table, imu, clock = run(proc, tmp_path / "runs")
    assert result.status == "faulted" and result.source == "interlock"
    assert result.reason == "interlock tripped: imu.temp < 25.25 degC"
    ev = record_intact(result.run_dir, "faulted", "interlock")
    fault = next(e for e in ev if e["event"] == "fault")
    # 25.245 °C (reported to 0.01 °C, rounded: 25.25) is reached at 24.5 s; the next scan trips
    assert fault["step"] == 5 and 24.5 <= fault["t"] <= 24.52
    s = samples(result.run_dir)
    assert s["temp"][-1] >= 25.25 and np.all(s["temp"][s["t"] < 24.49] < 25.25)
    in_safe_state(table, clock)
    # the resumed run starts cold again: it finishes the remaining steps well within 25 s
    _, _, ev = resume_and_complete(result.run_dir)
    ms = [e for e in ev if e["event"] == "measurement"]
    assert [(m["id"], m["step"]) for m in ms] == [(1, 3), (2, 5)]


def test_an_imu_that_stops_sending(tmp_path):
    proc = write_procedure(tmp_path, STEPS)
    obs = At(lambda ex: ex.step_index == 3 and ex.windows, lambda ex: ex.imu.stall())
    result, table, imu, clock = run(proc, tmp_path / "runs", observer=obs)
    assert obs.done
    assert result.status == "faulted" and result.source == "imu" and "stopped sending" in result.reason
    ev = record_intact(result.run_dir, "faulted", "imu")
    fault = next(e for e in ev if e["event"] == "fault")
    s = samples(result.run_dir)
    assert 0.5 <= fault["t"] - s["t"][-1] <= 0.52  # alive() turns false after 0.5 s of silence
    assert not [e for e in ev if e["event"] == "measurement"]  # the cut measurement is not reported
    in_safe_state(table, clock)
    resume_and_complete(result.run_dir)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_in_process_runs_the_safe_state(tmp_path, signum):
    proc = write_procedure(tmp_path, STEPS)
    obs = At(lambda ex: ex.step_index == 3 and ex.img.moving, lambda ex: os.kill(os.getpid(), signum))
    result, table, imu, clock = run(proc, tmp_path / "runs", observer=obs)
    assert result.status == "aborted" and result.source == "signal"
    assert result.reason == {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)"}[signum]
    record_intact(result.run_dir, "aborted", "signal")
    in_safe_state(table, clock)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored


REPEATS = ("  - start imu\n"
           "  - move middle to 90 deg\n"
           "  - measure: step inner by $step, middle by $step\n    axes: [x, y]\n    dwell: 4 s\n    repeat: 3\n"
           "  - home\n")


class OnDisk(runtime.Observer):
    """At the instant each `measurement` event is journalled (a SIGKILL could land right after it),
    what the run folder holds on disk for it, as another process would read it."""

    def __init__(self, out):
        self.out, self.seen = out, []

    def event(self, rec):
        if rec["event"] != "measurement":
            return
        run_dir = next(p for p in self.out.iterdir() if p.is_dir())  # runs/ also holds tiltlab.sqlite
        ev = journal_lines(run_dir)
        after = [e for e in ev if e["event"] == "window" and e.get("measurement") == rec["id"] and e["phase"] == "after"]
        on_disk = [e["id"] for e in ev if e["event"] == "measurement"]
        s = samples(run_dir)  # complete lines only
        n_after = int(np.sum((s["t"] >= after[0]["t0"]) & (s["t"] <= after[0]["t1"])))
        self.seen.append((rec["id"], on_disk, n_after, after[0]["n"], int(s["seq"][-1]), after[0]["seq"][1]))


def test_each_repeat_is_on_disk_when_its_measurement_event_is(tmp_path):
    """A run killed between two repeats leaves the completed repeats complete: the event and every
    sample of its windows are in the files before the run goes on (review finding 15)."""
    proc = write_procedure(tmp_path, REPEATS, params="{step: 2 arcsec, dwell: 4 s, settle: 1 s, bound: 10 ug}")
    obs = OnDisk(tmp_path / "runs")
    result, *_ = run(proc, tmp_path / "runs", observer=obs)
    assert result.status == "completed", result.reason
    assert [x[0] for x in obs.seen] == [1, 2, 3]  # numbered from 1
    for mid, on_disk, n_after, n_window, last_seq_on_disk, last_seq_window in obs.seen:
        assert on_disk[-1] == mid
        assert last_seq_on_disk >= last_seq_window
        assert n_after == n_window == 4 * 200 + 1


def test_an_imu_interlock_that_tripped_trips_again_on_resume_before_the_move_back(tmp_path):
    """docs/runtime.md "Resume": the IMU restarts before the table is moved back, and its interlocks
    are armed from its first sample, so a pose that violates one faults the resumed run at once."""
    steps = ("  - move middle to 90 deg\n  - start imu\n  - wait 1 s\n  - move middle to 0 deg\n  - home\n")
    proc = write_procedure(tmp_path, steps, interlocks='["not table.fault", "imu.y < -0.5 g"]')
    result, *_ = run(proc, tmp_path / "runs")
    assert result.status == "faulted" and result.source == "interlock" and result.last_completed_step == 3
    station = load_station(result.run_dir / "station.yaml")
    table, imu, clock = sim_drivers(station, 1)  # a fresh simulated table stands at 0: imu.y = 0 g
    again = session.resume(result.run_dir, drivers=(table, imu, clock), reports=False)
    assert again.status == "faulted" and again.source == "interlock", again.reason
    ev = events(result.run_dir)
    start2 = [e for e in ev if e["event"] == "run_start"][1]
    fault2 = [e for e in ev if e["event"] == "fault"][1]
    assert fault2["t"] - start2["t"] < 0.1  # on the IMU's first samples, not when the table got back
    assert again.last_completed_step == 3 and abs(math.degrees(table.true_pose()[1])) < 10


# ---------------------------------------------------------------- real processes

def _mid_measurement(run_dir):
    """True once measurement 1's before-window is complete and its after-window is not."""
    ev = journal_lines(run_dir)
    return any(e["event"] == "window" and e.get("measurement") == 1 and e["phase"] == "before" for e in ev) and \
        not any(e["event"] == "measurement" for e in ev)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_tiltlab_run_signalled_mid_measurement_then_resumed(tmp_path, signum):
    proc = write_procedure(tmp_path, STEPS)
    out = tmp_path / "runs"
    p = start_cli(["run", str(proc), "--out", str(out), "--pace", "8"], cwd=tmp_path)
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: _mid_measurement(run_dir), what="the middle of measurement 1")
        p.send_signal(signum)
        stdout, stderr = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == 1, stderr
    assert "aborted" in stdout and "safe state: stop, hold (ok)" in stdout
    ev = record_intact(run_dir, "aborted", "signal")
    assert next(e for e in ev if e["event"] == "fault")["step"] == 3
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "completed" in r.stdout and str(run_dir) in r.stdout
    ev = events(run_dir)
    assert ev[-1]["status"] == "completed"
    m = [e for e in ev if e["event"] == "measurement"]
    assert [e["step"] for e in m] == [3, 5]
    for seg in segments(run_dir):
        assert np.array_equal(seg["seq"], np.arange(len(seg["seq"])))


def test_sigkill_mid_measurement_loses_no_flushed_sample_and_resumes(tmp_path):
    proc = write_procedure(tmp_path, STEPS)
    out = tmp_path / "runs"
    p = start_cli(["run", str(proc), "--out", str(out), "--pace", "8"], cwd=tmp_path)
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: _mid_measurement(run_dir), what="the middle of measurement 1")
        flushed = (run_dir / "samples.rec").read_bytes()
        p.kill()
        p.wait(timeout=10)
    finally:
        p.kill()
    assert p.returncode == -signal.SIGKILL
    flushed = flushed[: 128 + (len(flushed) - 128) // 48 * 48]  # whole records the OS had at that moment
    assert (len(flushed) - 128) // 48 > 1000  # the before-window at least: 4 s at 200 Hz, flushed every second
    ev = journal_lines(run_dir)
    assert not any(e["event"] == "run_end" for e in ev)
    r = run_cli(["resume", str(run_dir)], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    final = (run_dir / "samples.rec").read_bytes()
    assert final.startswith(flushed)
    ev = events(run_dir)
    start2 = [e for e in ev if e["event"] == "run_start"][1]
    assert start2["resume_after_step"] == 2
    assert ev[-1]["event"] == "run_end" and ev[-1]["status"] == "completed"
    assert [e["step"] for e in ev if e["event"] == "measurement"] == [3, 5]
    segs = segments(run_dir)
    assert len(segs) == 2
    for seg in segs:
        assert np.array_equal(seg["seq"], np.arange(len(seg["seq"])))
    assert (run_dir / "result.json").exists()


def test_sigkill_between_repeats_keeps_the_completed_repeat_for_the_report(tmp_path):
    from tiltlab.reports.render.write import write_all

    proc = write_procedure(tmp_path, REPEATS, params="{step: 2 arcsec, dwell: 4 s, settle: 1 s, bound: 10 ug}")
    out = tmp_path / "runs"
    p = start_cli(["run", str(proc), "--out", str(out), "--pace", "8"], cwd=tmp_path)
    try:
        run_dir = wait_for_run_folder(out)
        wait_for(lambda: any(e["event"] == "measurement" for e in journal_lines(run_dir)), what="repeat 1")
        p.kill()
        p.wait(timeout=10)
    finally:
        p.kill()
    assert p.returncode == -signal.SIGKILL
    ev = events(run_dir)
    assert not any(e["event"] == "run_end" for e in ev)
    m0 = next(e for e in ev if e["event"] == "measurement")
    assert m0["id"] == 1 and m0["repeat"] == 1  # numbered from 1, as steps and repeats
    windows = {w["phase"]: w for w in ev if w["event"] == "window" and w.get("measurement") == 1}
    result = write_all(run_dir)
    assert result["status"] == "incomplete"
    got = next(m for m in result["measurements"] if m["id"] == 1)
    for phase in ("before", "after"):  # every sample of both windows was on disk before the kill
        assert got["windows"][phase]["n"] == windows[phase]["n"] == 4 * 200 + 1
    assert set(got["verdict"]) == {"x", "y"} and "no-data" not in got["verdict"].values()


# ---------------------------------------------------------------- real time: overruns and the watchdog

def test_real_time_keeps_the_scan_period(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 1 s\n")
    result = session.start(str(proc), out=tmp_path / "runs", realtime=True, reports=False)
    assert result.status == "completed", result.reason
    assert events(result.run_dir, "run_start")[0]["realtime"] is True
    assert result.wall_s == pytest.approx(result.station_time_s, abs=0.3)
    due = result.station_time_s / 0.01
    assert result.scans <= due + 2  # never faster than the period
    assert result.scans >= 0.5 * due  # a loaded machine skips some late grid points, not most
    assert result.overruns < result.scans / 4


def test_the_watchdog_faults_after_consecutive_overruns(tmp_path):
    """A table link that takes 15 ms per status read cannot keep a 10 ms scan: after the station's
    watchdog_overruns (10) late scans in a row the run faults, through the safe state."""
    from tiltlab.drivers.clock import RealClock
    from tiltlab.drivers.sim.imu import SimImu
    from tiltlab.drivers.sim.table import SimTurntable

    class SlowLinkTable(SimTurntable):
        def status(self):
            time.sleep(0.015)
            return super().status()

    proc_path = write_procedure(tmp_path, "  - start imu\n  - wait 5 s\n")
    proc, station = session.load(str(proc_path), None)
    clock = RealClock()
    table = SlowLinkTable(station, clock)
    imu = SimImu(station, table, clock)
    result = session.start(str(proc_path), out=tmp_path / "runs", proc=proc, station=station, reports=False,
                           drivers=(table, imu, clock))
    assert result.status == "faulted" and result.source == "watchdog"
    assert "10 consecutive scan overruns" in result.reason
    assert result.overruns == 10 and result.station_time_s < 1.0
    record_intact(result.run_dir, "faulted", "watchdog")


def test_a_lost_table_link_faults_and_the_record_says_the_safe_state_failed(tmp_path):
    proc = write_procedure(tmp_path, STEPS)
    obs = At(lambda ex: ex.step_index == 2 and ex.img.moving, lambda ex: ex.table.close())
    result, table, imu, clock = run(proc, tmp_path / "runs", observer=obs)
    assert result.status == "faulted" and result.source == "table"
    # the simulator's status() still answers after close() with the braked table, which then reports
    # in position short of its target: the arrival check (item 5) faults the move where it stopped
    assert "used after close" in result.reason or "the middle frame ended at" in result.reason, result.reason
    ev = events(result.run_dir)
    safe = next(e for e in ev if e["event"] == "safe_state")
    assert safe["ok"] is False
    assert any(err.startswith("stop:") and "used after close" in err for err in safe["errors"]), safe["errors"]
    assert ev[-1]["event"] == "run_end" and ev[-1]["status"] == "faulted"
    s = samples(result.run_dir)
    assert np.array_equal(s["seq"], np.arange(len(s["seq"]))) and len(s["seq"]) == imu.samples_produced


def test_resume_restores_the_variables_the_earlier_steps_set(tmp_path):
    proc = write_procedure(tmp_path, "  - start imu\n  - set target = 3 deg\n  - set k = 2\n"
                                     "  - wait 2 s\n  - move outer to k * target\n  - assert abs(table.outer - 6 deg) < 1 arcsec\n")
    obs = At(lambda ex: ex.step_index == 4 and ex.img.t > 1.0, lambda ex: ex.request_abort("operator stop", "signal"))
    result, *_ = run(proc, tmp_path / "runs", observer=obs)
    assert result.status == "aborted" and result.last_completed_step == 3
    station = load_station(result.run_dir / "station.yaml")
    table, imu, clock = sim_drivers(station)
    again = session.resume(result.run_dir, drivers=(table, imu, clock), reports=False)
    assert again.status == "completed", again.reason
    assert math.degrees(table.true_pose()[0]) == pytest.approx(6.0, abs=1 / 3600)


# ---------------------------------------------------------------- the same engine on hardware links

@pytest.fixture
def lab(tmp_path, monkeypatch):
    """The lab-modbus station behind its emulators: a Modbus TCP table server and an IMU streaming
    binary frames on a TCP port, on loopback, in real time (drivers/emulators.py)."""
    from runtime_helpers import REPO

    from tiltlab.drivers.emulators import (
        EmulatedStation,
        ImuStreamer,
        ModbusTableServer,
    )
    from tiltlab.drivers.modbus_table import ModbusConfig

    text = (REPO / "procedures" / "stations" / "lab-modbus.yaml").read_text(encoding="utf-8")
    text = text.replace("max_rate: 20 deg/s, max_accel: 20 deg/s^2", "max_rate: 60 deg/s, max_accel: 240 deg/s^2")
    st_path = tmp_path / "lab-fast.yaml"
    st_path.write_text(text, encoding="utf-8")
    station = load_station(st_path)
    emu = EmulatedStation(station, seed=2)
    server = ModbusTableServer(emu, ModbusConfig.from_settings(station.table).registers, port=0).start()
    streamer = ImuStreamer(emu, fmt="binary", pty=False, port=0).start()
    monkeypatch.setenv("TILTLAB_TABLE_PORT", str(server.port))
    monkeypatch.setenv("TILTLAB_IMU_PORT", streamer.url)
    yield st_path, emu
    streamer.stop()
    server.stop()


LAB_STEPS = "  - start imu\n  - move middle to 30 deg\n  - sample 0.5 s as level\n  - home\n"


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_a_run_on_modbus_and_serial_links_in_real_time(tmp_path, lab):
    st_path, emu = lab
    proc = write_procedure(tmp_path, LAB_STEPS, station=st_path)
    result = session.start(str(proc), out=tmp_path / "runs", reports=False)
    assert result.status == "completed", result.reason
    start = events(result.run_dir, "run_start")[0]
    assert start["realtime"] is True and "modbus" in start["drivers"]["table"]["name"]
    assert math.degrees(emu.table.true_pose()[1]) == pytest.approx(0.0, abs=1 / 3600)  # home, on the emulator
    s = samples(result.run_dir)
    assert len(s["seq"]) >= 0.8 * 200 * result.station_time_s  # the stream arrived (a loaded machine may lag)
    w = events(result.run_dir, "window")[0]
    level, n = __import__("runtime_helpers").window_mean(s, w["t0"], w["t1"])
    assert n == w["n"] > 80
    # at middle 30 deg the paper chain's gravity vector reads y = -sin 30°, z = -cos 30° (± bias, noise)
    assert level[1] == pytest.approx(-0.5, abs=1e-3) and level[2] == pytest.approx(-math.cos(math.radians(30)), abs=1e-3)


def test_a_move_that_ends_away_from_its_target_faults_the_run(tmp_path, lab):
    """Issue 9 item 5: the station file says `word_order: little`, the controller sends and reads
    big-endian floats. `move middle to 30 deg` reaches the controller as ~1e-41 deg, the table stays
    at 0 and reports in position; the encoders are compared with the setpoint at the end of the
    move, and the run faults there instead of completing with every sample taken at the wrong pose."""

    st_path, emu = lab
    text = st_path.read_text(encoding="utf-8")
    assert text.count("word_order: big") == 1
    wrong = tmp_path / "lab-wrong-word-order.yaml"
    wrong.write_text(text.replace("word_order: big", "word_order: little"), encoding="utf-8")
    proc = write_procedure(tmp_path, LAB_STEPS, station=wrong)
    result = session.start(str(proc), out=tmp_path / "runs", reports=False)
    assert result.status == "faulted" and result.source == "table", result.reason
    assert result.reason.startswith("move: the middle frame ended at 0.000000 deg, target 30.000000 deg: "
                                    "off by 1.08e+05 arcsec, outside its accuracy 1 arcsec"), result.reason
    assert result.last_completed_step == 1
    (fault,) = events(result.run_dir, "fault")
    assert fault["step"] == 2
    assert not events(result.run_dir, "window")  # nothing was sampled at the wrong pose
    assert abs(math.degrees(emu.table.true_pose()[1])) < 1e-6  # the table never left 0
    assert events(result.run_dir, "safe_state")[0]["ok"] is True


ONE_COUNT_STATION = """tiltlab: 1
station: one-count
title: a table whose in-position window is as wide as its accuracy
scan_period: 5 ms
table:
  driver: sim
  settle: 0.5 s
  sim: {settle_tau: 0.2 s, settle_freq: 4 Hz, overshoot: 0.1 %, max_overshoot: 5 arcsec, tolerance: 1 arcsec, dwell: 0 s}
  frames:
    outer:  {axis: x, travel: continuous, max_rate: 10 deg/s, max_accel: 10 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: y, travel: continuous, max_rate: 10 deg/s, max_accel: 10 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: z, travel: continuous, max_rate: 10 deg/s, max_accel: 10 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imu:
  driver: sim
  mounting: {x: +x, y: +y, z: +z}
  output: gravity-vector
  local_g: 9.80665 m/s^2
  rate: 100 Hz
  resolution: 1 ug
  noise: {density: 2 ug/sqrt(Hz)}
"""


def test_a_move_that_reads_one_encoder_count_rounded_onto_its_accuracy_is_made(tmp_path):
    """The encoders read in whole counts: a frame within its accuracy of the target reads up to half
    a count further. Found by the check = run property: this table reports in position inside its
    1 arcsec window while it still rings, its 0.1 arcsec encoder rounds that to exactly 1 arcsec off,
    and the arrival check faulted a move that had been made."""
    st = tmp_path / "station.yaml"
    st.write_text(ONE_COUNT_STATION, encoding="utf-8")
    proc = write_procedure(tmp_path, "  - start imu\n  - rotate outer at 2.5 deg/s for 0 s\n  - move outer to -30 deg\n",
                           station=st)
    result, *_ = run(proc, tmp_path / "runs")
    assert result.status == "completed", result.reason
    (end,) = [e for e in events(result.run_dir, "step_end") if e["step"] == 3]
    assert abs(end["measured_deg"]["outer"] + 30.0) * 3600 <= 1.0 + 0.05 + 1e-9


def test_the_controllers_fault_bit_over_modbus_mid_move(tmp_path, lab):
    st_path, emu = lab
    proc = write_procedure(tmp_path, LAB_STEPS, station=st_path)
    obs = At(lambda ex: ex.step_index == 2 and ex.img.moving, lambda ex: emu.apply("fault amplifier trip"))
    result = session.start(str(proc), out=tmp_path / "runs", reports=False, observer=obs)
    assert result.status == "faulted" and result.source == "table" and "amplifier trip" in result.reason
    record_intact(result.run_dir, "faulted", "table")
    assert emu.table.at_rest() or not emu.table.status().moving
    assert 0 < math.degrees(emu.table.true_pose()[1]) < 29.9  # braked on the way, not at 30 deg


def test_a_longer_safe_state_homes_disables_and_stops_the_imu(tmp_path):
    st = station_variant(tmp_path, "safe-home", {"safe_state: [stop, hold]": "safe_state: [stop, home, disable, stop imu]"})
    proc = write_procedure(tmp_path, STEPS, station=st)
    obs = At(lambda ex: ex.step_index == 2 and math.degrees(ex.img.middle) > 40,
             lambda ex: ex.request_abort("operator stop", "signal"))
    result, table, imu, clock = run(proc, tmp_path / "runs", observer=obs)
    assert result.status == "aborted"
    safe = events(result.run_dir, "safe_state")[0]
    assert safe["ok"] is True and safe["actions"] == ["stop", "home", "disable", "stop imu"]
    assert np.allclose(table.true_pose(), 0.0, atol=2e-6) and not table.enabled
    assert not imu.alive()
    n = len(samples(result.run_dir)["seq"])
    assert n == imu.samples_produced  # recorded through the homing, up to `stop imu`


def test_home_in_the_safe_state_of_a_faulted_table_is_reported_as_not_reached(tmp_path):
    st = station_variant(tmp_path, "safe-home", {"safe_state: [stop, hold]": "safe_state: [stop, home]"})
    proc = write_procedure(tmp_path, STEPS, station=st)
    obs = At(lambda ex: ex.step_index == 2 and math.degrees(ex.img.middle) > 40,
             lambda ex: ex.table.inject_fault("encoder error"))
    result, table, *_ = run(proc, tmp_path / "runs", observer=obs)
    assert result.status == "faulted" and result.source == "table"
    safe = events(result.run_dir, "safe_state")[0]
    assert safe["ok"] is False and safe["errors"][0].startswith("home: the table did not reach 0 deg")
    assert math.degrees(table.true_pose()[1]) > 40  # a faulted controller does not move


def test_a_full_disk_faults_the_run_and_the_safe_state_still_runs(tmp_path):
    """samples.rec on a device that is full (/dev/full: every write fails with ENOSPC)."""
    from tiltlab.engine.record.run_folder import Journal, SampleWriter

    proc_path = write_procedure(tmp_path, STEPS)
    proc, station = session.load(str(proc_path), None)
    table, imu, clock = sim_drivers(station)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    journal, writer = Journal(run_dir / "journal.jsonl"), SampleWriter(run_dir / "samples.rec")
    full = os.open("/dev/full", os.O_WRONLY)  # the writer's file descriptor now writes to a full device
    os.dup2(full, writer._file.fd)
    os.close(full)
    result = runtime.Executor(proc, station, table, imu, clock, journal=journal, samples=writer).run()
    assert result.status == "faulted" and result.source == "runtime" and "samples.rec" in result.reason
    assert "No space left on device" in result.reason
    safe = next(e for e in events(run_dir, "safe_state"))
    assert safe["actions"] == ["stop", "hold"]
    assert result.record_errors  # the samples that could not be written are on the record as lost
    in_safe_state(table, clock)


def test_corrupt_imu_frames_are_counted_in_the_journal_and_show_as_sequence_gaps(tmp_path, lab):
    """A noisy serial line: the driver drops frames that fail their CRC; the journal's imu_counters
    say how many, and samples.rec's sequence numbers have exactly that many gaps."""

    st_path, emu = lab
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 0.3 s\n  - sample 1 s as noisy\n  - wait 0.3 s\n",
                           station=st_path)
    obs = At(lambda ex: ex.step_index == 3, lambda ex: emu.apply("corrupt 0.002"))
    result = session.start(str(proc), out=tmp_path / "runs", reports=False, observer=obs)
    emu.apply("corrupt 0")
    assert result.status == "completed", result.reason
    counters = events(result.run_dir, "imu_counters")
    assert counters and counters[-1]["bad_checksum"] > 0 and counters[-1]["dropped"] > 0
    s = samples(result.run_dir)
    gaps = np.diff(s["seq"])
    assert np.all(gaps >= 1)
    assert int((gaps - 1).sum()) == counters[-1]["dropped"]
    w = events(result.run_dir, "window")[0]
    assert w["n"] < 201  # the window is short of the frames the line lost


def test_an_unexpected_error_puts_its_traceback_in_the_fault_event(tmp_path):
    """Issue 9 item 15: a bug (here a driver that does arithmetic on a None) used to become a one-line
    reason with no traceback anywhere. The fault event carries it; the safe state still runs."""
    from tiltlab.drivers.clock import VirtualClock
    from tiltlab.drivers.sim.imu import SimImu
    from tiltlab.drivers.sim.table import SimTurntable

    class BuggyTable(SimTurntable):
        def move_to(self, frame, angle, rate=None):
            if frame == "middle":
                angle = angle + self.calibration_offset()
            super().move_to(frame, angle, rate)

        def calibration_offset(self):
            return None

    proc_path = write_procedure(tmp_path, STEPS)
    proc, station = session.load(str(proc_path), None)
    clock = VirtualClock(0.0)
    table = BuggyTable(station, clock)
    imu = SimImu(station, table, clock)
    result = session.start(str(proc_path), out=tmp_path / "runs", proc=proc, station=station, reports=False,
                           drivers=(table, imu, clock))
    assert result.status == "faulted" and result.source == "runtime"
    assert result.reason == "TypeError: unsupported operand type(s) for +: 'float' and 'NoneType'"
    (fault,) = events(result.run_dir, "fault")
    tb = fault["traceback"]
    assert tb.startswith("Traceback (most recent call last):") and tb.rstrip().endswith(result.reason)
    assert "in move_to" in tb and "angle = angle + self.calibration_offset()" in tb
    assert events(result.run_dir, "safe_state")[0]["ok"] is True


def test_a_station_fault_has_no_traceback(tmp_path):
    proc = write_procedure(tmp_path, STEPS)
    obs = At(lambda ex: ex.step_index == 2 and ex.img.moving, lambda ex: ex.table.inject_fault("encoder error"))
    result, *_ = run(proc, tmp_path / "runs", observer=obs)
    (fault,) = events(result.run_dir, "fault")
    assert fault["source"] == "table" and "traceback" not in fault


class LostStatusLink(SimTurntable):
    """A simulated table whose status reads fail from `lose()` on (commands still go through, as
    on a controller whose status block stops answering), and whose `stop` then takes 3 s to return:
    a driver waiting out its timeouts and retries, on the station's clock."""

    lost = False

    def lose(self):
        self.lost = True

    def status(self):
        if self.lost:
            raise DriverFault("status read: no reply (timeout 0.25 s, 2 retries)")
        return super().status()

    def stop(self):
        super().stop()
        if self.lost:
            self.clock.advance(3.0)


def test_recording_goes_on_through_a_blocking_safe_state_and_a_read_failure_is_its_own_cause(tmp_path):
    """Issue 9 item 6: samples.csv ended at the fault while run_end came 3 s later, the safe_state
    event carried the fault's time, and the failed status read was reported as "the table did not
    come to rest in 60 s", 0.01 s after the fault."""
    from tiltlab.drivers.clock import VirtualClock
    from tiltlab.drivers.sim.imu import SimImu

    proc_path = write_procedure(tmp_path, "  - start imu\n  - wait 2 s\n  - wait 2 s\n")
    proc, station = session.load(str(proc_path), None)
    clock = VirtualClock(0.0)
    table = LostStatusLink(station, clock)
    imu = SimImu(station, table, clock)
    obs = At(lambda ex: ex.step_index == 3, lambda ex: ex.table.lose())
    result = session.start(str(proc_path), out=tmp_path / "runs", proc=proc, station=station, reports=False,
                           drivers=(table, imu, clock), observer=obs)
    assert result.status == "faulted" and result.source == "table"
    assert result.reason == "table: status read: no reply (timeout 0.25 s, 2 retries)"
    (fault,) = events(result.run_dir, "fault")
    (safe,) = events(result.run_dir, "safe_state")
    end = events(result.run_dir, "run_end")[-1]
    assert safe["ok"] is False
    assert safe["errors"][0] == ("stop: the table's status could not be read "
                                 "(table: status read: no reply (timeout 0.25 s, 2 retries))")
    assert not any("did not come to rest" in e for e in safe["errors"])
    assert safe["t"] >= fault["t"] + 3.0  # its own time: after the 3 s the stop command took
    assert end["t"] >= safe["t"]
    s = samples(result.run_dir)
    assert np.array_equal(s["seq"], np.arange(len(s["seq"])))  # nothing lost, nothing twice
    assert len(s["seq"]) == imu.samples_produced == end["samples"]
    assert s["t"][-1] >= fault["t"] + 3.0 - 0.005  # recorded through the blocking stop, to the end


class DroppingLink(SimTurntable):
    """The simulated table behind a link that drops: from drop(seconds) on, for that long, every
    request raises LinkLost, as a hardware driver does after its own retries; reopen() is counted.
    The table itself carries on with what it was told, as a controller does."""

    down_until = -math.inf

    def drop(self, seconds):
        self.down_until = self.clock.now() + seconds
        self.reopened = []

    def _link(self):
        if self.clock.now() < self.down_until:
            raise LinkLost("sim table: no reply (link down)")

    def status(self):
        self._link()
        return super().status()

    def stop(self):
        self._link()
        super().stop()

    def hold(self):
        self._link()
        super().hold()

    def reopen(self):
        self.reopened.append(self.clock.now())


def _dropping_link_run(tmp_path, seconds, station_path=None):
    from tiltlab.drivers.clock import VirtualClock
    from tiltlab.drivers.sim.imu import SimImu
    from tiltlab.engine.app.session import load as _load
    from tiltlab.engine.app.session import start as start_run

    kw = {"station": station_path} if station_path else {}
    proc_path = write_procedure(tmp_path, "  - start imu\n  - move middle to 90 deg at 10 deg/s\n  - wait 1 s\n", **kw)
    proc, station = _load(str(proc_path), None)
    clock = VirtualClock(0.0)
    table = DroppingLink(station, clock)
    imu = SimImu(station, table, clock)
    obs = At(lambda ex: ex.img.middle > math.radians(5), lambda ex: ex.table.drop(seconds))
    result = start_run(str(proc_path), out=tmp_path / "runs", proc=proc, station=station, reports=False,
                       drivers=(table, imu, clock), observer=obs)
    return result, table, imu


def test_a_stop_that_cannot_reach_the_table_is_tried_again_on_a_reopened_link(tmp_path):
    """Issue 23, item 11, in virtual time: the link is down for 1.2 s from mid-move. The stop is
    tried every 0.5 s, the link reopened before each retry, each try journalled, the IMU recorded
    throughout; the stop that goes through halts the table far short of 90 deg."""
    result, table, imu = _dropping_link_run(tmp_path, 1.2)
    assert result.status == "faulted" and result.reason == "table: sim table: no reply (link down)"
    (safe,) = events(result.run_dir, "safe_state")
    assert safe["ok"] is True, safe
    tries = events(result.run_dir, "safe_state_try")
    assert [(e["action"], e["try"], e["ok"]) for e in tries] == [("stop", 1, False), ("stop", 2, False),
                                                                ("stop", 3, False), ("stop", 4, True)]
    assert all(e["error"] == "sim table: no reply (link down)" for e in tries[:-1])
    # one reopen between each two tries, and the tries SAFE_RETRY_EVERY_S apart
    assert len(table.reopened) == 3
    np.testing.assert_allclose(np.diff([e["t"] for e in tries]), runtime.SAFE_RETRY_EVERY_S, atol=0.011)
    assert all(a["t"] - 1e-6 <= r <= b["t"] + 1e-6 for a, r, b in zip(tries, table.reopened, tries[1:]))
    assert not table.status().moving and math.degrees(table.status().positions["middle"]) < 30
    s = samples(result.run_dir)
    assert np.array_equal(s["seq"], np.arange(len(s["seq"]))) and len(s["seq"]) == imu.samples_produced
    assert s["t"][-1] >= safe["t"] - 0.01  # recorded through the tries


def test_a_link_that_stays_down_is_given_up_after_safe_state_retry(tmp_path):
    station = station_variant(tmp_path, "retry", {"safe_state: [stop, hold]\n":
                                                  "safe_state: [stop, hold]\nsafe_state_retry: 3 s\n"})
    result, table, imu = _dropping_link_run(tmp_path, math.inf, station_path=station)
    (fault,) = events(result.run_dir, "fault")
    (safe,) = events(result.run_dir, "safe_state")
    tries = events(result.run_dir, "safe_state_try")
    stop = [e for e in tries if e["action"] == "stop"]
    assert [e["try"] for e in stop] == list(range(1, 8)) and not any(e["ok"] for e in tries)  # 0, 0.5 … 3 s
    assert [e["action"] for e in tries[7:]] == ["hold"]  # after the bound: one try
    assert safe["ok"] is False and safe["errors"][:2] == [
        "stop: not carried out: the table's link did not come back within 3 s (7 tries, the link reopened "
        "before each retry): sim table: no reply (link down)",
        "hold: not carried out: the table's link did not come back within 3 s (1 try, the link reopened "
        "before each retry): sim table: no reply (link down)"]
    assert 3.0 <= safe["t"] - fault["t"] < 3.1
    s = samples(result.run_dir)
    assert np.array_equal(s["seq"], np.arange(len(s["seq"]))) and len(s["seq"]) == imu.samples_produced
    assert s["t"][-1] >= safe["t"] - 0.01


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_recording_goes_on_while_a_muted_modbus_table_blocks_the_safe_state(tmp_path, lab):
    """The same on real links, in real time: the Modbus controller stops answering (`mute table`);
    the status read times out and faults the run, and each safe-state command then blocks for the
    driver's timeouts. The IMU's TCP stream is read after each of them: samples.csv goes on to the
    end of the run instead of stopping at the fault."""

    st_path, emu = lab
    # each command is tried again for 1 s (not the default 10 s: the table never answers again)
    st_path.write_text(st_path.read_text().replace("safe_state: [stop, hold]\n",
                                                   "safe_state: [stop, hold]\nsafe_state_retry: 1 s\n"))
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 1 s\n  - wait 10 s\n", station=st_path)
    obs = At(lambda ex: ex.step_index == 3, lambda ex: emu.apply("mute table"))
    result = session.start(str(proc), out=tmp_path / "runs", reports=False, observer=obs)
    assert result.status == "faulted" and result.source == "table", result.reason
    (fault,) = events(result.run_dir, "fault")
    (safe,) = events(result.run_dir, "safe_state")
    end = events(result.run_dir, "run_end")[-1]
    assert safe["ok"] is False and safe["t"] - fault["t"] >= 0.5  # the timeouts took real time
    assert not any("did not come to rest" in e for e in safe["errors"]), safe["errors"]
    s = samples(result.run_dir)
    assert s["t"][-1] >= safe["t"] - 0.3, (s["t"][-1], fault["t"], safe["t"])
    assert end["samples"] == len(s["seq"])
