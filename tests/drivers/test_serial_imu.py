"""The serial IMU driver reading the emulated IMU over a pty and over TCP, clean and with faults."""

import time
from pathlib import Path

import numpy as np
import pytest

from tiltlab.drivers.clock import RealClock
from tiltlab.drivers.emulators import EmulatedStation, ImuStreamer
from tiltlab.drivers.imu_stamps import SLEW
from tiltlab.drivers.serial_imu import SerialImu, SerialImuConfig
from tiltlab.engine.core.devices import DriverFault, Imu
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import load_station, parse_station

ROOT = Path(__file__).resolve().parents[1].parent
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


def collect(imu, seconds=0.0, samples=0, until=None, timeout=10.0):
    """Read every 10 ms, as the scan loop does, for at least `seconds` and until `samples` have
    arrived (and `until(counters)` holds); stop right after a read that returned samples, so that
    imu.alive() is asked while the line is fresh. A deadline, not a duration, bounds the wait: on a
    loaded machine frames come late, never fewer. Returns seq, t, accel, counters, and the clock
    time of the read that returned the last sample."""
    seq, t, accel = [np.empty(0, np.int64)], [np.empty(0)], [np.empty((0, 3))]
    counters, got, t_read = {}, 0, None
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        b = imu.read()
        counters = b.counters
        if len(b):
            seq.append(b.seq), t.append(b.t), accel.append(b.accel)
            got += len(b)
            t_read = imu.clock.now()
            if time.monotonic() - t0 >= seconds and got >= samples and (until is None or until(counters)):
                break
        time.sleep(0.01)
    else:
        pytest.fail(f"{got} of {samples} samples in {timeout} s, counters {counters}")
    return np.concatenate(seq), np.concatenate(t), np.concatenate(accel), counters, t_read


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
        seq, t, accel, counters, _ = collect(imu, samples=140)  # 0.7 s at 200 Hz
        assert imu.alive()
    finally:
        imu.close()
        streamer.stop()
    assert np.all(np.diff(seq) == 1), "a gap in a clean stream"
    ref = sent(streamer)
    want = np.array([ref[s] for s in seq.tolist()])
    np.testing.assert_allclose(accel, want, atol=1e-7 if fmt == "binary" else 1e-9)
    assert counters["dropped"] == counters["bad_checksum"] == counters["skipped_bytes"] == 0
    assert abs(np.mean(accel[:, 2]) - (-1.0)) < 1e-3  # level, gravity-vector output
    # Time stamps: what the driver promises, whatever the load (imu_stamps.py's docstring). They
    # increase; the offset only slews down, by at most SLEW per sample period, so the spacing lies
    # in [(1 - SLEW) / rate, 1 / rate] (2 us: the ascii t field's 6 decimals); the one exception is
    # a resync, a jump forward, counted. (A host that delays the sender by > RESYNC_AFTER causes one.)
    d = np.diff(t)
    assert np.all(d > 0)
    even = (d >= (1 - SLEW) / 200 - 2e-6) & (d <= 1 / 200 + 2e-6)
    assert np.all(even | (d > 1 / 200)) and np.count_nonzero(~even) <= counters["resyncs"], d[~even]


def test_one_percent_corruption_never_reaches_the_data_and_is_counted():
    emu, streamer, imu = rig("binary", corrupt=0.01)
    try:
        imu.start()
        seq, _, accel, counters, _ = collect(imu, samples=130)  # ~200 frames sent, 2/3 of them intact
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
    emu, streamer, imu = rig("binary")  # stale_after 0.3 s
    clock = imu.clock
    try:
        imu.start()
        collect(imu, samples=40)
        assert imu.alive()
        emu.apply("stall on")
        # Poll until it is declared dead (a deadline, not a fixed wait: frames already on the line
        # still arrive after the stall, later on a loaded machine), and never earlier than
        # stale_after after the last frame read.
        t_frame, t_end = clock.now(), time.monotonic() + 10
        while imu.alive() and time.monotonic() < t_end:
            t_before = clock.now()
            if len(imu.read()):
                t_frame = t_before
            time.sleep(0.01)
        assert not imu.alive(), "still alive 10 s after the stall"
        assert clock.now() - t_frame > 0.3
        stalled_for = clock.now() - t_frame
        emu.apply("stall off")
        seq, t, _, counters, t_read = collect(imu, samples=40)
        assert imu.alive()
        assert counters["dropped"] == 0  # the device kept its sequence gapless across the stall
        # Time stamps resynchronised after the pause: without it they would lag the read by the whole
        # stall (> 0.3 s, binary time being sequence / rate); half of the least stall tells them apart.
        assert counters["resyncs"] >= 1 and abs(t[-1] - t_read) < 0.15 < stalled_for / 2
    finally:
        imu.close()
        streamer.stop()


