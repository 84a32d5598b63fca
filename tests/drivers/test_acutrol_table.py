"""`driver: acutrol` against the emulated controller, in both dialects, over TCP and over a pty."""

import math
from pathlib import Path

import pytest
from runtime_helpers import fast_frames, wait_for

from tiltlab.drivers.acutrol.language import parse_message
from tiltlab.drivers.acutrol.table import AcutrolConfig, AcutrolTable
from tiltlab.drivers.acutrol.transcript import ReplayServer, load
from tiltlab.drivers.acutrol_emulator import AcutrolServer
from tiltlab.drivers.emulators import EmulatedStation
from tiltlab.engine.core.devices import DriverFault, LinkLost, Turntable
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import parse_station

ROOT = Path(__file__).resolve().parents[1].parent
LAB = ROOT / "procedures" / "stations" / "lab-acutrol.yaml"
ARCSEC = math.pi / 180 / 3600
DEG = math.pi / 180


def station(dialect="acl3000", extra=""):
    text = fast_frames(LAB.read_text()).replace("dialect: acl3000", f"dialect: {dialect}")
    return parse_station(text.replace("  retries: 1\n", "  retries: 1\n" + extra), "fast-acutrol.yaml")


def _config(st, url, **kw):
    c = AcutrolConfig.from_settings(st.table)
    fields = dict(c.__dict__, port=url, timeout=0.3)
    fields.update(kw)
    return AcutrolConfig(**fields)


@pytest.fixture(params=[("acl3000", "tcp"), ("act2000", "tcp"), ("acl3000", "pty"), ("act2000", "pty")],
                ids=lambda p: "-".join(p))
def rig(request):
    dialect, transport = request.param
    st = station(dialect)
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, dialect, port=0, pty=transport == "pty").start()
    table = AcutrolTable(st, None, _config(st, server.url))
    yield emu, server, table
    table.close()
    server.stop()
    for message, _, _ in server.transcript:  # the driver sends nothing outside its dialect
        parse_message(message, dialect)


def test_a_station_names_its_dialect():
    text = LAB.read_text().replace("  dialect: acl3000\n", "")
    with pytest.raises(DiagnosticError) as e:
        AcutrolConfig.from_settings(parse_station(text, "x.yaml").table)
    assert "dialect" in e.value.diagnostics[0].message


def test_moves_of_all_frames_steps_rate_and_stop(rig):
    emu, server, table = rig
    assert isinstance(table, Turntable)
    table.connect()
    table.enable()
    assert table.status().enabled
    for i, f in enumerate(("outer", "middle", "inner")):
        table.move_to(f, math.radians(10 + 5 * i))
    assert wait_for(lambda: all(table.status().in_position.values()))
    for _ in range(2):
        table.move_by("inner", 2 * ARCSEC)
        assert wait_for(lambda: table.status().in_position["inner"])
    pos = table.status().positions
    assert abs(pos["inner"] - (math.radians(20) + 4 * ARCSEC)) < 0.5 * ARCSEC
    table.rotate("outer", 3 * DEG)
    assert wait_for(lambda: abs(emu.table.rate()[0] - 3 * DEG) < 1e-6)
    table.move_to("outer", math.radians(30))  # out of rate mode: the rate demand goes to zero first
    assert wait_for(lambda: table.status().in_position["outer"])
    table.stop()
    assert wait_for(emu.table.at_rest)
    assert not table.status().fault
    modes = {ax.mode for ax in server.controller.axes.values()}
    assert modes == ({"Off"} if table.dialect == "acl3000" else {"RRate"})


def test_only_acl3000_sends_a_deltaposition_and_only_from_an_unknown_setpoint(rig):
    emu, server, table = rig
    table.connect()
    table.enable()
    table.move_by("middle", 1 * DEG)  # from an unknown setpoint
    assert wait_for(lambda: table.status().in_position["middle"])
    table.move_by("middle", 1 * DEG)  # from the known one: an absolute demand
    assert wait_for(lambda: table.status().in_position["middle"])
    deltas = [m for m, _, _ in server.transcript if "Deltaposition" in m]
    assert len(deltas) == (1 if table.dialect == "acl3000" else 0)
    assert abs(table.status().positions["middle"] - 2 * DEG) < 1 * ARCSEC


def test_an_interlock_that_opens_faults_naming_the_axis(rig):
    emu, server, table = rig
    table.connect()
    table.enable()
    table.move_to("middle", math.radians(40))
    emu.apply("interlock open 2")
    st = wait_for(lambda: (lambda s: s if s.fault else None)(table.status()))
    assert "middle axis (2)" in st.fault_reason
    assert ("INTLK1" if table.dialect == "acl3000" else "interlock open") in st.fault_reason
    table.stop()
    assert wait_for(emu.table.at_rest)
    axes = server.controller.axes
    assert axes[2].interlock == "Fault" and all(ax.rate_demand_deg == 0 for ax in axes.values())
    assert {ax.mode for n, ax in axes.items() if n != 2} == ({"Off"} if table.dialect == "acl3000" else {"RRate"})


def test_a_rate_trip_is_named(rig):
    emu, server, table = rig
    table.connect()
    table.enable()
    emu.apply("trip rate 3")
    st = wait_for(lambda: (lambda s: s if s.fault else None)(table.status()))
    assert "inner axis (3)" in st.fault_reason and "rate trip" in st.fault_reason


