"""End to end over real links: `tiltlab emulate` in one process, `tiltlab run --realtime` in another.

The stations are the shipped lab-modbus / lab-scpi files with faster frames (180 deg/s, settling with
tau 0.05 s) so that each run takes seconds; the simulated twin is the same file with the sim drivers,
so both runs have the same physics. Each fault test checks that the run ends in the safe state with the reason recorded
and that every sample the driver received is in samples.rec (gaps only where frames were dropped).
"""

import json
import os
import re
import threading
import time

import numpy as np
import pytest
from emulator_runs import (
    FAULT_PROCEDURE,
    RATE_PROCEDURE,
    SHORT_8STEP,
    Emulator,
    env_for,
    fast_station,
    folder,
    run,
    sim_twin,
)


def journal(run_dir):
    return [json.loads(line) for line in (run_dir / "journal.jsonl").read_text().splitlines() if line.strip()]


def samples(run_dir):
    from tiltlab.reports.analysis.samples import read

    r = read(run_dir / "samples.rec")
    return r["seq"], np.column_stack([r["ax_g"], r["ay_g"], r["az_g"]])


def last_counters(events):
    c = [e for e in events if e.get("event") == "imu_counters"]
    return c[-1] if c else {"bad_checksum": 0, "dropped": 0, "skipped_bytes": 0}


def assert_no_sample_lost(run_dir):
    seq, _ = samples(run_dir)
    assert len(seq) > 20  # at 200 Hz, at least 0.1 s of data (a fault run may end early)
    assert np.all(np.diff(seq) > 0), "samples out of order or repeated"
    dropped = last_counters(journal(run_dir))["dropped"]
    assert int(seq[-1] - seq[0] + 1 - len(seq)) == dropped, "a received sample is missing from samples.rec"


def assert_safe_state(run_dir, status, reason_pattern, safe_ok=True):
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == status, result["reason"]
    assert re.search(reason_pattern, result["reason"]), result["reason"]
    safe = [e for e in journal(run_dir) if e.get("event") == "safe_state"]
    assert len(safe) == 1, "no safe-state record in the journal"
    # A controller that is gone cannot be told to stop: the record says so instead of pretending.
    assert safe[0]["ok"] is safe_ok, safe[0]
    return result


def agree(hw, sim, k=5.0):
    """The hardware run against the sim run: each window's mean (pose, mounting, bias and scale
    factor all enter it, so a wrong sign or frame would show by tens of ug) and each measured
    difference, within k combined sigmas of the noise."""
    assert len(hw["measurements"]) == len(sim["measurements"]) > 0
    for a, b in zip(hw["measurements"], sim["measurements"]):
        assert a["step"] == b["step"] and a["pose_deg"] == b["pose_deg"]
        for axis in ("x", "y", "z"):
            sigma = np.hypot(a["sigma_g"][axis], b["sigma_g"][axis])
            assert abs(a["difference_g"][axis] - b["difference_g"][axis]) < k * sigma + 1e-9, (a["step"], axis)
            assert abs(a["expected_g"][axis] - b["expected_g"][axis]) < 1e-9
            for w in ("before", "after"):
                wa, wb = a["windows"][w], b["windows"][w]
                sigma = np.hypot(wa["sigma_g"][axis], wb["sigma_g"][axis])
                assert abs(wa["mean_g"][axis] - wb["mean_g"][axis]) < k * sigma + 1e-7, (a["step"], w, axis)


