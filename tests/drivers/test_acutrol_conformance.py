"""The ACUTROL conformance suite: what a controller must answer for `driver: acutrol` to be right.

By default it runs against the emulator (drivers/acutrol_emulator.py) in both dialects, over TCP.
A lab runs it against its own controller with

    TILTLAB_ACUTROL_PORT=socket://192.168.53.1:9878 TILTLAB_ACUTROL_DIALECT=acl3000 \\
        python -m pytest -q -p no:cacheprovider tests/drivers/test_acutrol_conformance.py

which runs the no-motion subset (queries, refusals, the error queue; interlocks are opened, never
closed); TILTLAB_ACUTROL_MOTION=1 adds the tests that close interlocks and move the table.
TILTLAB_ACUTROL_FRAMING sets the reply framing (default prefixed-le).
"""

import math
import os
import time
from pathlib import Path

import pytest
import serial
from runtime_helpers import fast_frames

from tiltlab.drivers.acutrol import framing as fr
from tiltlab.drivers.acutrol.language import E_DIALECT, parse_message

ROOT = Path(__file__).resolve().parents[1].parent
LAB = ROOT / "procedures" / "stations" / "lab-acutrol.yaml"
REAL = os.environ.get("TILTLAB_ACUTROL_PORT")
MOTION = not REAL or os.environ.get("TILTLAB_ACUTROL_MOTION") == "1"
motion = pytest.mark.skipif(not MOTION, reason="moves the table: set TILTLAB_ACUTROL_MOTION=1")


class Link:
    """One message out, one framed reply back: the bare protocol, without the driver."""

    def __init__(self, url: str, dialect: str, framing: str = "prefixed-le", timeout: float = 2.0):
        self.ser = serial.serial_for_url(url, timeout=0.05)
        self.dialect, self.framing, self.timeout = dialect, framing, timeout
        self.buf = b""
        self.sent: list[str] = []
        self.refused_on_purpose: set[str] = set()

    def ask(self, message: str) -> tuple[int, str]:
        self.sent.append(message)
        self.ser.write(message.encode("ascii") + b"\n")
        deadline = time.monotonic() + self.timeout
        while True:
            reply, self.buf = fr.decode(self.buf, self.framing)
            if reply is not None:
                return reply
            assert time.monotonic() < deadline, f"no reply to {message!r}"
            self.buf += self.ser.read(max(1, self.ser.in_waiting))

    def ok(self, message: str) -> str:
        code, text = self.ask(message)
        assert code == 0, f"{message!r} refused: {code} {text}"
        return text

    def close(self):
        self.ser.close()


def _read(dialect: str, what: str, axis: int) -> str:
    return f":Read:{what}{'?' if dialect == 'acl3000' else ''} {axis}"


@pytest.fixture(params=[os.environ.get("TILTLAB_ACUTROL_DIALECT", "acl3000")] if REAL else ["acl3000", "act2000"])
def link(request):
    dialect = request.param
    framing = os.environ.get("TILTLAB_ACUTROL_FRAMING", "prefixed-le")
    if REAL:
        lk = Link(REAL, dialect, framing)
        yield lk
        lk.ask(":Interlock:Open 1;Open 2;Open 3")
        lk.close()
        return
    from tiltlab.drivers.acutrol_emulator import AcutrolServer
    from tiltlab.drivers.emulators import EmulatedStation
    from tiltlab.engine.model.station import parse_station

    st = parse_station(fast_frames(LAB.read_text()), "fast-acutrol.yaml")
    server = AcutrolServer(EmulatedStation(st, with_imu=False), dialect, framing, port=0).start()
    lk = Link(server.url, dialect, framing)
    lk.server = server
    yield lk
    lk.close()
    server.stop()
    for m in lk.sent:  # every message the suite sent is ACL of the dialect, or meant to be refused
        try:
            parse_message(m, dialect)
        except Exception:
            assert m in lk.refused_on_purpose, m


def refused(link: Link, message: str) -> tuple[int, str]:
    link.refused_on_purpose.add(message)
    code, text = link.ask(message)
    assert code != 0, f"{message!r} was taken ({text!r}); the controller must refuse it"
    return code, text


# -- no motion -------------------------------------------------------------------------------

def test_every_message_gets_one_reply_ok_without_a_query(link):
    assert link.ok(":Interlock:Open 1") == "OK"
    assert link.ok(":Interlock:Open 1;Open 2;Open 3") == "OK"


def test_full_and_short_headers_read_the_same(link):
    full = float(link.ok(_read(link.dialect, "Position", 1)))
    short = float(link.ok(_read(link.dialect, "Position", 1).replace(":Read:Position", ":R:P")))
    assert math.isclose(full, short, abs_tol=1e-4)
    assert link.ok(_read(link.dialect, "Position", 1).replace(":Read:Position", ":rEaD:pOs"))


