"""A turntable controller on an ASCII command line (SCPI / Acutrol style) through a pyserial URL.

Station settings (`table:` section; the templates are documented in docs/stations.md):

    table:
      driver: scpi
      port: socket://127.0.0.1:5025   # pyserial URL or device path; env TILTLAB_TABLE_PORT overrides it
      baud: 115200                    # serial devices only
      timeout: 0.5 s                  # per reply
      retries: 1                      # further attempts before faulting (docs/stations.md: per command kind)
      axes: {outer: 1, middle: 2, inner: 3}
      commands:                       # Python format templates; these are the defaults
        mode_position: ":M:P {axis}"
        move_to: ":D:P {axis},{deg:.7f}"
        move_by: ":D:I {axis},{deg:.7f}"
        rate: ":L:R {axis},{rate:.6f}"     # 0 = the frame's max_rate
        mode_rate: ":M:R {axis}"            # rate mode (`rotate`)
        rate_demand: ":D:R {axis},{rate:.6f}"  # deg/s, signed; 0 brakes the axis to rest
        position: ":R:P? {axis}"            # reply: degrees
        status: ":R:S? {axis}"              # reply: an integer of status bits
        interlock: ":R:I?"                  # reply: 1 closed (ok), 0 open
        fault_reason: ":R:F?"               # reply: quoted text
        enable: ":I:C {axis}"
        disable: ":I:O {axis}"
        stop: ":A {axis}"
        hold: ":H {axis}"
        clear_fault: ":C:F"
        error: ":SYST:ERR?"                 # reply: code,"message"; 0 = no error
      status_bits: {enabled: 0, in_position: 1, fault: 2, moving: 3}

Every set command travels with the error query in one line (`cmd;:SYST:ERR?`), so each command is
one round trip and a non-zero error names the command that caused it; the driver raises DriverFault
with both and sends nothing after a refused command. The status of all frames is one compound query per scan.
Replies are matched to their lines (a late reply is owed and discarded when it comes), and a step is
sent as an absolute target whenever the setpoint is known, so that no command that moves the table is
ever carried out twice by a retry (docs/stations.md, "SCPI turntable", has the rule per command kind).
"""

from __future__ import annotations

import math
import os
import re
import string
import time
from dataclasses import dataclass

from tiltlab.drivers.factory import register_hardware_driver
from tiltlab.drivers.serial_line import LineTable, NoReply, axis_numbers, line_settings
from tiltlab.engine.core.devices import DriverFault, LinkLost, TableStatus
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import Settings, Station

ENV_PORT = "TILTLAB_TABLE_PORT"
DEG = math.pi / 180.0

DEFAULT_COMMANDS = {
    "mode_position": ":M:P {axis}",
    "move_to": ":D:P {axis},{deg:.7f}",
    "move_by": ":D:I {axis},{deg:.7f}",
    "rate": ":L:R {axis},{rate:.6f}",
    "mode_rate": ":M:R {axis}",
    "rate_demand": ":D:R {axis},{rate:.6f}",
    "position": ":R:P? {axis}",
    "status": ":R:S? {axis}",
    "interlock": ":R:I?",
    "fault_reason": ":R:F?",
    "enable": ":I:C {axis}",
    "disable": ":I:O {axis}",
    "stop": ":A {axis}",
    "hold": ":H {axis}",
    "clear_fault": ":C:F",
    "error": ":SYST:ERR?",
}
FIELDS = {k: {"axis"} for k in DEFAULT_COMMANDS}
FIELDS.update(move_to={"axis", "deg"}, move_by={"axis", "deg"}, rate={"axis", "rate"},
              rate_demand={"axis", "rate"}, interlock=set(),
              fault_reason=set(), clear_fault=set(), error=set())
BIT_NAMES = ("enabled", "in_position", "fault", "moving")


@dataclass(frozen=True)
class ScpiConfig:
    port: str
    baud: int
    timeout: float
    retries: int
    axes: dict[str, int]
    commands: dict[str, str]
    bits: dict[str, int]

    @classmethod
    def from_settings(cls, s: Settings) -> "ScpiConfig":
        port = s.string("port", "socket://127.0.0.1:5025")
        baud, timeout, retries = line_settings(s)
        axes = axis_numbers(s)
        cs = s.section("commands")
        commands = {}
        for key, default in DEFAULT_COMMANDS.items():
            commands[key] = cs.string(key, default)
            _check_template(cs, key, commands[key])
        cs.done()
        bs = s.section("status_bits")
        bits = {name: bs.number(name, i, integer=True) for i, name in enumerate(BIT_NAMES)}
        bs.done()
        return cls(os.environ.get(ENV_PORT) or port, baud, timeout, retries, axes, commands, bits)


