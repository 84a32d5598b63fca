"""`table: {driver: acutrol}`: an ACUTROL3000 or ACT2000 controller through a pyserial URL.

    table:
      driver: acutrol
      dialect: acl3000            # or act2000 (the compatibility subset)
      port: socket://192.168.53.1:9878   # or a serial device; env TILTLAB_TABLE_PORT overrides it
      framing: prefixed-le        # reply framing (drivers/acutrol/framing.py): prefixed-le | prefixed-be | line
      axes: {outer: 1, middle: 2, inner: 3}
      timeout: 0.5 s
      retries: 1
      transcript: run.acl.jsonl   # optional: record every message and reply (drivers/acutrol/transcript.py)

Each call is one message (commands chained with ';') and one reply, whose code is checked: a
non-zero code raises DriverFault naming the message, the code and the controller's text, and nothing
more of that step is sent. Start-up (`enable`): the limits of position and rate mode read back
(acl3000) and compared with the station's frames, or written (act2000 has no limit queries); then
interlock reset, close of every axis in one message, and each axis's interlock read back. Moves are
absolute position demands in Position mode, entered only with the rate demand at zero; a relative
move from an unknown setpoint is a Deltaposition (acl3000) sent once and never again on a retry, or
on act2000 an absolute demand from the position read back. The safe state (`stop`, `hold`) is a
rate-zero hold: Mode Off on every axis in one message (acl3000), a zero rate demand in RRate mode
(act2000); `disable` opens the interlocks. A message that cannot reach the controller after the
retries raises LinkLost, and `reopen()` closes the link for the next message to open afresh: the
engine's safe state retries its commands so, bounded and journalled (station `safe_state_retry`).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

from tiltlab.drivers.acutrol import framing as fr
from tiltlab.drivers.acutrol import status as st
from tiltlab.drivers.acutrol.language import DIALECTS, format_number
from tiltlab.drivers.factory import register_hardware_driver
from tiltlab.drivers.serial_line import LineTable, NoReply, axis_numbers, line_settings
from tiltlab.engine.core.devices import DriverFault, LinkLost, TableStatus
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import Settings, Station

ENV_PORT = "TILTLAB_TABLE_PORT"
DEG = math.pi / 180.0
LIMIT_RTOL = 1e-4  # relative: a limit read back in deg/s with 6 decimals matches the station's to this
RATE_AT_REST = 1e-3  # deg/s: below this an axis leaving rate mode is at rest


@dataclass(frozen=True)
class AcutrolConfig:
    dialect: str
    port: str
    framing: str
    baud: int
    timeout: float
    retries: int
    axes: dict[str, int]
    transcript: str | None

    @classmethod
    def from_settings(cls, s: Settings) -> "AcutrolConfig":
        dialect = s.string("dialect", required=True, choices=DIALECTS)
        port = s.string("port", "socket://127.0.0.1:9878")
        framing = s.string("framing", "prefixed-le", choices=fr.FRAMINGS)
        baud, timeout, retries = line_settings(s)
        axes = axis_numbers(s, highest=6)
        transcript = s.string("transcript")
        return cls(dialect, os.environ.get(ENV_PORT) or port, framing, baud, timeout, retries, axes, transcript)


class AcutrolTable(LineTable):
    """engine.core.devices.Turntable on an ACUTROL controller (see the module docstring)."""

    name = "acutrol"
    config_type = AcutrolConfig

    def __init__(self, station: Station, clock=None, config: AcutrolConfig | None = None):
        super().__init__(station, clock, config)
        self.dialect = self.config.dialect
        self._owed = 0  # replies of messages that timed out, still to come and to be discarded
        self._mode: dict[str, str | None] = dict.fromkeys(FRAMES)  # what the driver last set
        self._p_rate: dict[str, float | None] = dict.fromkeys(FRAMES)  # position-mode rate limit, deg/s
        self._recorder = None
        if self.config.transcript:
            from tiltlab.drivers.acutrol.transcript import Recorder

            self._recorder = Recorder(self.config.transcript, self.dialect, self.config.framing)

    # -- link ----------------------------------------------------------------------------------
    def _open(self) -> None:
        import serial

        self._ser = serial.serial_for_url(self.config.port, baudrate=self.config.baud,
                                          timeout=min(self.config.timeout, 0.02))
        self._buf = b""
        if self.config.port.startswith("socket://"):
            self._owed = 0  # a new connection carries no reply of the old one

    def _read_reply(self, deadline: float) -> tuple[int, str]:
        while True:
            reply, self._buf = fr.decode(self._buf, self.config.framing)
            if reply is not None:
                return reply
            if time.monotonic() > deadline:
                raise TimeoutError(f"no reply within {self.config.timeout:g} s")
            chunk = self._ser.read(max(1, self._ser.in_waiting))
            if chunk:
                self._buf += chunk

    def _exchange(self, message: str, repeatable: bool = True) -> str:
        """Send one message, return its reply text; a non-zero code raises DriverFault."""
        import serial

        err = ""
        for attempt in range(self.config.retries + 1):
            sent = False
            try:
                if self._ser is None:
                    self._open()
                while self._owed:  # each late reply is one message's: take it before sending
                    try:
                        self._read_reply(time.monotonic() + self.config.timeout)
                        self.late_replies += 1
                    except TimeoutError:
                        pass
                    self._owed -= 1
                self._ser.write(message.encode("ascii") + b"\n")
                sent = True
                self.round_trips += 1
                try:
                    code, text = self._read_reply(time.monotonic() + self.config.timeout)
                except TimeoutError:
                    if repeatable:
                        raise
                    try:
                        code, text = self._read_reply(time.monotonic() + self.config.timeout)
                    except TimeoutError:
                        self._owed += 1
                        raise NoReply(f"no reply within {2 * self.config.timeout:g} s") from None
                if self._recorder is not None:
                    self._recorder.add(message, code, text)
                if code != 0:
                    raise DriverFault(f"acutrol {self.config.port}: {message!r} refused: code {code}: {text}")
                return text
            except (NoReply, DriverFault, fr.FramingError) as e:
                if isinstance(e, fr.FramingError):
                    raise DriverFault(f"acutrol {self.config.port}: {message!r}: {e}") from None
                raise
            except TimeoutError as e:
                err = f"TimeoutError: {e}"
                self._owed += 1
            except (serial.SerialException, OSError, ValueError) as e:
                err = self._line_lost(e, sent, repeatable, attempt)
        raise LinkLost(f"acutrol {self.config.port} stopped answering ({message!r}; "
                          f"{self.config.retries + 1} attempts, timeout {self.config.timeout:g} s): {err}")

    def _answers(self, message: str, n: int) -> list[str]:
        text = self._exchange(message)
        parts = [p.strip() for p in text.split(";")]
        if len(parts) != n:
            raise DriverFault(f"acutrol {self.config.port}: {message!r}: {len(parts)} answers, {n} expected: {text!r}")
        return parts

    def _number(self, text: str, what: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise DriverFault(f"acutrol {self.config.port}: unreadable {what} {text!r}") from None

    def _chain(self, header: str, args: list[str]) -> str:
        """`:Sub:Cmd a1;Cmd a2;...`: one header, repeated in its subsystem (one controller frame)."""
        leaf = header.rsplit(":", 1)[1]
        return ";".join((header if i == 0 else leaf) + " " + a for i, a in enumerate(args))

    # -- protocol ------------------------------------------------------------------------------
    def connect(self) -> None:
        if self._ser is None:
            self._open()
        self._check_limits()

    def _check_limits(self) -> None:
        """acl3000: the rate and acceleration limits of Position and Rate mode must be the station's;
        act2000 cannot be asked, so they are written (docs/decisions.md, "ACUTROL")."""
        want = {}
        for f in FRAMES:
            g = self.station.gimbal(f)
            for mode in ("P", "R"):
                want[(f, mode, "Rate")] = g.max_rate / DEG
                want[(f, mode, "Acceleration")] = g.max_accel / DEG
        keys = list(want)
        if self.dialect == "act2000":
            self._exchange(";".join((":Limit:" if i == 0 else "") + f"{k[2]} {k[1]},{self.config.axes[k[0]]},"
                                    f"{want[k]:.6f}" for i, k in enumerate(keys)))
        else:
            message = ";".join((":Limit:" if i == 0 else "") + f"{k[2]}? {k[1]},{self.config.axes[k[0]]}"
                               for i, k in enumerate(keys))
            got = [self._number(a, "limit") for a in self._answers(message, len(keys))]
            for k, have in zip(keys, got):
                if abs(have - want[k]) > LIMIT_RTOL * max(abs(want[k]), 1e-9):
                    unit = "deg/s" if k[2] == "Rate" else "deg/s^2"
                    raise DriverFault(
                        f"acutrol {self.config.port}: the controller's {k[2].lower()} limit of "
                        f"{'position' if k[1] == 'P' else 'rate'} mode on the {k[0]} axis ({self.config.axes[k[0]]}) "
                        f"is {have:g} {unit}, the station file's {want[k]:g} {unit} (station.table.frames.{k[0]}."
                        f"{'max_rate' if k[2] == 'Rate' else 'max_accel'}); nothing was moved")
        for f in FRAMES:
            self._p_rate[f] = want[(f, "P", "Rate")]

    def enable(self) -> None:
        axes = [str(self.config.axes[f]) for f in FRAMES]
        self._exchange(":Interlock:Reset")
        self._exchange(self._chain(":Interlock:Close", axes))
        if self.dialect == "acl3000":
            states = self._answers(";".join(f":Interlock? {a}" for a in axes), 3)
            bad = [f"{f} axis ({a}) {s}" for f, a, s in zip(FRAMES, axes, states) if s.lower() != "close"]
        else:
            words = self._ecp_words()
            bad = [f"{f} axis ({a}) not servoed" for f, a, (_, w) in zip(FRAMES, axes, words)
                   if not w >> st.ECP_PA_ACK & 1]
        if bad:
            raise DriverFault(f"acutrol {self.config.port}: interlock close failed: {', '.join(bad)}")
        self._forget()

    def _ecp_words(self) -> list[tuple[int, int]]:
        answers = self._answers(self._chain(":Status:ECP", [f"{self.config.axes[f]},3" for f in FRAMES]), 3)
        out = []
        for a in answers:
            mode, _, word = a.partition(",")
            try:
                out.append((int(mode), int(word)))
            except ValueError:
                raise DriverFault(f"acutrol {self.config.port}: unreadable ECP status {a!r}") from None
        return out

    def _rate_mode(self) -> str:
        return "Rate" if self.dialect == "acl3000" else "RRate"

    def _to_position_mode(self, frame: str) -> list[str]:
        """Commands that put the axis in Position mode with its rate demand at zero first."""
        a = self._axis_of(frame)
        if self._mode[frame] == "Position":
            return []
        if self._mode[frame] in ("Rate", "RRate"):
            self._exchange(f":Demand:Rate {a},0")
            self._wait_rest(frame)
        return [f":Mode:Position {a}"]

    def _wait_rest(self, frame: str) -> None:
        a = self._axis_of(frame)
        g = self.station.gimbal(frame)
        deadline = time.monotonic() + g.max_rate / g.max_accel + 2 * self.config.timeout + 1.0
        read = f":Read:Rate? {a}" if self.dialect == "acl3000" else f":Read:Rate {a}"
        while abs(self._number(self._exchange(read), "rate")) > RATE_AT_REST:
            if time.monotonic() > deadline:
                raise DriverFault(f"acutrol {self.config.port}: the {frame} axis ({a}) did not come to rest "
                                  "after its rate demand was set to zero")
            time.sleep(0.02)

    def move_to(self, frame: str, angle: float, rate: float | None = None) -> None:
        self._move(frame, angle / DEG, rate, relative=False)

    def move_by(self, frame: str, delta: float, rate: float | None = None) -> None:
        self._move(frame, delta / DEG, rate, relative=True)

    def _move(self, frame: str, value_deg: float, rate: float | None, relative: bool) -> None:
        a = self._axis_of(frame)
        g = self.station.gimbal(frame)
        cmds = self._to_position_mode(frame)
        want_rate = g.max_rate / DEG if rate is None else rate / DEG
        if self._p_rate[frame] is None or abs(self._p_rate[frame] - want_rate) > 1e-9:
            cmds.insert(0, f":Limit:Rate P,{a},{want_rate:.6f}")
        base = self._setpoint_deg[frame]
        self._setpoint_deg[frame] = None  # unknown until this message is confirmed
        if relative and base is None and self.dialect == "acl3000":
            self._p_rate[frame] = None
            try:
                self._exchange(";".join(cmds + [f":Demand:Deltaposition {a},{format_number(value_deg)}"]),
                               repeatable=False)
            except NoReply as e:
                raise DriverFault(f"acutrol {self.config.port}: the relative move of the {frame} axis ({a}): {e}; "
                                  "not re-sent: the controller may have carried it out") from None
            self._mode[frame], self._p_rate[frame] = "Position", want_rate
            # The setpoint the step landed on, so that the next step is an absolute demand again.
            self._setpoint_deg[frame] = self._number(self._exchange(f":Demand:Position? {a}"), "position demand")
            return
        if relative and base is None:  # act2000: no Deltaposition; from the position read back
            base = self._number(self._exchange(f":Read:Position {a}"), "position")
        target = base + value_deg if relative else value_deg
        self._p_rate[frame] = None
        self._exchange(";".join(cmds + [f":Demand:Position {a},{format_number(target)}"]))
        self._mode[frame], self._p_rate[frame], self._setpoint_deg[frame] = "Position", want_rate, target

    def rotate(self, frame: str, rate: float) -> None:
        """Rate mode: the axis turns at `rate` (rad/s) until told otherwise (stop or a move)."""
        a = self._axis_of(frame)
        cmds = [] if self._mode[frame] == self._rate_mode() else [f":Mode:{self._rate_mode()} {a}"]
        self._setpoint_deg[frame] = None
        self._exchange(";".join(cmds + [f":Demand:Rate {a},{rate / DEG:.6f}"]))
        self._mode[frame] = self._rate_mode()

    def brake(self, frame: str) -> None:
        """The rate demand to zero: the rate-zero hold. The axis stays in its rate mode (Rate, on
        act2000 RRate) and its rate profile completes at rest; the next move takes it to Position mode
        (`_to_position_mode`: the rate is zero already, the axis at rest, then :Mode:Position)."""
        a = self._axis_of(frame)
        self._setpoint_deg[frame] = None
        self._exchange(f":Demand:Rate {a},0")

    def status(self) -> TableStatus:
        axes = [str(self.config.axes[f]) for f in FRAMES]
        if self.dialect == "acl3000":
            msg = (self._chain(":Read:Position?", axes) + ";:Status:CSR? SI;"
                   + ";".join(f"CSR? A{a}DYN" for a in axes) + ";" + ";".join(f":Interlock? {a}" for a in axes))
            r = self._answers(msg, 10)
            pos = {f: self._number(r[i], "position") * DEG for i, f in enumerate(FRAMES)}
            si = int(self._number(r[3], "SI status"))
            dyn = [int(self._number(x, "DYN status")) for x in r[4:7]]
            closed = [x.lower() == "close" for x in r[7:10]]
            # An axis the driver put in Position mode is done when its position profile is; any other
            # (never moved, or held at zero rate) when either profile is.
            done = [bool(d >> st.DYN_POSITION_PROFILE_COMPLETE & 1) or
                    (self._mode[f] != "Position" and bool(d >> st.DYN_RATE_PROFILE_COMPLETE & 1))
                    for f, d in zip(FRAMES, dyn)]
            faulted = [f for f, a in zip(FRAMES, axes) if any(st.si_axis_bits(si, int(a))) or
                       r[7 + FRAMES.index(f)].lower() == "fault"]
            reasons = []
            for f in faulted:
                a = self.config.axes[f]
                intlk, swflt = (int(self._number(x, "status")) for x in
                                self._answers(f":Status:CSR? A{a}INTLK;CSR? A{a}SWFLT", 2))
                reasons.append(st.fault_text(f, a, intlk, swflt))
        else:
            r = self._answers(self._chain(":Read:Position", axes), 3)
            pos = {f: self._number(r[i], "position") * DEG for i, f in enumerate(FRAMES)}
            words = self._ecp_words()
            closed = [bool(w >> st.ECP_PA_ACK & 1) for _, w in words]
            done = [bool(w >> st.ECP_PROFILE_COMPLETE & 1) for _, w in words]
            fault_mask = sum(1 << b for b in st.ECP_FAULT_BITS) & ~(1 << 21)
            faulted = [f for f, (_, w) in zip(FRAMES, words) if w & fault_mask]
            reasons = [st.ecp_fault_text(f, self.config.axes[f], words[FRAMES.index(f)][1]) for f in faulted]
        in_pos = {}
        for i, f in enumerate(FRAMES):
            sp = self._setpoint_deg[f]
            tol = self.station.gimbal(f).setpoint_tolerance(0.0) / DEG
            settled = sp is None or abs(pos[f] / DEG - sp) <= tol
            in_pos[f] = done[i] and settled
        if faulted:
            self._forget()
        return TableStatus(pos, in_pos, all(closed), bool(faulted), "; ".join(reasons),
                           not all(in_pos.values()))

    def _forget(self) -> None:
        self._setpoint_deg = dict.fromkeys(FRAMES)
        self._mode = dict.fromkeys(FRAMES)

    def _safe_message(self) -> str:
        axes = [str(self.config.axes[f]) for f in FRAMES]
        if self.dialect == "acl3000":
            # the rate demands to zero first: the controller refuses to leave a rate mode with a rate
            # demanded (an axis turning in a rate segment), and a zero demand is taken in any mode
            return self._chain(":Demand:Rate", [f"{a},0" for a in axes]) + ";" + self._chain(":Mode:Off", axes)
        return self._chain(":Demand:Rate", [f"{a},0" for a in axes]) + ";:" + self._chain("Mode:RRate", axes)

    def stop(self) -> None:
        """The rate-zero hold on every axis in one message (one controller frame)."""
        self._forget()
        self._exchange(self._safe_message())
        mode = "Off" if self.dialect == "acl3000" else "RRate"
        self._mode = dict.fromkeys(FRAMES, mode)

    def hold(self) -> None:
        self.stop()

    def disable(self) -> None:
        self._forget()
        self._exchange(self._chain(":Interlock:Open", [str(self.config.axes[f]) for f in FRAMES]))

    def reopen(self) -> None:
        """Close the link: the next message opens it again (a socket: a new connection)."""
        self._close_line()

    def close(self) -> None:
        self._close_line()
        if self._recorder is not None:
            self._recorder.close()


register_hardware_driver("table", "acutrol", AcutrolTable, AcutrolConfig)