@pytest.fixture(scope="module")
def runs_8step(tmp_path_factory):
    """The 8-step variant on the simulator (as fast as it computes) and against both emulator set-ups
    in real time, all at once (independent processes on their own ports), to keep the suite short:
    {"sim": result dict, name: (exit code, run dir, output, emulator addresses)}. The Modbus pair
    runs under SCHED_FIFO (both processes) where the machine allows it."""
    fifo = sched_fifo_args()
    setups = {
        "modbus": ("lab-modbus", ("table-modbus", "imu", "--pty", "--port", 0, *fifo)),
        "scpi": ("lab-scpi", ("table-scpi", "imu", "--port", 0, "--imu-port", 0)),
    }
    sim_tmp = tmp_path_factory.mktemp("sim")
    sim = run(SHORT_8STEP, sim_twin(fast_station(sim_tmp, "lab-modbus")), sim_tmp / "runs", realtime=False,
              background=True)
    started, out = {}, {}
    try:
        for name, (station_name, args) in setups.items():
            tmp = tmp_path_factory.mktemp(name)
            station = fast_station(tmp, station_name)
            started[name] = [Emulator(*args, "--station", station, wait=False), tmp, station, None]
        for name, entry in started.items():
            emu, tmp, station, _ = entry
            emu.ready()
            entry[3] = run(SHORT_8STEP, station, tmp / "runs", env_for(emu), background=True,
                           extra=fifo if name == "modbus" else ())
        for name, (emu, tmp, _, p) in started.items():
            stdout, stderr = p.communicate(timeout=120)
            out[name] = (p.returncode, folder(tmp / "runs"), stdout + stderr, emu.addr)
        stdout, stderr = sim.communicate(timeout=120)
        assert sim.returncode == 0, stdout + stderr
        out["sim"] = json.loads((folder(sim_tmp / "runs") / "result.json").read_text())
    finally:
        for p in [sim] + [entry[3] for entry in started.values()]:
            if p is not None and p.poll() is None:
                p.kill()
        for entry in started.values():
            entry[0].stop()
    return out


def sched_fifo_args() -> list:
    """`--sched-fifo 10` where this machine grants it (probed in a thread: the test process's main
    thread keeps its policy), else nothing."""
    from tiltlab.engine.app.sched_fifo import Fifo, FifoRefused

    ok = []

    def probe():
        try:
            Fifo(10).close()
            ok.append(True)
        except FifoRefused:
            pass
    t = threading.Thread(target=probe)
    t.start()
    t.join(10)
    return ["--sched-fifo", "10"] if ok else []


@pytest.fixture(scope="module")
def sim_result(runs_8step):
    return runs_8step["sim"]


@pytest.fixture(scope="module")
def hardware_runs(runs_8step):
    return runs_8step


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_8step_over_modbus_and_an_imu_on_a_pty_agrees_with_the_simulator(hardware_runs, sim_result):
    code, run_dir, output, addr = hardware_runs["modbus"]
    assert addr["imu"].startswith("/dev/")
    assert code == 0, output
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "completed"
    assert_no_sample_lost(run_dir)
    assert last_counters(journal(run_dir))["dropped"] == 0
    agree(result, sim_result)


def test_a_real_time_run_journals_its_scan_timing_and_policy(hardware_runs):
    """run_end.scan_timing: the scheduler's wake-up lateness apart from the work (engine/core/run/scan_timing.py),
    and the policy both processes ran under."""
    fifo = bool(sched_fifo_args())
    for name in ("modbus", "scpi"):
        code, run_dir, output, addr = hardware_runs[name]
        assert code == 0, output
        (end,) = [e for e in journal(run_dir) if e.get("event") == "run_end"]
        st = end["scan_timing"]
        assert st["policy"] == ("SCHED_FIFO 10" if fifo and name == "modbus" else "SCHED_OTHER"), st
        assert st["wakeups"] > 100, st
        for key in ("wake_late_ms", "work_ms", "period_ms"):
            assert 0 <= st[key]["p50"] <= st[key]["p99"] <= st[key]["max"], st
        if fifo and name == "modbus":
            assert addr["#"].endswith("; SCHED_FIFO 10") and "under SCHED_FIFO 10" in output


def test_8step_over_scpi_on_tcp_agrees_with_the_simulator(hardware_runs, sim_result):
    code, run_dir, output, addr = hardware_runs["scpi"]
    assert addr["table-scpi"].startswith("socket://127.0.0.1:") and addr["imu"].startswith("socket://127.0.0.1:")
    assert code == 0, output
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "completed"
    assert_no_sample_lost(run_dir)
    agree(result, sim_result)


