"""The Modbus turntable driver against a real pymodbus server (the emulator) on 127.0.0.1."""

import math
import time
from pathlib import Path

import pytest
from runtime_helpers import fast_frames, wait_for

from tiltlab.drivers.emulators import EmulatedStation, ModbusTableServer
from tiltlab.drivers.modbus_table import (
    ModbusConfig,
    ModbusTable,
    RegisterMap,
    regs_to_text,
    text_to_regs,
)
from tiltlab.engine.core.devices import DriverFault, LinkLost, Turntable
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import load_station, parse_station

ROOT = Path(__file__).resolve().parents[1].parent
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
    # A step from a known setpoint travels as the absolute target (safe to send twice): float32
    # quantises it to half its 1.9e-6 deg quantum at 30 deg (0.0034 arcsec).
    table.move_by("middle", 2 * ARCSEC)
    assert wait_for(lambda: table.status().in_position["middle"])
    assert abs(emu.table.setpoints()["middle"] - math.radians(30) - 2 * ARCSEC) < 0.0035 * ARCSEC
    assert table.requests > 5


def test_a_step_from_an_unknown_setpoint_travels_as_the_controllers_increment(rig):
    """Before any move to (or after a stop) the driver does not know the setpoint: the step is
    command 2 with the increment as its own float32, so 2 arcsec lands on 2 arcsec to 1e-6 arcsec."""
    emu, server, table = rig
    table.enable()
    emu.table.move_to("middle", math.radians(30))  # moved by someone else: the driver did not see it
    assert wait_for(lambda: table.status().in_position["middle"])
    table.move_by("middle", 2 * ARCSEC)
    assert wait_for(lambda: table.status().in_position["middle"])
    assert abs(emu.table.setpoints()["middle"] - math.radians(30) - 2 * ARCSEC) < 1e-6 * ARCSEC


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


def test_reopen_closes_the_connection_and_the_next_request_opens_a_new_one(rig):
    """The safe state retries a command on a reopened link (docs/runtime.md): reopen() leaves no
    connection to reuse, however alive the old one looked."""
    emu, server, table = rig
    table.status()
    table.reopen()
    assert table.reconnects == 0
    table.status()
    assert table.reconnects == 1


def test_a_controller_out_of_reach_is_a_lost_link(rig):
    emu, server, table = rig
    table.status()
    emu.apply("drop table 30")
    with pytest.raises(LinkLost, match="stopped answering"):
        table.stop()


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


# -- a late reply never moves the table twice (issue 9, item 1) --------------------------------

def _rig_with(station, transport="tcp", timeout=0.2, retries=2):
    emu = EmulatedStation(station, with_imu=False)
    cfg = ModbusConfig.from_settings(station.table)
    server = ModbusTableServer(emu, cfg.registers, port=0, transport=transport).start()
    if transport == "tcp":
        config = ModbusConfig("tcp", "127.0.0.1", str(server.port), 0, 1, timeout, retries, cfg.registers)
    else:
        config = ModbusConfig("rtu", "", server.client_port, 115200, 1, timeout, retries, cfg.registers)
    return emu, server, ModbusTable(station, None, config)


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
@pytest.mark.parametrize("transport", ["tcp", "rtu"])
@pytest.mark.parametrize("late", ["delay table 0.35", "mute table 0.35"])
def test_three_steps_with_late_replies_move_exactly_three_steps(transport, late):
    """The issue's case: 3 x 10 arcsec, each reply 0.35 s late with a 0.2 s timeout. "delay": the
    controller carries the step out at once and answers late; "mute": it carries it out late. Either
    way the table moves 30 arcsec, never 40 or 60."""
    station = parse_station(fast_station_text(), "fast-modbus.yaml")
    emu, server, table = _rig_with(station, transport)
    try:
        table.enable()
        table.move_to("middle", math.radians(30))
        assert wait_for(lambda: table.status().in_position["middle"])
        for _ in range(3):
            emu.apply(late)
            table.move_by("middle", 10 * ARCSEC)
            time.sleep(0.5)  # a muted controller carries the parked requests out when it answers again
        assert wait_for(lambda: table.status().in_position["middle"])
        moved = (emu.table.setpoints()["middle"] - math.radians(30)) / ARCSEC
        # Steps from a known setpoint travel as absolute float32 targets: within half the quantum
        # at 30 deg (0.0069 arcsec).
        assert abs(moved - 30) < 0.0035, moved
        assert table.reconnects >= 3  # each late reply was retried on a new connection
    finally:
        table.close()
        server.stop()


