"""`tiltlab emulate`: what it prints, its control channel, and its errors."""

import re
import socket
import subprocess
import sys
import threading
from pathlib import Path

from tiltlab.drivers.emulators import control

ROOT = Path(__file__).resolve().parents[1].parent
TILTLAB = [sys.executable, "-m", "tiltlab.engine.cli.entry"]
LAB = ROOT / "procedures" / "stations" / "lab-modbus.yaml"


def start(*args):
    p = subprocess.Popen(TILTLAB + ["emulate", *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=ROOT)
    lines = []

    def read():
        for line in p.stdout:
            lines.append(line.strip())
            if line.strip() == "ready":
                return

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(30)
    return p, lines


def stop(p):
    p.terminate()
    p.wait(10)


def test_one_process_serves_a_table_and_the_imu_and_says_where():
    p, lines = start("table-modbus", "imu", "--pty", "--port", 0, "--station", LAB, "--corrupt", 0.001)
    try:
        assert lines[-1] == "ready", lines
        addr = dict(line.split(" ", 1) for line in lines if not line.startswith("#") and " " in line)
        assert re.fullmatch(r"127\.0\.0\.1:\d+", addr["table-modbus"])
        assert addr["imu"].startswith("/dev/")
        host, port = addr["control"].split(":")
        assert control(host, int(port), "fault brake overheated") == "ok"
        reply = control(host, int(port), "status")
        assert "fault=1" in reply and re.search(r"imu_sent=\d+", reply)
        assert control(host, int(port), "corrupt 2").startswith("error")
        assert control(host, int(port), "jump").startswith("error: unknown command")
        assert any("corrupt 0.001" in line for line in lines)
    finally:
        stop(p)


def test_scpi_on_a_pty_and_modbus_rtu_on_a_pty_pair():
    p, lines = start("table-scpi", "--scpi-pty", "--station", ROOT / "procedures" / "stations" / "lab-scpi.yaml")
    try:
        assert lines[-1] == "ready" and lines[0].startswith("table-scpi /dev/")
    finally:
        stop(p)
    p, lines = start("table-modbus", "--rtu", "--station", LAB)
    try:
        assert lines[-1] == "ready" and lines[0].startswith("table-modbus /dev/")
    finally:
        stop(p)


def test_two_tables_is_a_usage_error():
    r = subprocess.run(TILTLAB + ["emulate", "table-modbus", "table-scpi"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "one table per emulator" in r.stderr


def test_a_bad_station_is_reported_with_its_place(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(LAB.read_text().replace("max_accel: 20 deg/s^2", "max_accel: 20 deg/s", 1))
    r = subprocess.run(TILTLAB + ["emulate", "table-modbus", "--station", str(bad)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1
    assert re.search(rf"{re.escape(str(bad))}:\d+:\d+: error\[E203\]", r.stderr)
    assert "Traceback" not in r.stderr


def test_a_busy_port_is_a_clear_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        r = subprocess.run(TILTLAB + ["emulate", "table-scpi", "--port", str(port), "--station", str(LAB)],
                           capture_output=True, text=True, cwd=ROOT, timeout=30)
    assert r.returncode == 1 and "cannot serve" in r.stderr and "Traceback" not in r.stderr


def test_sigterm_ends_it_within_a_second_with_clients_connected_and_a_request_parked():
    """The worst case measured: a Modbus driver polling mid-move, a serial IMU reading the pty, and a
    request the muted table never answers when SIGTERM comes; it must still exit at once (CI and
    test teardowns send SIGTERM and wait)."""
    import math
    import signal
    import time

    from tiltlab.drivers.clock import RealClock
    from tiltlab.drivers.modbus_table import ModbusConfig, ModbusTable
    from tiltlab.drivers.serial_imu import SerialImu, SerialImuConfig
    from tiltlab.engine.model.station import load_station

    p, lines = start("table-modbus", "imu", "--pty", "--port", 0, "--station", LAB)
    done = threading.Event()
    try:
        addr = dict(line.split(" ", 1) for line in lines if not line.startswith("#") and " " in line)
        station = load_station(LAB)
        host, port = addr["table-modbus"].split(":")
        table = ModbusTable(station, None, ModbusConfig("tcp", host, port, 0, 1, 0.25, 5,
                                                        ModbusConfig.from_settings(station.table).registers))
        imu = SerialImu(station, RealClock(), SerialImuConfig(addr["imu"], 921600, "binary", 0.5, 0.5))
        table.enable()
        imu.start()
        table.move_to("middle", math.radians(45))

        def poll():
            while not done.is_set():
                try:
                    table.status()
                    imu.read()
                except Exception:  # noqa: BLE001 - the emulator goes away under it
                    pass
                time.sleep(0.01)

        threading.Thread(target=poll, daemon=True).start()
        time.sleep(0.3)
        assert len(imu.read()) or imu.alive()  # the clients really are talking to it
        ctl_host, ctl_port = addr["control"].split(":")
        assert control(ctl_host, int(ctl_port), "mute table 30") == "ok"
        time.sleep(0.1)  # the poller's next request is now parked
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        code = p.wait(10)
        took = time.monotonic() - t0
    finally:
        done.set()
        if p.poll() is None:
            p.kill()
            p.wait()
    stderr = p.stderr.read()
    assert code == 0 and took < 1.0, (code, took, stderr)
    assert "Traceback" not in stderr and "Task was destroyed" not in stderr, stderr