def fault_run(tmp_path, station, emulator_args, inject, when=lambda pose: pose["middle"] > 45,
              procedure=FAULT_PROCEDURE):
    """Start the fault procedure, inject once the table is mid-move, return (exit code, run dir)."""
    proc_file = tmp_path / "hw-fault.yaml"
    proc_file.write_text(procedure.format(station=station))
    emu = Emulator(*emulator_args, "--station", station)
    p = None
    try:
        p = run(proc_file, station, tmp_path / "runs", env_for(emu), background=True)
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and p.poll() is None:
            if when(emu.pose()):
                inject(emu)
                break
            time.sleep(0.05)
        stdout, stderr = p.communicate(timeout=60)
        emu.after = emu.send("status") if emu.proc.poll() is None else ""
    finally:
        if p is not None and p.poll() is None:
            p.kill()
        emu.stop()
    return p.returncode, folder(tmp_path / "runs"), stdout + stderr, emu


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_modbus_server_killed_mid_move(tmp_path):
    """The Modbus emulator's process is killed (SIGKILL) mid-move; the IMU streams on from its own."""
    station = fast_station(tmp_path, "lab-modbus")
    # the safe state's commands are tried for 1 s (not the default 10 s): the server never comes back
    station.write_text(station.read_text().replace("safe_state: [stop, hold]\n",
                                                   "safe_state: [stop, hold]\nsafe_state_retry: 1 s\n"))
    proc_file = tmp_path / "hw-fault.yaml"
    proc_file.write_text(FAULT_PROCEDURE.format(station=station))
    table_emu = Emulator("table-modbus", "--port", 0, "--station", station)
    imu_emu = Emulator("imu", "--pty", "--station", station)
    try:
        env = dict(os.environ, TILTLAB_IMU_PORT=imu_emu.addr["imu"],
                   TILTLAB_TABLE_PORT=table_emu.addr["table-modbus"].rsplit(":", 1)[1])
        p = run(proc_file, station, tmp_path / "runs", env, background=True)
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and p.poll() is None and table_emu.pose().get("middle", 0) <= 45:
            time.sleep(0.05)
        table_emu.proc.kill()
        stdout, stderr = p.communicate(timeout=60)
    finally:
        table_emu.stop()
        imu_emu.stop()
    assert p.returncode != 0, stdout + stderr
    run_dir = folder(tmp_path / "runs")
    assert_safe_state(run_dir, "faulted", r"modbus table 127\.0\.0\.1:\d+ stopped answering", safe_ok=False)
    assert_no_sample_lost(run_dir)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_an_imu_that_stalls(tmp_path):
    station = fast_station(tmp_path, "lab-modbus")
    code, run_dir, output, emu = fault_run(tmp_path, station, ("table-modbus", "imu", "--pty", "--port", 0),
                                           lambda emu: emu.send("stall on"))
    assert code != 0, output
    assert_safe_state(run_dir, "faulted", r"IMU stopped sending")
    assert "moving=0" in emu.after, emu.after  # the safe state stopped the table mid-move
    assert_no_sample_lost(run_dir)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_one_percent_of_the_imu_bytes_corrupted(tmp_path):
    station = fast_station(tmp_path, "lab-modbus")
    record = tmp_path / "sent.npz"
    short = FAULT_PROCEDURE.replace("move middle to 90 deg", "move middle to 30 deg").replace(
        "  - move middle to 0 deg\n  - wait 0.5 s\n", "")
    code, run_dir, output, _ = fault_run(
        tmp_path, station, ("table-modbus", "imu", "--pty", "--port", 0, "--corrupt", 0.01, "--record", record),
        lambda emu: None, when=lambda pose: False, procedure=short)
    assert code == 0, output
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "completed"
    seq, accel = samples(run_dir)
    sent = np.load(record)
    index = {s: i for i, s in enumerate(sent["seq"].tolist())}
    want = sent["accel"][[index[s] for s in seq.tolist()]].astype(np.float32)
    assert np.array_equal(accel.astype(np.float32), want), "a corrupted frame reached the data"
    counters = last_counters(journal(run_dir))
    assert counters["bad_checksum"] > 0 and counters["skipped_bytes"] > 0 and counters["dropped"] > 0
    # The journal carries every counter of the driver (docs/run-folder.md), not three of them.
    assert set(counters) - {"t", "wall", "event"} == set(SERIAL_IMU_COUNTERS), counters
    assert_no_sample_lost(run_dir)