MAX_FIELD_WIDTH = 64  # characters of one formatted field; a command line is short
MAX_FIELD_PRECISION = 17  # digits after the point: a float64 has no more
# Python's format-spec mini-language: [[fill]align][sign][z][#][0][width][grouping][.precision][type]
_SPEC = re.compile(r"(?:.?[<>=^])?[-+ ]?z?#?0?(?P<width>\d*)[,_]?(?:\.(?P<precision>\d+))?[a-zA-Z%]?", re.S)


def _bad_format_spec(template: str) -> str | None:
    """What is wrong with a field's format spec (nested, unreadable, too wide or too precise), or None."""
    for _, name, spec, _ in string.Formatter().parse(template):
        if name is None or not spec:
            continue
        if "{" in spec or "}" in spec:
            return f"a nested field in the format of {{{name}}}"
        m = _SPEC.fullmatch(spec)
        if m is None:
            return f"the format {spec[:40]!r} of {{{name}}} is not a number format"
        for part, limit in (("width", MAX_FIELD_WIDTH), ("precision", MAX_FIELD_PRECISION)):
            digits = m[part] or "0"
            if len(digits) > 6 or int(digits) > limit:  # (a long run of digits is not even read as a number)
                shown = f"{int(digits):,}" if len(digits) <= 12 else f"of {len(digits):,} digits"
                return f"the {part} {shown} of {{{name}}} is above {limit}"
    return None


def _check_template(s: Settings, key: str, template: str) -> None:
    try:
        names = {f for _, f, _, _ in string.Formatter().parse(template) if f is not None}
    except ValueError as e:
        raise s.error(key, "E206", f"{s.where}.{key}: bad template {template!r}: {e}") from None
    unknown = names - FIELDS[key]
    if unknown:
        raise s.error(key, "E206", f"{s.where}.{key}: unknown field {{{sorted(unknown)[0]}}} in {template!r}",
                      f"this command may use {', '.join('{' + f + '}' for f in sorted(FIELDS[key])) or 'no fields'}")
    if ";" in template or "\n" in template:
        raise s.error(key, "E206", f"{s.where}.{key}: one command per template (no ';' or newline)")
    bad = _bad_format_spec(template)
    if bad is not None:  # before the trial format below: `{deg:>2000000000}` would allocate 2 GB
        raise s.error(key, "E206", f"{s.where}.{key}: {bad} in {template[:80]!r}",
                      f"a field's width is at most {MAX_FIELD_WIDTH} and its precision at most {MAX_FIELD_PRECISION}, "
                      "e.g. {deg:.6f}")
    try:
        template.format(axis=1, deg=1.0, rate=1.0)
    except (ValueError, IndexError, KeyError) as e:
        raise s.error(key, "E206", f"{s.where}.{key}: bad template {template!r}: {e}") from None


def split_reply(line: str) -> list[str]:
    """Split a compound reply at ';' outside double quotes."""
    out, cur, quoted = [], [], False
    for ch in line:
        if ch == '"':
            quoted = not quoted
        if ch == ";" and not quoted:
            out.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur).strip())
    return out