def test_a_step_whose_outcome_is_unknown_is_never_re_sent(rig):
    """Without a known setpoint (no move to since connecting), a relative step that got no reply is
    not re-sent: the driver faults, and the table has moved once at most."""
    emu, server, table = rig
    table.enable()
    emu.apply("delay table 0.35")
    with pytest.raises(DriverFault, match=r"step middle by 10.0000 arcsec.*not re-sent"):
        table.move_by("middle", 10 * ARCSEC)
    time.sleep(0.4)
    assert abs(emu.table.setpoints()["middle"] / ARCSEC - 10) < 1e-4


def test_after_a_stop_the_setpoint_is_unknown_again(rig):
    emu, server, table = rig
    table.enable()
    table.move_to("middle", math.radians(10))
    table.stop()  # the controller holds wherever it came to rest: the driver no longer knows the setpoint
    assert wait_for(lambda: not table.status().moving)
    emu.apply("delay table 0.35")
    with pytest.raises(DriverFault, match="not re-sent"):
        table.move_by("middle", 10 * ARCSEC)


# -- fault bits of every frame (item 3) and reading only mapped registers (item 4) --------------

class StaticController:
    """A real pymodbus server holding a fixed register image, with only the given blocks defined:
    a read that touches any other register is answered with exception 2 (illegal data address)."""

    def __init__(self, blocks: dict[int, list[int]]):
        import asyncio
        import threading

        from pymodbus.server import ModbusTcpServer
        from pymodbus.simulator import DataType, SimData, SimDevice

        self.reads: list[tuple[int, int]] = []

        async def action(fc, start, address, count, registers, values):
            self.reads.append((address, count))
            return None

        merged: list[list] = []  # adjacent blocks as one SimData (pymodbus refuses touching ones)
        for a, v in sorted(blocks.items()):
            if merged and merged[-1][0] + len(merged[-1][1]) == a:
                merged[-1][1] = merged[-1][1] + list(v)
            else:
                merged.append([a, list(v)])
        data = [SimData(a, values=v, datatype=DataType.REGISTERS) for a, v in merged]  # values: one register each
        device = SimDevice(1, simdata=data, action=action)
        self._loop = asyncio.new_event_loop()
        ready = threading.Event()

        async def main():
            self.server = ModbusTcpServer(device, address=("127.0.0.1", 0))
            await self.server.serve_forever(background=True)
            self.port = self.server.transport.sockets[0].getsockname()[1]
            ready.set()
            await self.server.serving

        self._thread = threading.Thread(target=self._loop.run_until_complete, args=(main(),), daemon=True)
        self._thread.start()
        assert ready.wait(10)

    def stop(self):
        import asyncio

        asyncio.run_coroutine_threadsafe(self.server.shutdown(), self._loop).result(5)
        self._thread.join(5)


def _image(m: RegisterMap, frame_status=None, status=0b11, text=""):
    """The map's blocks: global words, fault text, and per frame setpoint..status."""
    blocks = {m.status: [status], m.fault_code: [0], m.command: [0],
              m.fault_text: text_to_regs(text)}
    for name, f in m.frames.items():
        blocks[f["setpoint"]] = [0, 0]
        blocks[f["rate"]] = [0, 0]
        blocks[f["command"]] = [0]
        blocks[f["position"]] = m.float_to_regs(1.5)
        blocks[f["status"]] = [(frame_status or {}).get(name, 0b11)]
    return blocks