SERIAL_IMU_COUNTERS = ("bad_checksum", "truncated", "malformed", "non_finite", "accel_invalid", "dropped",
                       "duplicates", "skipped_bytes", "restarts", "bad_time", "reconnects", "lost_link", "resyncs")


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_an_imu_line_that_carries_only_garbage_says_so(tmp_path):
    """Issue 9, item 12: the fault reason is what happened, not "stopped sending samples"."""
    station = fast_station(tmp_path, "lab-modbus")
    code, run_dir, output, emu = fault_run(tmp_path, station, ("table-modbus", "imu", "--pty", "--port", 0),
                                           lambda emu: emu.send("corrupt 1"))
    assert code != 0, output
    assert_safe_state(run_dir, "faulted", r"no valid IMU frame for 0\.\d\d s: \d+ bytes arrived but formed no binary frame")
    assert_no_sample_lost(run_dir)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_scpi_error_reply_mid_run(tmp_path):
    station = fast_station(tmp_path, "lab-scpi")
    code, run_dir, output, emu = fault_run(tmp_path, station, ("table-scpi", "imu", "--port", 0, "--imu-port", 0),
                                           lambda emu: emu.send("scpi-error -222 Data out of range"))
    assert code != 0, output
    assert_safe_state(run_dir, "faulted", r"':L:R 2,0\.000000' failed: -222")
    assert "moving=0" in emu.after and "middle=90.0" in emu.after, emu.after  # the refused move never ran
    assert_no_sample_lost(run_dir)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_the_controller_raises_its_fault_bit_mid_move(tmp_path):
    station = fast_station(tmp_path, "lab-modbus")
    code, run_dir, output, emu = fault_run(tmp_path, station, ("table-modbus", "imu", "--pty", "--port", 0),
                                           lambda emu: emu.send("fault amplifier overtemperature"))
    assert code != 0, output
    # The reason travels in the fault_text registers and reaches the run's record.
    assert_safe_state(run_dir, "faulted", r"amplifier overtemperature")
    assert "moving=0" in emu.after, emu.after
    assert_no_sample_lost(run_dir)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_an_interlock_on_imu_dropped_trips_on_a_noisy_line(tmp_path):
    station = fast_station(tmp_path, "lab-modbus")
    proc_file = tmp_path / "hw-dropped.yaml"
    proc_file.write_text(FAULT_PROCEDURE.format(station=station).replace(
        'interlocks: ["not table.fault"]', 'interlocks: ["not table.fault", "imu.dropped < 40"]'))
    emu = Emulator("table-modbus", "imu", "--pty", "--port", 0, "--corrupt", 0.01, "--station", station)
    try:
        code, run_dir, output = run(proc_file, station, tmp_path / "runs", env_for(emu))
    finally:
        emu.stop()
    assert code != 0, output
    # 1 % of the bytes spoils a third of the 40-byte frames: 40 are gone within the first second.
    assert_safe_state(run_dir, "faulted", r"interlock tripped: imu.dropped < 40")
    assert last_counters(journal(run_dir))["dropped"] >= 40
    assert_no_sample_lost(run_dir)


# -- the table link drops while the table moves: the safe state's commands are retried -------------

SLOW_MOVE_PROCEDURE = """\
tiltlab: 1
procedure: hw-link-drop
title: a slow move, for a table link that drops in the middle of it
station: {station}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move middle to 90 deg at 10 deg/s
  - wait 0.5 s
"""

# (emulator arguments, seconds the link stays down): over a pty the link drops silent, and each
# request waits out the driver's timeouts (0.5 s, one retry), so it stays down longer there, past the
# driver's own retries of the first stop command.
LINK_SETUPS = {
    "modbus": ("lab-modbus", ("table-modbus", "imu", "--pty", "--port", 0), 1.5),
    "scpi-tcp": ("lab-scpi", ("table-scpi", "imu", "--port", 0, "--imu-port", 0), 1.5),
    "scpi-pty": ("lab-scpi", ("table-scpi", "imu", "--scpi-pty", "--imu-port", 0), 3.0),
    "acutrol-tcp": ("lab-acutrol", ("table-acutrol", "imu", "--port", 0, "--imu-port", 0), 1.5),
}


LINK_LOST = r"((modbus|scpi) table|acutrol) .* stopped answering"


def tries(run_dir):
    return [e for e in journal(run_dir) if e.get("event") == "safe_state_try"]


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
@pytest.mark.parametrize("setup", list(LINK_SETUPS))
def test_a_table_link_back_in_time_gets_the_safe_states_stop(tmp_path, setup):
    """Issue 23, item 11: the link drops mid-move, so the run faults and its stop cannot be sent;
    the controller would carry on to 90 deg. The stop is tried again, on a reopened link, until it
    goes through: the table stops short of 90 deg, and every try is in the journal."""
    name, args, down = LINK_SETUPS[setup]
    station = fast_station(tmp_path, name)
    code, run_dir, output, emu = fault_run(tmp_path, station, args, lambda emu: emu.send(f"drop table {down}"),
                                           when=lambda pose: pose["middle"] > 5, procedure=SLOW_MOVE_PROCEDURE)
    assert code != 0, output
    assert_safe_state(run_dir, "faulted", LINK_LOST)
    middle = float(re.search(r"middle=(\S+)", emu.after)[1])
    assert "moving=0" in emu.after and middle < 80, emu.after  # stopped where the stop came, not at 90
    stop = [e for e in tries(run_dir) if e["action"] == "stop"]
    assert len(stop) >= 2 and [e["try"] for e in stop] == list(range(1, len(stop) + 1)), stop
    assert all(e["ok"] is False and "stopped answering" in e["error"] for e in stop[:-1]), stop
    assert stop[-1]["ok"] is True, stop
    assert_no_sample_lost(run_dir)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
