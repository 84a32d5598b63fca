"""The SCPI / Acutrol-style turntable driver against the emulated controller, over TCP and over a pty."""

import math
import time
from pathlib import Path

import pytest
from runtime_helpers import fast_frames, wait_for

from tiltlab.drivers.emulators import EmulatedStation, ScpiTableServer
from tiltlab.drivers.scpi_table import ScpiConfig, ScpiTable, split_reply
from tiltlab.engine.core.devices import DriverFault, LinkLost, Turntable
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import parse_station

ROOT = Path(__file__).resolve().parents[1].parent
LAB = ROOT / "procedures" / "stations" / "lab-scpi.yaml"
ARCSEC = math.pi / 180 / 3600


def station():
    return parse_station(fast_frames(LAB.read_text()), "fast-scpi.yaml")


@pytest.fixture(params=["tcp", "pty"])
def rig(request):
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = ScpiTableServer(emu, port=0, pty=request.param == "pty").start()
    cfg = ScpiConfig.from_settings(st.table)
    cfg = ScpiConfig(server.url, 115200, 0.3, 1, cfg.axes, cfg.commands, cfg.bits)
    table = ScpiTable(st, None, cfg)
    yield emu, server, table
    table.close()
    server.stop()


def test_compound_replies_split_outside_quotes():
    assert split_reply('1.5;0,"No error";-222,"Data out of range; axis 2"') == ["1.5", '0,"No error"', '-222,"Data out of range; axis 2"']


def test_a_template_with_an_unknown_field_is_an_error_at_its_line():
    text = LAB.read_text().replace('move_to: ":D:P {axis},{deg:.7f}"', 'move_to: ":D:P {axis},{degrees:.7f}"')
    with pytest.raises(DiagnosticError) as e:
        ScpiConfig.from_settings(parse_station(text, "bad.yaml").table)
    d = e.value.diagnostics[0]
    assert "unknown field {degrees}" in d.message and "{axis}, {deg}" in d.hint
    assert d.line == next(i for i, l in enumerate(text.splitlines(), 1) if "{degrees" in l)


def test_move_step_and_status(rig):
    emu, server, table = rig
    assert isinstance(table, Turntable)
    table.connect()
    table.enable()
    table.move_to("inner", math.radians(45))
    assert wait_for(lambda: table.status().in_position["inner"])
    table.move_by("inner", 2 * ARCSEC)
    assert wait_for(lambda: table.status().in_position["inner"])
    st = table.status()
    assert abs(st.positions["inner"] - math.radians(45) - 2 * ARCSEC) < 0.6 * ARCSEC
    assert abs(emu.table.setpoints()["inner"] - math.radians(45) - 2 * ARCSEC) < 1e-3 * ARCSEC  # 7 decimals of a degree
    assert st.enabled and not st.fault


def test_an_error_reply_names_the_command_that_caused_it(rig):
    emu, server, table = rig
    with pytest.raises(DriverFault, match=r"':D:P 2,10.0000000' failed: -221,.*interlock open"):
        table.move_to("middle", math.radians(10))  # not enabled yet
    table.enable()
    emu.apply("scpi-error -222 Data out of range")
    with pytest.raises(DriverFault, match=r"':L:R 1,0.000000' failed: -222"):
        table.move_by("outer", math.radians(1))
    assert emu.table.setpoints()["outer"] == 0.0  # nothing after the refused command ran
    table.move_to("outer", math.radians(1))  # the error queue was drained: the next command is fine


def test_fault_and_interlock(rig):
    emu, server, table = rig
    table.enable()
    emu.apply("fault encoder lost on axis 1")
    st = table.status()
    assert st.fault and st.fault_reason == "encoder lost on axis 1"
    table.clear_fault()
    assert not table.status().fault


def test_a_dead_line_is_a_driver_fault(rig):
    emu, server, table = rig
    table.status()
    emu.apply("mute table")
    t0 = time.monotonic()
    with pytest.raises(DriverFault, match="stopped answering"):
        table.status()
    assert time.monotonic() - t0 < 2 * (0.3 + 0.3) + 0.5  # two timeouts; pyserial waits 0.3 s after closing a socket


def test_reopen_closes_the_line_and_the_next_command_opens_it_again(rig):
    """The safe state retries a command on a reopened link (docs/runtime.md): a new connection, or
    the device opened again, not the line the lost request went out on."""
    emu, server, table = rig
    table.status()
    table.reopen()
    assert table.reconnects == 0
    table.stop()
    assert table.reconnects == 1 and not emu.table.status().moving


