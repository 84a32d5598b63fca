"""The serial IMU driver reading the emulated IMU over a pty and over TCP, clean and with faults."""

import time
from pathlib import Path

import numpy as np
import pytest

from tiltlab.drivers.clock import RealClock
from tiltlab.drivers.emulators import EmulatedStation, ImuStreamer
from tiltlab.drivers.protocols import DriverFault, Imu
from tiltlab.drivers.serial_imu import SerialImu, SerialImuConfig
from tiltlab.engine.diagnostics import DiagnosticError
from tiltlab.engine.station import load_station, parse_station

ROOT = Path(__file__).resolve().parent.parent
LAB = ROOT / "procedures" / "stations" / "lab-modbus.yaml"


def rig(fmt, pty=True, corrupt=0.0):
    station = load_station(LAB)
    emu = EmulatedStation(station, seed=3)
    streamer = ImuStreamer(emu, fmt=fmt, pty=pty, port=0)
    streamer.record = []
    streamer.start()
    if corrupt:
        emu.apply(f"corrupt {corrupt}")
    clock = RealClock()
    imu = SerialImu(station, clock, SerialImuConfig(streamer.url, 921600, fmt, 0.3, 0.1))
    return emu, streamer, imu


def collect(imu, seconds):
    seq, t, accel = [], [], []
    counters = {}
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        b = imu.read()
        seq.append(b.seq), t.append(b.t), accel.append(b.accel)
        counters = b.counters
        time.sleep(0.01)
    return np.concatenate(seq), np.concatenate(t), np.concatenate(accel), counters


def sent(streamer):
    seq = np.concatenate([s for s, _ in streamer.record])
    accel = np.concatenate([a for _, a in streamer.record])
    return dict(zip(seq.tolist(), accel))


@pytest.mark.parametrize("fmt,pty", [("binary", True), ("ascii", True), ("ascii", False)])
def test_every_sample_arrives_in_order_with_its_values(fmt, pty):
    emu, streamer, imu = rig(fmt, pty)
    try:
        assert isinstance(imu, Imu)
        imu.start()
        seq, t, accel, counters = collect(imu, 0.7)
        assert imu.alive()
    finally:
        imu.close()
        streamer.stop()
    assert len(seq) > 100  # 200 Hz
    assert np.all(np.diff(seq) == 1), "a gap in a clean stream"
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(np.diff(t), 1 / 200, atol=2e-3)
    ref = sent(streamer)
    want = np.array([ref[s] for s in seq.tolist()])
    np.testing.assert_allclose(accel, want, atol=1e-7 if fmt == "binary" else 1e-9)
    assert counters["dropped"] == counters["bad_checksum"] == counters["skipped_bytes"] == 0
    assert abs(np.mean(accel[:, 2]) - (-1.0)) < 1e-3  # level, gravity-vector output


def test_one_percent_corruption_never_reaches_the_data_and_is_counted():
    emu, streamer, imu = rig("binary", corrupt=0.01)
    try:
        imu.start()
        seq, _, accel, counters = collect(imu, 1.0)
    finally:
        imu.close()
        streamer.stop()
    ref = sent(streamer)
    want = np.array([ref[s] for s in seq.tolist()], dtype=np.float32)
    assert np.array_equal(accel.astype(np.float32), want), "a corrupted frame reached the data"
    assert counters["bad_checksum"] > 10 and counters["skipped_bytes"] > 400
    # Every gap in the received sequence is counted as dropped, and nothing else is.
    assert counters["dropped"] == int(seq[-1] - seq[0] + 1 - len(seq))
    assert 0.55 < len(seq) / (seq[-1] - seq[0] + 1) < 0.8  # 40-byte frames: 0.99**40 = 0.67 survive


def test_a_stalled_imu_is_not_alive_and_comes_back():
    emu, streamer, imu = rig("binary")
    try:
        imu.start()
        collect(imu, 0.3)
        assert imu.alive()
        emu.apply("stall on")
        _, _, _, _ = collect(imu, 0.5)
        assert not imu.alive()
        emu.apply("stall off")
        seq, t, _, counters = collect(imu, 0.4)
        assert imu.alive() and len(seq) > 40
        assert counters["dropped"] == 0  # the device kept its sequence gapless across the stall
        assert abs(t[-1] - (imu.clock.now())) < 0.1  # time stamps resynchronised after the pause
    finally:
        imu.close()
        streamer.stop()


def test_a_dropped_tcp_link_is_reopened():
    emu, streamer, imu = rig("ascii", pty=False)
    try:
        imu.start()
        collect(imu, 0.3)
        emu.apply("drop imu 0.2")
        seq, _, _, counters = collect(imu, 1.5)
    finally:
        imu.close()
        streamer.stop()
    assert counters["lost_link"] >= 1 and counters["reconnects"] >= 1
    assert imu.alive() or len(seq) > 0


def test_a_missing_port_is_a_driver_fault():
    station = load_station(LAB)
    imu = SerialImu(station, RealClock(), SerialImuConfig("/dev/nonexistent-imu", 921600, "binary", 0.5, 0.5))
    with pytest.raises(DriverFault, match="/dev/nonexistent-imu"):
        imu.start()


def test_settings_are_checked_where_they_are_written(monkeypatch):
    text = LAB.read_text().replace("format: binary", "format: nmea")
    with pytest.raises(DiagnosticError) as e:
        SerialImuConfig.from_settings(parse_station(text, "bad.yaml").imu)
    assert "'nmea' is not one of ascii, binary" in e.value.diagnostics[0].message
    monkeypatch.setenv("TILTLAB_IMU_PORT", "/dev/pts/99")
    assert SerialImuConfig.from_settings(load_station(LAB).imu).port == "/dev/pts/99"