def _table_on(port, m: RegisterMap):
    station = parse_station(fast_station_text(), "fast-modbus.yaml")
    return ModbusTable(station, None, ModbusConfig("tcp", "127.0.0.1", str(port), 0, 1, 0.5, 0, m))


def test_the_driver_reads_only_mapped_registers():
    """The docs' own example map (200...228, fault text at 100) on a PLC that refuses unmapped
    registers with exception 2: every read stays inside the map, and the status is right."""
    m = RegisterMap("little", 0, 1, 2, 100, {"enabled": 0, "in_position": 1, "fault": 7, "moving": 3},
                    {"outer": {"setpoint": 200, "rate": 202, "command": 204, "position": 206, "status": 208},
                     "middle": {"setpoint": 210, "rate": 212, "command": 214, "position": 216, "status": 218},
                     "inner": {"setpoint": 220, "rate": 222, "command": 224, "position": 226, "status": 228}})
    ctl = StaticController(_image(m))
    table = _table_on(ctl.port, m)
    try:
        st = table.status()
        assert st.enabled and not st.fault and all(st.in_position.values())
        assert st.positions == {f: pytest.approx(math.radians(1.5)) for f in ("outer", "middle", "inner")}
        mapped = {r for _, a, w in m.fields() for r in range(a, a + w)}
        for address, count in ctl.reads:
            assert mapped.issuperset(range(address, address + count)), (address, count)
    finally:
        table.close()
        ctl.stop()


@pytest.mark.parametrize("frame", ["outer", "middle", "inner"])
def test_a_fault_bit_of_one_frame_faults_the_table(frame):
    m = RegisterMap.default()
    ctl = StaticController(_image(m, frame_status={frame: 0b111}))  # enabled, in position, fault
    table = _table_on(ctl.port, m)
    try:
        st = table.status()
        assert st.fault and frame in st.fault_reason
    finally:
        table.close()
        ctl.stop()


def test_the_fault_text_is_the_reason_whichever_bit_is_set():
    m = RegisterMap.default()
    ctl = StaticController(_image(m, frame_status={"inner": 0b111}, text="inner encoder lost"))
    table = _table_on(ctl.port, m)
    try:
        st = table.status()
        assert st.fault and st.fault_reason == "inner encoder lost"
    finally:
        table.close()
        ctl.stop()


# -- `drop table S` refuses new connections (item 7) ---------------------------------------------

def test_a_dropped_link_refuses_new_connections_for_its_time(rig):
    emu, server, table = rig
    table.status()
    emu.apply("drop table 1.5")
    with pytest.raises(DriverFault, match="stopped answering"):
        table.status()
    time.sleep(1.6)
    assert not table.status().fault  # after S seconds it accepts again


def test_rate_mode_is_command_5_and_its_end_the_frame_stop(rig):
    emu, server, table = rig
    table.connect()
    table.enable()
    table.rotate("middle", -5 * math.pi / 180)
    assert wait_for(lambda: abs(emu.table.rate()[1] + 5 * math.pi / 180) < 1e-6)
    assert emu.table.rate()[0] == 0.0  # the other frames are left alone
    table.brake("middle")
    assert wait_for(lambda: table.status().in_position["middle"])
    assert abs(emu.table.rate()[1]) < 1e-4  # the servo's ringing inside the in-position window only
    table.move_to("middle", 0.0)
    assert wait_for(lambda: table.status().in_position["middle"])


def test_a_rate_mode_command_without_a_rate_is_refused(rig):
    emu, server, table = rig
    table.connect()
    table.enable()
    with pytest.raises(DriverFault, match="refused"):
        table.rotate("inner", 0.0)
    table.rotate("inner", 1000 * math.pi / 180)  # beyond max_rate: the fault bit, as for a move
    assert wait_for(lambda: table.status().fault)
    assert table.status().fault_reason.startswith("rotate inner at 1000")  # the 32-character fault text