def test_a_limit_that_differs_from_the_station_stops_before_anything_moves():
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, "acl3000", port=0).start()
    try:
        server.controller.axes[2].limits[("P", "rate")] = 7.5
        table = AcutrolTable(st, None, _config(st, server.url))
        with pytest.raises(DriverFault) as e:
            table.connect()
        assert "7.5 deg/s" in str(e.value) and "middle" in str(e.value) and "nothing was moved" in str(e.value)
        assert not any("Demand" in m or "Close" in m for m, _, _ in server.transcript)
        table.close()
    finally:
        server.stop()


def test_a_refused_command_raises_naming_it():
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, "acl3000", port=0).start()
    try:
        table = AcutrolTable(st, None, _config(st, server.url))
        table.connect()  # interlocks still open
        with pytest.raises(DriverFault) as e:
            table.move_to("outer", 0.1)
        assert ":Demand:Position 1," in str(e.value) and "code 300" in str(e.value)
        table.close()
    finally:
        server.stop()


def test_a_late_reply_is_discarded_and_the_next_stays_matched():
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, "acl3000", port=0).start()
    try:
        table = AcutrolTable(st, None, _config(st, server.url, retries=2))
        table.connect()
        table.enable()
        emu.apply("delay table 0.5 1 Read:Position")
        s = table.status()  # the first try times out; its late reply is taken before the retry
        assert table.late_replies == 1 and not s.fault
        table.move_to("outer", math.radians(5))
        wait_for(lambda: table.status().in_position["outer"])
        n = len(server.transcript)
        s = table.status()  # matched to its own message: the positions of this moment
        assert server.transcript[n][0].startswith(":Read:Position?")
        assert abs(s.positions["outer"] - math.radians(5)) < ARCSEC
        table.close()
    finally:
        server.stop()


def test_a_relative_move_is_never_sent_twice_when_its_reply_is_lost():
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, "acl3000", port=0).start()
    try:
        table = AcutrolTable(st, None, _config(st, server.url, retries=3))
        table.connect()
        table.enable()
        emu.apply("delay table 2 1 Deltaposition")
        with pytest.raises(DriverFault) as e:
            table.move_by("inner", 5 * ARCSEC)
        assert "not re-sent" in str(e.value)
        assert sum("Deltaposition" in m for m, _, _ in server.transcript) == 1
        table.close()
    finally:
        server.stop()


def test_the_link_comes_back_after_a_drop():
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, "acl3000", port=0).start()
    try:
        table = AcutrolTable(st, None, _config(st, server.url, retries=3))
        table.connect()
        table.enable()
        emu.apply("drop table 0.03")
        assert not table.status().fault  # reconnected on a retry
        table.close()
    finally:
        server.stop()


def test_a_transcript_replays_as_a_fixture(tmp_path, rig):
    emu, server, table = rig
    path = tmp_path / "session.acl.jsonl"
    st = table.station
    rec = AcutrolTable(st, None, _config(st, server.url, transcript=str(path)))
    rec.connect()
    rec.enable()
    rec.move_to("inner", math.radians(3))
    wait_for(lambda: rec.status().in_position["inner"])
    rec.stop()
    rec.close()
    head, rows = load(path)
    assert head["dialect"] == table.dialect and len(rows) >= 5
    # The recorded session, replayed: the same calls send the same messages and read the same replies.
    replay = ReplayServer(path)
    again = AcutrolTable(st, None, _config(st, replay.url))
    again.connect()
    again.enable()
    again.move_to("inner", math.radians(3))
    wait_for(lambda: again.status().in_position["inner"])
    again.stop()
    again.close()
    assert replay.done, replay.mismatch
    # A driver that sends something else fails against the transcript.
    replay = ReplayServer(path)
    other = AcutrolTable(st, None, _config(st, replay.url, retries=0))
    other.connect()
    with pytest.raises(DriverFault):
        other.move_to("inner", math.radians(3))  # enable() skipped: not the recorded message
    assert "recorded" in replay.mismatch
    other.close()


def test_a_lost_link_is_link_lost_and_reopen_brings_it_back():
    """The engine's safe state retries on LinkLost after reopen() (engine/core/run/executor.py)."""
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, "acl3000", port=0).start()
    try:
        table = AcutrolTable(st, None, _config(st, server.url, retries=0))
        table.connect()
        table.enable()
        table.move_to("outer", math.radians(60))
        emu.apply("drop table 0.6")
        with pytest.raises(LinkLost):
            table.stop()
        wait_for(lambda: emu.now() > emu.faults.table_dropped_until)
        table.reopen()
        table.stop()
        assert {ax.mode for ax in server.controller.axes.values()} == {"Off"}
        assert wait_for(emu.table.at_rest)
        table.close()
    finally:
        server.stop()


def test_a_refusal_is_not_link_lost():
    st = station()
    emu = EmulatedStation(st, with_imu=False)
    server = AcutrolServer(emu, "acl3000", port=0).start()
    try:
        table = AcutrolTable(st, None, _config(st, server.url))
        table.connect()
        with pytest.raises(DriverFault) as e:
            table.move_to("outer", 0.1)  # interlocks open: refused, not a lost link
        assert not isinstance(e.value, LinkLost)
        table.close()
    finally:
        server.stop()
