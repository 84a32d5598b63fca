"""The Modbus turntable driver against a real pymodbus server (the emulator) on 127.0.0.1."""

import math
import time
from pathlib import Path

import pytest

from tiltlab.drivers.emulators import EmulatedStation, ModbusTableServer
from tiltlab.drivers.modbus_table import ModbusConfig, ModbusTable, RegisterMap, text_to_regs, regs_to_text
from tiltlab.drivers.protocols import DriverFault, Turntable
from tiltlab.engine.diagnostics import DiagnosticError
from tiltlab.engine.station import load_station, parse_station
from runtime_helpers import fast_frames, wait_for

ROOT = Path(__file__).resolve().parent.parent
LAB = ROOT / "procedures" / "stations" / "lab-modbus.yaml"
ARCSEC = math.pi / 180 / 3600


def fast_station_text(word_order="big"):
    return fast_frames(LAB.read_text()).replace("word_order: big", f"word_order: {word_order}")


@pytest.fixture
def rig(request):
    word_order = getattr(request, "param", "big")
    station = parse_station(fast_station_text(word_order), "fast-modbus.yaml")
    emu = EmulatedStation(station, with_imu=False)
    cfg = ModbusConfig.from_settings(station.table)
    server = ModbusTableServer(emu, cfg.registers, port=0).start()
    config = ModbusConfig(cfg.transport, "127.0.0.1", str(server.port), 0, 1, 0.2, 2, cfg.registers)
    table = ModbusTable(station, None, config)
    yield emu, server, table
    table.close()
    server.stop()


def test_the_default_map_has_no_overlaps_and_fits_one_request():
    m = RegisterMap.default()
    assert m.overlap() == ""
    assert m.span() == (0, 56)


@pytest.mark.parametrize("order", ["big", "little"])
def test_float32_word_order(order):
    m = RegisterMap(order, 0, 1, 2, 40, {"enabled": 0, "in_position": 1, "fault": 2, "moving": 3}, RegisterMap.default().frames)
    regs = m.float_to_regs(90.0)  # 0x42B40000
    assert regs == ([0x42B4, 0x0000] if order == "big" else [0x0000, 0x42B4])
    assert m.regs_to_float(regs) == 90.0


def test_fault_text_round_trip():
    assert regs_to_text(text_to_regs("amplifier overtemp")) == "amplifier overtemp"


def test_station_map_errors_point_at_the_key():
    text = LAB.read_text().replace("position: 26", "position: 24")
    with pytest.raises(DiagnosticError) as e:
        ModbusConfig.from_settings(parse_station(text, "bad.yaml").table)
    d = e.value.diagnostics[0]
    assert "middle.command and middle.position share register 24" in d.message
    assert d.file == "bad.yaml" and d.line > 1
    text = LAB.read_text().replace("word_order: big", "word_order: middle")
    with pytest.raises(DiagnosticError) as e:
        ModbusConfig.from_settings(parse_station(text, "bad.yaml").table)
    d = e.value.diagnostics[0]
    assert d.line == next(i for i, l in enumerate(text.splitlines(), 1) if "word_order" in l)


def test_env_overrides_the_port(monkeypatch):
    monkeypatch.setenv("TILTLAB_TABLE_PORT", "15020")
    assert ModbusConfig.from_settings(load_station(LAB).table).port == "15020"


@pytest.mark.parametrize("rig", ["big", "little"], indirect=True)
def test_move_and_step_over_modbus(rig):
    emu, server, table = rig
    assert isinstance(table, Turntable)
    table.connect()
    table.enable()
    table.move_to("middle", math.radians(30))
    assert table.status().moving or not table.status().in_position["middle"]
    assert wait_for(lambda: table.status().in_position["middle"])
    st = table.status()
    assert st.enabled and not st.fault
    assert abs(st.positions["middle"] - math.radians(30)) < 0.6 * ARCSEC  # the sim's 0.5 arcsec window
    # A relative step travels as its own float32, so 2 arcsec at 30 deg lands on 2 arcsec.
    table.move_by("middle", 2 * ARCSEC)
    assert wait_for(lambda: table.status().in_position["middle"])
    assert abs(emu.table.setpoints()["middle"] - math.radians(30) - 2 * ARCSEC) < 1e-6 * ARCSEC
    assert table.requests > 5


def test_fault_bit_and_its_reason(rig):
    emu, server, table = rig
    table.enable()
    emu.apply("fault amplifier overtemp")
    st = table.status()
    assert st.fault and st.fault_reason == "amplifier overtemp"
    table.clear_fault()
    assert not table.status().fault


def test_a_dropped_connection_is_reconnected(rig):
    emu, server, table = rig
    table.status()
    emu.apply("drop table 0")
    time.sleep(0.1)
    assert table.reconnects == 0
    table.status()  # the closed socket is noticed and the driver connects again
    assert table.reconnects == 1


def test_a_killed_server_is_a_driver_fault_naming_the_controller(rig):
    emu, server, table = rig
    table.enable()
    table.move_to("outer", math.radians(90))
    emu.apply("kill table")
    t0 = time.monotonic()
    with pytest.raises(DriverFault, match=rf"modbus table 127.0.0.1:{server.port} stopped answering"):
        for _ in range(5):
            table.status()
    assert time.monotonic() - t0 < 3 * 0.2 + 1.0  # (retries + 1) timeouts at most, plus slack


def test_a_mute_controller_times_out(rig):
    emu, server, table = rig
    table.status()
    emu.apply("mute table")
    t0 = time.monotonic()
    with pytest.raises(DriverFault, match="stopped answering"):
        table.status()
    assert 0.5 <= time.monotonic() - t0 < 2.0  # three 0.2 s timeouts


def test_rtu_over_a_pty_pair():
    station = parse_station(fast_station_text(), "fast-modbus.yaml")
    emu = EmulatedStation(station, with_imu=False)
    server = ModbusTableServer(emu, transport="rtu").start()
    table = ModbusTable(station, None, ModbusConfig("rtu", "", server.client_port, 115200, 1, 0.3, 1, RegisterMap.default()))
    try:
        assert server.client_port.startswith("/dev/")
        table.enable()
        table.move_to("inner", math.radians(5))
        assert wait_for(lambda: table.status().in_position["inner"])
        assert abs(table.status().positions["inner"] - math.radians(5)) < 0.6 * ARCSEC
        emu.apply("kill table")
        with pytest.raises(DriverFault, match=r"\(RTU\) stopped answering"):
            table.status()
    finally:
        table.close()
        server.stop()