class ScpiTable(LineTable):
    """engine.core.devices.Turntable on an ASCII command line (see the module docstring)."""

    name = "scpi"
    config_type = ScpiConfig

    def __init__(self, station: Station, clock=None, config: ScpiConfig | None = None):
        super().__init__(station, clock, config)
        self._owed: list[float] = []  # deadlines of replies still to come for lines that timed out
        self.reconnects = 0  # openings of the line after the first
        self._opened = False
        self.stray_bytes = 0  # bytes of replies that matched no request
        self.last_error = ""

    # -- line ----------------------------------------------------------------------------------
    # The controller answers the lines in the order they came, one reply line per line with a
    # query. A reply that comes after its timeout still comes, on a serial line even after the port
    # was reopened; the driver keeps count of such owed replies and discards them when they arrive,
    # so that every later reply stays matched to its own request instead of being shifted by one.

    @property
    def _is_socket(self) -> bool:
        return self.config.port.startswith("socket://")

    def _open(self):
        import serial  # start-up: pyserial only when a line opens

        # A short read timeout set once: changing it per read would reconfigure a tty every time.
        self._ser = serial.serial_for_url(self.config.port, baudrate=self.config.baud,
                                          timeout=min(self.config.timeout, 0.02))
        self.reconnects += self._opened
        self._opened = True
        if self._is_socket:
            self._owed = []  # a new connection carries no reply of the old one
        self._flush_input()

    def _flush_input(self) -> None:
        try:
            self._ser.reset_input_buffer()
        except Exception:  # noqa: BLE001 - not every pyserial backend can
            pass
        self._buf = b""

    def _readline(self, deadline: float) -> bytes:
        while b"\n" not in self._buf:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no reply within {self.config.timeout:g} s")
            chunk = self._ser.read(max(1, self._ser.in_waiting))
            if chunk:
                self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.rstrip(b"\r")

    def _settle(self) -> None:
        """Before a new line is sent: take the owed replies of earlier lines as they arrive (each
        until its deadline, one more timeout after its own), then drop whatever else has arrived."""
        while self._owed:
            try:
                self._readline(self._owed[0])
                self.late_replies += 1
                self._owed.pop(0)
            except TimeoutError:
                self._owed = [d for d in self._owed if d > time.monotonic()]
        stale = len(self._buf) + (self._ser.in_waiting or 0)
        if stale:
            self.stray_bytes += stale
            self._flush_input()

    def _reply(self, n_replies: int, deadline: float) -> list[str]:
        """The next reply line with n_replies parts; a line of another shape is a stray reply of an
        earlier request and is skipped."""
        while True:
            parts = split_reply(self._readline(deadline).decode("ascii", "replace"))
            if len(parts) == n_replies:
                return parts
            self.stray_bytes += len(";".join(parts)) + 1

    def _exchange(self, line: str, n_replies: int, repeatable: bool = True) -> list[str]:
        """Send one line and return its reply. A line with no reply yet is sent again only when
        `repeatable` (a second copy leaves the controller as one would); otherwise the driver waits
        one more timeout for the reply, which says what happened, and raises NoReply without it."""
        import serial  # start-up: pyserial only when a line opens

        err = ""
        for attempt in range(self.config.retries + 1):
            sent = False
            try:
                if self._ser is None:
                    self._open()
                if attempt == 0:
                    self._settle()
                self._ser.write(line.encode("ascii") + b"\n")
                sent = True
                self.round_trips += 1
                if n_replies == 0:
                    return []
                try:
                    return self._reply(n_replies, time.monotonic() + self.config.timeout)
                except TimeoutError:
                    if repeatable:
                        raise
                    try:  # the reply of a command not to be repeated is worth one more timeout
                        return self._reply(n_replies, time.monotonic() + self.config.timeout)
                    except TimeoutError:
                        self._owed.append(time.monotonic() + self.config.timeout)
                        raise NoReply(f"no reply within {2 * self.config.timeout:g} s") from None
            except (NoReply, DriverFault):
                raise
            except TimeoutError as e:
                # The line stays open: the late reply, if it comes, is this line's and is owed.
                err = f"TimeoutError: {e}"
                self.last_error = err
                self._owed.append(time.monotonic() + self.config.timeout)
            except (serial.SerialException, OSError, ValueError) as e:
                self.last_error = f"{type(e).__name__}: {e}"
                err = self._line_lost(e, sent, repeatable, attempt)
        raise LinkLost(f"scpi table {self.config.port} stopped answering ({line!r}; "
                       f"{self.config.retries + 1} attempts, timeout {self.config.timeout:g} s): {err}")

    def _cmd(self, key: str, **fields) -> str:
        return self.config.commands[key].format(**fields)

    def _set(self, commands: list[str], repeatable: bool = True) -> None:
        """Run set commands one at a time, each with the error query in the same line, and stop at
        the first that fails (later commands of a move must not run after a refused one). With
        `repeatable` False the last command is not safe to send twice (a step from an unknown setpoint)."""
        err_q = self.config.commands["error"]
        for i, cmd in enumerate(commands):
            once = not repeatable and i == len(commands) - 1
            try:
                reply = self._exchange(f"{cmd};{err_q}", 1, repeatable=not once)[0]
            except NoReply as e:
                raise DriverFault(
                    f"scpi table {self.config.port}: {cmd!r}: {e}; not re-sent: the controller may have "
                    "carried it out, and with its setpoint unknown the step cannot be sent as an "
                    "absolute target") from None
            code_text, _, msg = reply.partition(",")
            try:
                code = int(code_text)
            except ValueError:
                raise DriverFault(f"scpi table {self.config.port}: {cmd!r}: unreadable error reply {reply!r}") from None
            if code != 0:
                self._drain_errors()
                raise DriverFault(f"scpi table {self.config.port}: {cmd!r} failed: {code},{msg}")

    def _drain_errors(self) -> None:
        for _ in range(10):
            try:
                reply = self._exchange(self.config.commands["error"], 1)[0]
            except DriverFault:
                return
            if reply.startswith("0"):
                return

    # -- protocol ------------------------------------------------------------------------------
    def connect(self) -> None:
        self.status()

    def _all(self, key: str) -> None:
        self._set([self._cmd(key, axis=self.config.axes[f]) for f in FRAMES])

    def enable(self) -> None:
        self._all("enable")

    def disable(self) -> None:
        self._forget_setpoints()
        self._all("disable")

    def stop(self) -> None:
        self._forget_setpoints()
        self._all("stop")

    def hold(self) -> None:
        self._forget_setpoints()
        self._all("hold")

    def clear_fault(self) -> None:
        self._forget_setpoints()
        self._set([self._cmd("clear_fault")])

    def move_to(self, frame: str, angle: float, rate: float | None = None) -> None:
        self._move(frame, "move_to", angle, rate)

    def move_by(self, frame: str, delta: float, rate: float | None = None) -> None:
        self._move(frame, "move_by", delta, rate)

    def _move(self, frame: str, key: str, value: float, rate: float | None) -> None:
        """As the Modbus driver: a step from a known setpoint (the driver commanded the frame's
        target since connecting; no stop, hold, disable, clear or fault since) is sent as the
        absolute target, which is safe to send twice; from an unknown setpoint as the increment
        (`move_by`), which is never sent twice."""
        a = self._axis_of(frame)
        base = self._setpoint_deg[frame]
        self._setpoint_deg[frame] = None  # unknown until this command is confirmed
        rate_cmd = self._cmd("rate", axis=a, rate=0.0 if rate is None else rate / DEG)
        if key == "move_to" or base is not None:
            target = value / DEG if key == "move_to" else base + value / DEG
            self._set([rate_cmd, self._cmd("mode_position", axis=a), self._cmd("move_to", axis=a, deg=target)])
            self._setpoint_deg[frame] = target
            return
        self._set([rate_cmd, self._cmd("mode_position", axis=a), self._cmd("move_by", axis=a, deg=value / DEG)],
                  repeatable=False)

    def rotate(self, frame: str, rate: float) -> None:
        """Rate mode, then the rate demand (deg/s, signed); both safe to send twice."""
        a = self._axis_of(frame)
        self._setpoint_deg[frame] = None
        self._set([self._cmd("mode_rate", axis=a), self._cmd("rate_demand", axis=a, rate=rate / DEG)])

    def brake(self, frame: str) -> None:
        """The rate demand to zero: the axis brakes to rest and holds there (still in rate mode; the
        next move puts it in position mode)."""
        a = self._axis_of(frame)
        self._setpoint_deg[frame] = None
        self._set([self._cmd("rate_demand", axis=a, rate=0.0)])

    def _forget_setpoints(self) -> None:
        self._setpoint_deg = dict.fromkeys(FRAMES)

    def status(self) -> TableStatus:
        c = self.config
        queries = [self._cmd("position", axis=c.axes[f]) for f in FRAMES]
        queries += [self._cmd("status", axis=c.axes[f]) for f in FRAMES]
        queries.append(self._cmd("interlock"))
        replies = self._exchange(";".join(queries), len(queries))
        try:
            positions = {f: float(replies[i]) * DEG for i, f in enumerate(FRAMES)}
            words = [int(replies[3 + i]) for i in range(3)]
            interlock = int(replies[6])
        except ValueError:
            raise DriverFault(f"scpi table {c.port}: unreadable status reply {';'.join(replies)!r} to {';'.join(queries)!r}") from None

        def bit(w, name):
            return bool((w >> c.bits[name]) & 1)

        faulted = (["interlock open"] if interlock == 0 else []) + [
            f"{f} axis {c.axes[f]}" for i, f in enumerate(FRAMES) if bit(words[i], "fault")]
        fault = bool(faulted)
        reason = ""
        if fault:
            # Any axis's fault bit (or the open interlock) faults the table, as any frame's does on Modbus.
            self._forget_setpoints()
            reason = self._exchange(self._cmd("fault_reason"), 1)[0].strip('"') or (
                f"fault bit set ({', '.join(faulted)})" if faulted[0] != "interlock open" else "interlock open")
        return TableStatus(positions, {f: bit(words[i], "in_position") for i, f in enumerate(FRAMES)},
                           all(bit(w, "enabled") for w in words), fault, reason,
                           any(bit(w, "moving") for w in words))

    def reopen(self) -> None:
        """Close the line: the next command opens it again (a socket: a new connection; a device:
        the port reopened, its input flushed, the replies still owed waited for as ever)."""
        self._close_line()

    def close(self) -> None:
        self._close_line()


register_hardware_driver("table", "scpi", ScpiTable, ScpiConfig)