def test_chained_queries_answer_in_one_reply(link):
    q = "?" if link.dialect == "acl3000" else ""
    parts = link.ok(f":Read:Position{q} 1;Position{q} 2;Rate{q} 3").split(";")
    assert len(parts) == 3 and all(math.isfinite(float(p)) for p in parts)


def test_bad_headers_are_refused(link):
    refused(link, ":Demand:Posn 1,10")  # not a mnemonic
    refused(link, ":D:P,1,10")  # a comma where the space goes
    refused(link, ":Dem;Pos 1,10")  # a ';' inside a header


def test_the_dialect_is_enforced(link):
    if link.dialect == "act2000":
        assert refused(link, "*IDN?")[0] == E_DIALECT
        assert refused(link, ":Demand:Deltaposition 1,1")[0] == E_DIALECT
        assert refused(link, ":Mode:Off 1")[0] == E_DIALECT
        assert refused(link, ":Read:Position? 1")[0] == E_DIALECT  # an ACT2000 reads without '?'
        assert refused(link, ":Limit:Rate? P,1")[0] == E_DIALECT
    else:
        assert link.ok("*IDN?")
        assert float(link.ok(":Limit:Rate? P,1")) > 0


def test_motion_with_the_interlock_open_is_refused(link):
    link.ok(":Interlock:Open 1")
    refused(link, ":Mode:Position 1;:Demand:Position 1,10")
    if link.dialect == "acl3000":
        assert link.ok(":Interlock? 1").lower() == "open"


def test_refusals_go_to_the_error_queue(link):
    if link.dialect == "act2000":
        pytest.skip("an ACT2000 reports a refusal in its reply code only")
    link.ok("*CLS")
    assert link.ok(":Status:MSG? EQ") == '""'
    code, _ = refused(link, ":Demand:Posn 1,10")
    assert link.ok(":Status:MSG? EQ").startswith(f'"{code},')
    refused(link, ":Demand:Posn 1,10")
    assert int(link.ok("*STB?")) >> 7 & 1  # the error queue is not empty
    link.ok("*CLS")
    assert link.ok(":Status:MSG? EQ") == '""'


def test_a_refused_command_stops_the_rest_of_its_message(link):
    link.ok(":Interlock:Open 2")
    before = link.ok(_read(link.dialect, "Position", 2))
    refused(link, ":Demand:Posn 2,1;:Interlock:Close 2")
    if link.dialect == "acl3000":
        assert link.ok(":Interlock? 2").lower() == "open"
    assert math.isclose(float(link.ok(_read(link.dialect, "Position", 2))), float(before), abs_tol=1e-3)


# -- motion ----------------------------------------------------------------------------------

def _close(link: Link, axis: int) -> None:
    link.ok(":Interlock:Reset")
    link.ok(f":Interlock:Close {axis}")
    if link.dialect == "acl3000":
        assert link.ok(f":Interlock? {axis}").lower() == "close"


@motion
def test_start_up_and_a_position_move(link):
    _close(link, 3)
    link.ok(":Mode:Position 3;:Demand:Position 3,1.5")
    t_end = time.monotonic() + 20
    while abs(float(link.ok(_read(link.dialect, "Position", 3))) - 1.5) > 1e-3:
        assert time.monotonic() < t_end, "the axis did not reach its position demand"
        time.sleep(0.05)
    link.ok(":Mode:Off 3" if link.dialect == "acl3000" else ":Demand:Rate 3,0;:Mode:RRate 3")


@motion
def test_a_demand_in_the_wrong_mode_is_refused(link):
    _close(link, 3)
    rate_mode = "Rate" if link.dialect == "acl3000" else "RRate"
    link.ok(f":Mode:{rate_mode} 3")
    refused(link, ":Demand:Position 3,10")


@motion
def test_leaving_rate_mode_needs_the_rate_demand_at_zero(link):
    _close(link, 3)
    rate_mode = "Rate" if link.dialect == "acl3000" else "RRate"
    link.ok(f":Mode:{rate_mode} 3;:Demand:Rate 3,2")
    refused(link, ":Mode:Position 3")
    link.ok(":Demand:Rate 3,0")
    link.ok(":Mode:Position 3")


@motion
def test_the_rate_mode_turns_at_the_demanded_rate(link):
    _close(link, 1)
    rate_mode = "Rate" if link.dialect == "acl3000" else "RRate"
    link.ok(f":Mode:{rate_mode} 1;:Demand:Rate 1,5")
    t_end = time.monotonic() + 10
    while abs(float(link.ok(_read(link.dialect, "Rate", 1))) - 5) > 1e-3:
        assert time.monotonic() < t_end, "the axis did not reach its rate demand"
        time.sleep(0.05)
    link.ok(":Demand:Rate 1,0")