def test_a_dropped_tcp_link_is_reopened():
    emu, streamer, imu = rig("ascii", pty=False)
    try:
        imu.start()
        collect(imu, samples=20)
        emu.apply("drop imu 0.2")
        # Samples again after the driver noticed the loss and reconnected (the emulator refuses
        # connections for 0.2 s; the driver retries every 0.1 s).
        seq, _, _, counters = collect(imu, samples=20, until=lambda c: c["reconnects"] >= 1)[:4]
        assert imu.alive()
    finally:
        imu.close()
        streamer.stop()
    assert counters["lost_link"] >= 1 and counters["reconnects"] >= 1


def test_a_missing_port_is_a_driver_fault():
    station = load_station(LAB)
    imu = SerialImu(station, RealClock(), SerialImuConfig("/dev/nonexistent-imu", 921600, "binary", 0.5, 0.5))
    with pytest.raises(DriverFault, match="/dev/nonexistent-imu"):
        imu.start()


def test_settings_are_checked_where_they_are_written(monkeypatch):
    text = LAB.read_text().replace("format: binary", "format: nmea")
    with pytest.raises(DiagnosticError) as e:
        SerialImuConfig.from_settings(parse_station(text, "bad.yaml").imu)
    assert "'nmea' is not one of ascii, ascii-gyro, binary" in e.value.diagnostics[0].message
    monkeypatch.setenv("TILTLAB_IMU_PORT", "/dev/pts/99")
    assert SerialImuConfig.from_settings(load_station(LAB).imu).port == "/dev/pts/99"


# -- a line written by the test itself: a pty whose other end the driver opens through pyserial ----

class Line:
    """A pty the test writes frames to; the driver reads its slave path, on a virtual clock."""

    def __init__(self, fmt, stale_after=0.5):
        import os

        from tiltlab.drivers.clock import VirtualClock
        from tiltlab.drivers.emulators import open_pty

        self.os = os
        self.master, self.slave, path = open_pty()
        self.clock = VirtualClock(100.0)
        self.imu = SerialImu(load_station(LAB), self.clock, SerialImuConfig(path, 921600, fmt, stale_after, 0.1))
        self.imu.start()

    def send(self, data: bytes, dt: float = 0.01):
        """Advance the clock by dt (the bytes' arrival time), write them in pieces the pty takes and
        read them; returns (seq, t, counters) of everything read."""
        self.clock.advance(dt)
        got = []
        for i in range(0, len(data), 1024):
            self.os.write(self.master, data[i:i + 1024])
            time.sleep(0.01)
            got.append(self.imu.read())
        time.sleep(0.01)
        got.append(self.imu.read())
        return (np.concatenate([b.seq for b in got]), np.concatenate([b.t for b in got]), got[-1].counters)

    def close(self):
        self.imu.close()
        for fd in (self.master, self.slave):
            self.os.close(fd)


def _xor(body: bytes) -> int:
    x = 0
    for c in body:
        x ^= c
    return x


def ascii_lines(seq, t):
    from tiltlab.drivers.imu_frames import encode_ascii

    n = len(seq)
    return encode_ascii(np.asarray(seq), np.asarray(t, dtype=float), np.zeros((n, 3)), np.full(n, 25.0))


