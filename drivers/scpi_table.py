"""A turntable controller on an ASCII command line (SCPI / Acutrol style) through a pyserial URL.

Station settings (`table:` section; the templates are documented in docs/stations.md):

    table:
      driver: scpi
      port: socket://127.0.0.1:5025   # pyserial URL or device path; env TILTLAB_TABLE_PORT overrides it
      baud: 115200                    # serial devices only
      timeout: 0.5 s                  # per reply
      retries: 1                      # further attempts (after reopening the line) before faulting
      axes: {outer: 1, middle: 2, inner: 3}
      commands:                       # Python format templates; these are the defaults
        mode_position: ":M:P {axis}"
        move_to: ":D:P {axis},{deg:.7f}"
        move_by: ":D:I {axis},{deg:.7f}"
        rate: ":L:R {axis},{rate:.6f}"     # 0 = the frame's max_rate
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
"""

from __future__ import annotations

import math
import os
import string
import time
from dataclasses import dataclass

from ..engine import units as u
from ..engine.model import FRAMES
from ..engine.station import Settings, Station
from .protocols import DriverFault, TableStatus

ENV_PORT = "TILTLAB_TABLE_PORT"
DEG = math.pi / 180.0

DEFAULT_COMMANDS = {
    "mode_position": ":M:P {axis}",
    "move_to": ":D:P {axis},{deg:.7f}",
    "move_by": ":D:I {axis},{deg:.7f}",
    "rate": ":L:R {axis},{rate:.6f}",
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
FIELDS.update(move_to={"axis", "deg"}, move_by={"axis", "deg"}, rate={"axis", "rate"}, interlock=set(),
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
        baud = s.number("baud", 115200, integer=True)
        timeout = s.quantity("timeout", u.TIME, "0.5 s")
        retries = s.number("retries", 1, integer=True)
        if timeout <= 0 or retries < 0:
            raise s.error("timeout" if timeout <= 0 else "retries", "E206", f"{s.where}: timeout must be positive, retries >= 0")
        ax = s.section("axes")
        axes = {name: ax.number(name, i + 1, integer=True) for i, name in enumerate(FRAMES)}
        ax.done()
        if len(set(axes.values())) != 3:
            raise ax.error(None, "E206", f"{ax.where}: each frame needs its own axis number")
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


class ScpiTable:
    """drivers.protocols.Turntable on an ASCII command line (see the module docstring)."""

    name = "scpi"

    def __init__(self, station: Station, clock=None, config: ScpiConfig | None = None):
        self.station = station
        self.clock = clock
        self.config = config or ScpiConfig.from_settings(station.table)
        self._ser = None
        self._buf = b""
        self.round_trips = 0
        self.last_error = ""

    # -- line ----------------------------------------------------------------------------------
    def _open(self):
        import serial

        # A short read timeout set once: changing it per read would reconfigure a tty every time.
        self._ser = serial.serial_for_url(self.config.port, baudrate=self.config.baud,
                                          timeout=min(self.config.timeout, 0.02))
        self._buf = b""

    def _close_line(self):
        try:
            if self._ser is not None:
                self._ser.close()
        except Exception:  # noqa: BLE001 - closing a dead line may fail in any way
            pass
        self._ser = None

    def _readline(self) -> bytes:
        deadline = time.monotonic() + self.config.timeout
        while b"\n" not in self._buf:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no reply within {self.config.timeout:g} s")
            chunk = self._ser.read(max(1, self._ser.in_waiting))
            if chunk:
                self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.rstrip(b"\r")

    def _exchange(self, line: str, n_replies: int) -> list[str]:
        """Send one line, read its reply; reopen and retry on a lost line; DriverFault at the end."""
        import serial

        err = ""
        for attempt in range(self.config.retries + 1):
            try:
                if self._ser is None:
                    self._open()
                self._ser.write(line.encode("ascii") + b"\n")
                self.round_trips += 1
                if n_replies == 0:
                    return []
                parts = split_reply(self._readline().decode("ascii", "replace"))
                if len(parts) != n_replies:
                    raise DriverFault(f"scpi table {self.config.port}: {line!r} got {len(parts)} replies, expected {n_replies}: {';'.join(parts)!r}")
                return parts
            except DriverFault:
                raise
            except (serial.SerialException, OSError, TimeoutError, ValueError) as e:
                err = f"{type(e).__name__}: {e}"
                self.last_error = err
                self._close_line()
                if attempt < self.config.retries:
                    time.sleep(0.02)
        raise DriverFault(f"scpi table {self.config.port} stopped answering ({line!r}; "
                          f"{self.config.retries + 1} attempts, timeout {self.config.timeout:g} s): {err}")

    def _cmd(self, key: str, **fields) -> str:
        return self.config.commands[key].format(**fields)

    def _set(self, commands: list[str]) -> None:
        """Run set commands one at a time, each with the error query in the same line, and stop at
        the first that fails (later commands of a move must not run after a refused one)."""
        err_q = self.config.commands["error"]
        for cmd in commands:
            reply = self._exchange(f"{cmd};{err_q}", 1)[0]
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

    def _axis(self, frame: str) -> int:
        if frame not in self.config.axes:
            raise ValueError(f"unknown frame {frame!r}")
        return self.config.axes[frame]

    # -- protocol ------------------------------------------------------------------------------
    def connect(self) -> None:
        self.status()

    def _all(self, key: str) -> None:
        self._set([self._cmd(key, axis=self.config.axes[f]) for f in FRAMES])

    def enable(self) -> None:
        self._all("enable")

    def disable(self) -> None:
        self._all("disable")

    def stop(self) -> None:
        self._all("stop")

    def hold(self) -> None:
        self._all("hold")

    def clear_fault(self) -> None:
        self._set([self._cmd("clear_fault")])

    def move_to(self, frame: str, angle: float, rate: float | None = None) -> None:
        self._move(frame, "move_to", angle, rate)

    def move_by(self, frame: str, delta: float, rate: float | None = None) -> None:
        self._move(frame, "move_by", delta, rate)

    def _move(self, frame: str, key: str, value: float, rate: float | None) -> None:
        a = self._axis(frame)
        self._set([self._cmd("rate", axis=a, rate=0.0 if rate is None else rate / DEG),
                   self._cmd("mode_position", axis=a),
                   self._cmd(key, axis=a, deg=value / DEG)])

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

        fault = interlock == 0 or any(bit(w, "fault") for w in words)
        reason = ""
        if fault:
            reason = self._exchange(self._cmd("fault_reason"), 1)[0].strip('"') or (
                "interlock open" if interlock == 0 else "fault bit set")
        return TableStatus(positions, {f: bit(words[i], "in_position") for i, f in enumerate(FRAMES)},
                           all(bit(w, "enabled") for w in words), fault, reason,
                           any(bit(w, "moving") for w in words))

    def close(self) -> None:
        self._close_line()


def _validate(station: Station) -> None:
    from .modbus_table import _validate_sim_sections

    ScpiConfig.from_settings(station.table)
    _validate_sim_sections(station)


def _factory(station: Station, clock, seed: int = 0) -> ScpiTable:
    return ScpiTable(station, clock)


def _register() -> None:
    from .factory import register_table_driver

    register_table_driver("scpi", _factory, _validate)


_register()