def test_a_silent_line_is_a_lost_link_and_a_refused_command_is_not(rig):
    emu, server, table = rig
    table.status()
    emu.apply("scpi-error -221 Settings conflict")
    with pytest.raises(DriverFault, match="failed: -221") as refused:
        table.enable()
    assert not isinstance(refused.value, LinkLost)  # the controller answered: trying again changes nothing
    emu.apply("drop table 30")
    with pytest.raises(LinkLost, match="stopped answering"):
        table.stop()


# -- late replies: matched to their lines, and a step never carried out twice (issue 9, items 1, 2)

def test_three_steps_with_late_replies_move_exactly_three_steps(rig):
    """The issue's case: each step's reply comes 0.45 s late with a 0.3 s timeout. The steps go
    out as absolute targets (the setpoint is known after the move to), so the retried line is
    harmless: 3 x 10 arcsec is 30 arcsec, on TCP and on a serial line."""
    emu, server, table = rig
    table.enable()
    table.move_to("middle", math.radians(45))
    for _ in range(3):
        emu.apply("delay table 0.45 1 :D:")
        table.move_by("middle", 10 * ARCSEC)
    assert wait_for(lambda: table.status().in_position["middle"])
    moved = (emu.table.setpoints()["middle"] - math.radians(45)) / ARCSEC
    assert abs(moved - 30) < 1e-3, moved  # 7 decimals of a degree


def test_a_late_reply_does_not_shift_the_later_ones(rig):
    """One status reply comes late: it is taken as the answer to its own line (or to the retry of
    it), the second copy is discarded when it arrives, and every later reply answers its own line."""
    emu, server, table = rig
    table.enable()
    table.status()
    emu.apply("delay table 0.45 1 :R:P?")
    table.status()
    for i in range(1, 6):
        table.move_to("inner", math.radians(i))
        assert wait_for(lambda: table.status().in_position["inner"])
        assert abs(table.status().positions["inner"] - math.radians(i)) < 0.6 * ARCSEC
    assert table.late_replies + (table.stray_bytes > 0) >= 1


def test_a_step_from_an_unknown_setpoint_waits_for_its_late_reply(rig):
    """No move to since connecting: the step is the controller's increment, not safe to repeat. A
    reply within two timeouts tells the driver it ran; a later one is a fault without a re-send."""
    emu, server, table = rig
    table.enable()
    emu.apply("delay table 0.45 1 :D:I")
    table.move_by("middle", 10 * ARCSEC)
    assert abs(emu.table.setpoints()["middle"] / ARCSEC - 10) < 1e-3
    assert wait_for(lambda: table.status().in_position["middle"])
    table.stop()  # the setpoint is unknown again
    before = emu.table.setpoints()["middle"]
    emu.apply("delay table 0.8 1 :D:I")
    with pytest.raises(DriverFault, match=r"':D:I 2,0.0027778'.*not re-sent"):
        table.move_by("middle", 10 * ARCSEC)
    st = table.status()  # the late reply is discarded when it comes, not taken for this line's
    assert not st.fault and table.late_replies == 1
    assert abs((emu.table.setpoints()["middle"] - before) / ARCSEC - 10) < 1e-3  # once, not twice



def test_rate_mode_and_its_end(rig):
    emu, server, table = rig
    table.connect()
    table.enable()
    table.rotate("middle", -5 * math.pi / 180)
    assert wait_for(lambda: abs(emu.table.rate()[1] + 5 * math.pi / 180) < 1e-6)
    assert not table.status().in_position["middle"]
    table.brake("middle")
    assert wait_for(lambda: table.status().in_position["middle"])
    assert abs(emu.table.rate()[1]) < 1e-4  # the servo's ringing inside the in-position window only
    table.move_to("middle", 0.0)  # :M:P takes the axis back to position mode
    assert wait_for(lambda: table.status().in_position["middle"])
    assert abs(table.status().positions["middle"]) < 1 * ARCSEC


def test_the_emulator_refuses_what_the_axis_mode_does_not_take(rig):
    emu, server, table = rig
    table.connect()
    table.enable()
    with pytest.raises(DriverFault, match=r"':D:R 1,3.000000' failed: -221,.*position mode"):
        table._set([":D:R 1,3.000000"])
    table.rotate("outer", 3 * math.pi / 180)
    with pytest.raises(DriverFault, match=r"':D:P 1,10.0000000' failed: -221,.*rate mode"):
        table._set([":D:P 1,10.0000000"])
    with pytest.raises(DriverFault, match=r"':M:P 1' failed: -221,.*rate demand of 3"):
        table._set([":M:P 1"])
    with pytest.raises(DriverFault, match=r"-222,.*max_rate"):
        table.rotate("outer", 500 * math.pi / 180)
    table.stop()
    assert wait_for(emu.table.at_rest)