@pytest.mark.parametrize("setup", ["modbus", "scpi-pty", "acutrol-tcp"])
def test_a_table_link_that_never_comes_back_is_given_up_after_the_bound(tmp_path, setup):
    """The link drops for good: the stop is tried for the station's safe_state_retry (2 s here)
    and given up; the record says so, with every try, and keeps every sample to the end."""
    name, args, _ = LINK_SETUPS[setup]
    station = fast_station(tmp_path, name)
    station.write_text(station.read_text().replace("safe_state: [stop, hold]\n",
                                                   "safe_state: [stop, hold]\nsafe_state_retry: 2 s\n"))
    code, run_dir, output, emu = fault_run(tmp_path, station, args, lambda emu: emu.send("drop table"),
                                           when=lambda pose: pose["middle"] > 5, procedure=SLOW_MOVE_PROCEDURE)
    assert code != 0, output
    assert_safe_state(run_dir, "faulted", LINK_LOST, safe_ok=False)
    events = journal(run_dir)
    (fault,) = [e for e in events if e.get("event") == "fault"]
    (safe,) = [e for e in events if e.get("event") == "safe_state"]
    stop = [e for e in tries(run_dir) if e["action"] == "stop"]
    assert len(stop) >= 2 and not any(e["ok"] for e in stop), stop
    assert re.fullmatch(r"stop: not carried out: the table's link did not come back within 2 s "
                        rf"\({len(stop)} tries, the link reopened before each retry\): .*stopped answering.*",
                        safe["errors"][0]), safe["errors"]
    # given up after the bound: no sooner, and not much later (one more try's driver timeouts, hold's)
    assert 2.0 <= safe["t"] - fault["t"] < 12.0, (fault["t"], safe["t"])
    assert "moving=1" in emu.after or "middle=90.0" in emu.after, emu.after  # nothing stopped it
    assert_no_sample_lost(run_dir)
    from tiltlab.reports.analysis.samples import read

    assert read(run_dir / "samples.rec")["t_s"][-1] >= safe["t"] - 0.2  # recorded through the tries


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
@pytest.mark.parametrize("setup", ["sim", "modbus", "scpi"])
def test_rate_segments_run_end_to_end(tmp_path, setup):
    """A timed and an open rate segment among moves and a 2-arcsec measure, on the sim drivers and over
    Modbus TCP and SCPI: each segment's brake leaves the frame where the ramps and the rate put it."""
    name = "lab-scpi" if setup == "scpi" else "lab-modbus"
    station = fast_station(tmp_path, name)
    if setup == "sim":
        station = sim_twin(station)
    proc = tmp_path / "rate.yaml"
    proc.write_text(RATE_PROCEDURE.format(station=station))
    emu = None
    if setup != "sim":
        emu = Emulator(f"table-{setup}", "imu", "--port", 0, "--imu-port", 0, "--station", station)
    try:
        code, run_dir, output = run(proc, station, tmp_path / "runs", env_for(emu) if emu else None,
                                    realtime=setup != "sim")
    finally:
        if emu is not None:
            emu.stop()
    assert code == 0, output
    result = json.loads((run_dir / "result.json").read_text())
    assert result["status"] == "completed", result["reason"]
    ev = journal(run_dir)
    sent = [e["command"] for e in ev if e.get("event") == "command" and e["command"] in ("rotate", "brake")]
    assert sent == ["rotate", "brake", "rotate", "brake"]
    ends = {e["step"]: e["pose_deg"] for e in ev if e.get("event") == "step_end"}
    assert abs(ends[6]["outer"] - (10 + 30 * (1 + 30 / 720))) < 0.5, ends[6]  # 1 s at 30 deg/s and the ramps
    assert ends[10]["inner"] < 5 - 20 * 0.5  # turned back past the start during its 0.5 s sample
    assert all(abs(v) < 1e-3 for v in ends[12].values()), ends[12]
