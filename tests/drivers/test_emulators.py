"""The emulators share one simulated turntable: what the table is commanded to over Modbus, the IMU
streaming on a pty sees. And the fault commands do what they say."""

import math
import time
from pathlib import Path

import numpy as np

from tiltlab.drivers.clock import RealClock
from tiltlab.drivers.emulators import (
    ControlServer,
    EmulatedStation,
    ImuStreamer,
    ModbusTableServer,
    control,
)
from tiltlab.drivers.modbus_table import ModbusConfig, ModbusTable
from tiltlab.drivers.serial_imu import SerialImu, SerialImuConfig
from tiltlab.engine.model.gimbal import reading
from tiltlab.engine.model.station import parse_station

ROOT = Path(__file__).resolve().parents[1].parent
LAB = ROOT / "procedures" / "stations" / "lab-modbus.yaml"


def test_the_imu_sees_the_pose_the_modbus_table_was_commanded_to():
    text = LAB.read_text().replace("max_rate: 20 deg/s, max_accel: 20 deg/s^2", "max_rate: 180 deg/s, max_accel: 720 deg/s^2")
    station = parse_station(text, "fast-modbus.yaml")
    emu = EmulatedStation(station, seed=1)
    server = ModbusTableServer(emu, port=0).start()
    streamer = ImuStreamer(emu, fmt="binary", pty=True).start()
    cfg = ModbusConfig.from_settings(station.table)
    table = ModbusTable(station, None, ModbusConfig("tcp", "127.0.0.1", str(server.port), 0, 1, 0.25, 2, cfg.registers))
    clock = RealClock()
    imu = SerialImu(station, clock, SerialImuConfig(streamer.url, 921600, "binary", 0.5, 0.5))
    try:
        table.enable()
        imu.start()
        table.move_to("middle", math.radians(90))
        table.move_to("inner", math.radians(30))
        t_end = time.monotonic() + 20  # a deadline for a ~1 s move, however loaded the machine
        while not all(table.status().in_position.values()) and time.monotonic() < t_end:
            imu.read()
            time.sleep(0.01)
        assert all(table.status().in_position.values())
        t_in_position = clock.now()
        # Keep only what was stamped after the table was seen in position (stamps are on the same
        # clock), whatever was still on the line then; 100 samples (0.5 s at 200 Hz).
        chunks, n = [], 0
        while n < 100 and time.monotonic() < t_end:
            b = imu.read()
            chunks.append(b.accel[b.t > t_in_position])
            n += len(chunks[-1])
            time.sleep(0.01)
        accel = np.concatenate(chunks)
        assert len(accel) >= 100
    finally:
        imu.close()
        table.close()
        streamer.stop()
        server.stop()
    pose = np.array([0.0, math.radians(90), math.radians(30)])
    want = reading(station.geometry, pose)
    # Bias (<= 48 ug), scale factor (<= 120 ppm) and 10 ug resolution of the lab IMU, plus noise.
    np.testing.assert_allclose(accel.mean(axis=0), want, atol=3e-4)
    assert abs(want[1]) > 0.8  # the pose really changed what the IMU reads (level it reads (0, 0, -1))


def test_fault_commands_and_the_control_channel():
    station = parse_station(LAB.read_text(), "lab-modbus.yaml")
    emu = EmulatedStation(station, with_imu=True)
    ctl = ControlServer(emu).start()
    try:
        assert control(ctl.host, ctl.port, "fault lost encoder") == "ok"
        assert emu.table.status().fault and emu.table.status().fault_reason == "lost encoder"
        assert control(ctl.host, ctl.port, "clear") == "ok" and not emu.table.status().fault
        assert control(ctl.host, ctl.port, "corrupt 0.5") == "ok" and emu.faults.corrupt_rate == 0.5
        data = bytes(1000)
        assert 300 < sum(b != 0 for b in emu.corrupt(data)) < 700
        assert control(ctl.host, ctl.port, "stall on") == "ok"
        time.sleep(0.6)  # the sim IMU is dead after 0.5 s of silence; sleep never returns early
        assert not emu.imu.alive()
        assert control(ctl.host, ctl.port, "drop table 2") == "ok"
        assert emu.faults.table_dropped_until > emu.now() + 1
        assert control(ctl.host, ctl.port, "mute imu").startswith("error")
        assert control(ctl.host, ctl.port, "scpi-error -222 Data out of range") == "ok"
        assert emu.faults.scpi_error == (-222, "Data out of range")
        assert len(emu.faults.log) == 6  # every accepted command is logged with its time
    finally:
        ctl.stop()