@pytest.mark.parametrize("outlier", [1e6, -1e6, 1e308])
def test_one_outlier_time_field_does_not_poison_later_stamps(outlier):
    """Issue 9, item 11: a valid line whose t is 1e6, -1e6 or 1e308. It keeps its data, is stamped
    from its sequence number and counted; the stamps after it go on 5 ms apart."""
    line = Line("ascii")
    try:
        stamps = []
        for k in range(6):
            seq = np.arange(2 * k, 2 * k + 2)
            data = ascii_lines(seq, seq / 200.0)
            if k == 3:  # the second line's t field, written as a device might (checksum right)
                body = b"IMU,%d,%r,0.0,0.0,-1.0,25.00" % (seq[1], outlier)
                data = ascii_lines(seq[:1], seq[:1] / 200.0) + b"$%s*%02X\r\n" % (body, _xor(body))
            got_seq, got_t, counters = line.send(data)
            assert got_seq.tolist() == seq.tolist()
            stamps += got_t.tolist()
        d = np.diff(stamps)
        np.testing.assert_allclose(d, 1 / 200.0, atol=1e-5)
        assert counters["bad_time"] == 1
    finally:
        line.close()


def test_two_lines_whose_t_lags_a_period_do_not_share_a_stamp():
    """Issue 23, item 12: under load two lines came with t one period behind (2806 and 2807), in
    one read, and 2807 got 2806's stamp. Both are outliers, stamped from their sequence numbers."""
    line = Line("ascii")
    try:
        stamps = []
        for k in range(2790, 2830, 4):
            seq = np.arange(k, k + 4)
            t = seq / 200.0 - np.isin(seq, (2806, 2807)) / 200.0
            got_seq, got_t, counters = line.send(ascii_lines(seq, t), dt=0.02)
            assert got_seq.tolist() == seq.tolist()
            stamps += got_t.tolist()
        np.testing.assert_allclose(np.diff(stamps), 1 / 200.0, atol=2e-6)
        assert counters["bad_time"] == 2
    finally:
        line.close()


def test_a_device_that_paused_with_a_gapless_sequence_keeps_its_own_time():
    """Not an outlier: the device time jumps ahead with the arrivals (a pause), and is taken."""
    line = Line("ascii")
    try:
        _, t1, _ = line.send(ascii_lines([0, 1], [0.0, 0.005]))
        _, t2, counters = line.send(ascii_lines([2, 3], [0.3, 0.305]), dt=0.3)
        assert counters["bad_time"] == 0
        assert t2[0] - t1[-1] == pytest.approx(0.295, abs=1e-6)
    finally:
        line.close()


def test_the_fault_reason_says_what_happened():
    """Issue 9, item 12: not always "stopped sending samples"."""
    from tiltlab.drivers.imu_frames import encode_binary

    line = Line("binary", stale_after=0.3)
    try:
        good = encode_binary(np.arange(4), np.zeros((4, 3)), np.full(4, 25.0))
        assert len(line.send(good)[0]) == 4
        bad = bytearray(encode_binary(np.arange(4, 224), np.zeros((220, 3)), np.full(220, 25.0)))
        for i in range(220):
            bad[i * 40 + 20] ^= 0x01  # every frame's CRC fails
        line.send(bytes(bad), dt=0.4)
        assert not line.imu.alive()
        assert line.imu.stale_reason() == "no valid IMU frame for 0.40 s: 220 consecutive frames failed their checksum"
        line.send(encode_binary([224], np.zeros((1, 3)), [25.0]))
        assert line.imu.alive()
        line.send(b"\x00" * 300, dt=0.4)
        assert "300 bytes arrived but formed no binary frame" in line.imu.stale_reason()
        line.send(encode_binary([225], np.zeros((1, 3)), [25.0]))
        line.clock.advance(0.5)
        assert line.imu.stale_reason() == "the IMU stopped sending samples: no bytes for 0.50 s"
    finally:
        line.close()


def test_a_lost_line_is_the_fault_reason():
    emu, streamer, imu = rig("ascii", pty=False)
    try:
        imu.start()
        collect(imu, samples=20)
        emu.apply("kill table")  # not the IMU: nothing changes
        emu.apply("drop imu 30")
        t_end = time.monotonic() + 10
        while imu.alive() and time.monotonic() < t_end:
            imu.read()
            time.sleep(0.01)
        assert not imu.alive()
        assert f"the IMU line {streamer.url} was lost" in imu.stale_reason()
    finally:
        imu.close()
        streamer.stop()
