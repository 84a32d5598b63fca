"""A turntable controller on Modbus TCP or RTU (pymodbus 3.x), register map from the station file.

Station settings (`table:` section; docs/stations.md, "Hardware drivers", has the whole map):

    table:
      driver: modbus
      transport: tcp            # tcp | rtu
      host: 127.0.0.1           # tcp only
      port: 5020                # tcp: the TCP port; rtu: the serial device. Env TILTLAB_TABLE_PORT overrides.
      baud: 115200              # rtu only
      device_id: 1
      timeout: 0.25 s           # per request
      retries: 2                # further attempts (with a reconnect) before the driver faults
      registers:                # all optional; these are the defaults
        word_order: big         # big: high word first (ABCD); little: low word first (CDAB)
        command: 0              # global command word (1 enable, 2 disable, 3 stop, 4 hold, 5 clear fault)
        status: 1               # global status word (bits below)
        fault_code: 2
        fault_text: 40          # 16 registers, ASCII, NUL padded: why the controller faulted
        bits: {enabled: 0, in_position: 1, fault: 2, moving: 3}
        frames:
          outer:  {setpoint: 10, rate: 12, command: 14, position: 16, status: 18}
          middle: {setpoint: 20, rate: 22, command: 24, position: 26, status: 28}
          inner:  {setpoint: 30, rate: 32, command: 34, position: 36, status: 38}

All registers are holding registers (function codes 3, 6, 16). Setpoint, rate and position are
float32 in degrees and deg/s (rate 0 = the frame's max_rate); per-frame commands are 1 move to the
setpoint, 2 move by the setpoint, 3 stop, 4 hold. The driver writes a frame's setpoint, rate and
command in one request when they are contiguous, so a move is one round trip, and reads only mapped
registers: one request per run of consecutive mapped registers holding the status fields (four with
the default map); the fault code and text only when a fault bit (global or any frame's) is set.

Requests use pymodbus >= 3.10 keywords (`device_id=`, keyword-only `count=`). A request that times
out or fails is retried after a reconnect, but only if a second copy of it is harmless: a step is
sent as an absolute target whenever the driver knows the frame's setpoint, and a step sent as an
increment (setpoint unknown) is never re-sent. When `retries` further attempts also fail the driver
raises LinkLost (a DriverFault) naming the controller and the last error, and the engine runs the safe
state, whose commands it tries again after `reopen()` while the link is down (docs/runtime.md).
"""

from __future__ import annotations

import logging
import math
import os
import struct
import time
from dataclasses import dataclass

from tiltlab.drivers.factory import register_hardware_driver
from tiltlab.engine.core.devices import DriverFault, LinkLost, TableStatus
from tiltlab.engine.lang import units as u
from tiltlab.engine.model import limits
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import Settings, Station

ENV_PORT = "TILTLAB_TABLE_PORT"
DEG = math.pi / 180.0

GLOBAL_ENABLE, GLOBAL_DISABLE, GLOBAL_STOP, GLOBAL_HOLD, GLOBAL_CLEAR = 1, 2, 3, 4, 5
FRAME_MOVE_TO, FRAME_MOVE_BY, FRAME_STOP, FRAME_HOLD = 1, 2, 3, 4
FAULT_TEXT_REGISTERS = 16
BIT_NAMES = ("enabled", "in_position", "fault", "moving")
FRAME_FIELDS = ("setpoint", "rate", "command", "position", "status")
FLOAT_FIELDS = ("setpoint", "rate", "position")
DEFAULT_FRAMES = {name: {"setpoint": 10 + 10 * i, "rate": 12 + 10 * i, "command": 14 + 10 * i,
                         "position": 16 + 10 * i, "status": 18 + 10 * i} for i, name in enumerate(FRAMES)}


@dataclass(frozen=True)
class RegisterMap:
    word_order: str
    command: int
    status: int
    fault_code: int
    fault_text: int
    bits: dict[str, int]
    frames: dict[str, dict[str, int]]

    @classmethod
    def default(cls) -> "RegisterMap":
        return cls("big", 0, 1, 2, 40, dict(zip(BIT_NAMES, range(4))), {k: dict(v) for k, v in DEFAULT_FRAMES.items()})

    @classmethod
    def from_settings(cls, s: Settings) -> "RegisterMap":
        d = cls.default()
        word_order = s.string("word_order", d.word_order, choices=("big", "little"))
        addr = {k: _address(s, k, getattr(d, k)) for k in ("command", "status", "fault_code", "fault_text")}
        bs = s.section("bits")
        bits = {}
        for name in BIT_NAMES:
            bits[name] = bs.number(name, d.bits[name], integer=True)
            if not 0 <= bits[name] <= 15:
                raise bs.error(name, "E206", f"{bs.where}.{name}: a bit of a 16-bit register is 0..15")
        bs.done()
        fs = s.section("frames")
        frames = {}
        for name in FRAMES:
            f = fs.section(name)
            frames[name] = {k: _address(f, k, d.frames[name][k]) for k in FRAME_FIELDS}
            f.done()
        fs.done()
        s.done()
        rmap = cls(word_order, addr["command"], addr["status"], addr["fault_code"], addr["fault_text"], bits, frames)
        clash = rmap.overlap()
        if clash:
            raise s.error(None, "E206", f"{s.where}: registers overlap: {clash}")
        return rmap

    def fields(self) -> list[tuple[str, int, int]]:
        """(name, address, width in registers) of every field."""
        out = [("command", self.command, 1), ("status", self.status, 1), ("fault_code", self.fault_code, 1),
               ("fault_text", self.fault_text, FAULT_TEXT_REGISTERS)]
        for name, f in self.frames.items():
            for k, a in f.items():
                out.append((f"{name}.{k}", a, 2 if k in FLOAT_FIELDS else 1))
        return out

    def overlap(self) -> str:
        used: dict[int, str] = {}
        for name, a, w in self.fields():
            for r in range(a, a + w):
                if r in used:
                    return f"{used[r]} and {name} share register {r}"
                used[r] = name
        return ""

    def span(self) -> tuple[int, int]:
        """First register and count that cover every field."""
        lo = min(a for _, a, _ in self.fields())
        hi = max(a + w for _, a, w in self.fields())
        return lo, hi - lo

    def blocks(self, names) -> list[tuple[int, int]]:
        """(address, count) of the fewest reads that cover the named fields and no register outside
        the map: runs of consecutive mapped registers, trimmed to the named fields, at most 125 each.
        Many PLCs answer exception 2 (illegal data address) for a register that is not in their map."""
        mapped = {r for _, a, w in self.fields() for r in range(a, a + w)}
        wanted = sorted({r for name, a, w in self.fields() if name in names for r in range(a, a + w)})
        out: list[tuple[int, int]] = []
        for r in wanted:
            if out:
                a, n = out[-1]
                # Extend the last block across mapped registers only (a write field between two read
                # fields is readable: all fields are holding registers).
                if n < 125 and all(x in mapped for x in range(a + n, r + 1)) and r - a < 125:
                    out[-1] = (a, r - a + 1)
                    continue
            out.append((r, 1))
        return out

    def status_fields(self) -> list[str]:
        """What one status read needs each scan: the global status word and each frame's position and status."""
        return ["status"] + [f"{name}.{k}" for name in self.frames for k in ("position", "status")]

    # -- value coding (shared with the emulator) ------------------------------------------------
    def float_to_regs(self, value: float) -> list[int]:
        hi, lo = struct.unpack(">HH", struct.pack(">f", value))
        return [hi, lo] if self.word_order == "big" else [lo, hi]

    def regs_to_float(self, regs) -> float:
        a, b = int(regs[0]), int(regs[1])
        hi, lo = (a, b) if self.word_order == "big" else (b, a)
        return struct.unpack(">f", struct.pack(">HH", hi, lo))[0]

    def bits_word(self, **flags: bool) -> int:
        return sum(1 << self.bits[k] for k, v in flags.items() if v)

    def bit(self, word: int, name: str) -> bool:
        return bool((int(word) >> self.bits[name]) & 1)


_FUNCTION_CODES = {"read_holding_registers": 3, "write_register": 6, "write_registers": 16}


class _NoReply(Exception):
    """A request that is not safe to repeat was sent and got no reply: it may have been carried out."""


def _f32(x: float) -> float:
    """x as float32 carries it (the registers' precision)."""
    return struct.unpack(">f", struct.pack(">f", x))[0]


def text_to_regs(text: str, n: int = FAULT_TEXT_REGISTERS) -> list[int]:
    raw = text.encode("ascii", "replace")[: 2 * n].ljust(2 * n, b"\0")
    return list(struct.unpack(f">{n}H", raw))


def regs_to_text(regs) -> str:
    return struct.pack(f">{len(regs)}H", *[int(r) for r in regs]).rstrip(b"\0").decode("ascii", "replace")


def _address(s: Settings, key: str, default: int) -> int:
    a = s.number(key, default, integer=True)
    if not 0 <= a <= 65535:
        raise s.error(key, "E206", f"{s.where}.{key}: a register address is 0..65535")
    return a


@dataclass(frozen=True)
class ModbusConfig:
    transport: str
    host: str
    port: str  # TCP port number (as text) or serial device
    baud: int
    device_id: int
    timeout: float
    retries: int
    registers: RegisterMap

    @classmethod
    def from_settings(cls, s: Settings) -> "ModbusConfig":
        transport = s.string("transport", "tcp", choices=("tcp", "rtu"))
        host = s.string("host", "127.0.0.1")
        port = s.string("port", "5020" if transport == "tcp" else None, required=transport == "rtu")
        port = os.environ.get(ENV_PORT) or port
        lo, hi = limits.INTEGER_RANGES["tcp_port"]  # a string (it may come from the environment): not s.whole
        if transport == "tcp" and not (str(port).isdigit() and lo <= int(port) <= hi):
            raise s.error("port", "E206", f"{s.where}.port: a TCP port number ({lo}..{hi}), got {port!r}")
        baud = s.whole("baud", 115200)
        device_id = s.number("device_id", 1, integer=True)
        if not 0 <= device_id <= 247:
            raise s.error("device_id", "E206", f"{s.where}.device_id: a Modbus device id is 0..247")
        timeout = s.ranged("timeout", u.TIME, "0.25 s")
        retries = s.whole("retries", 2)
        registers = RegisterMap.from_settings(s.section("registers"))
        return cls(transport, host, str(port), baud, device_id, timeout, retries, registers)

    @property
    def where(self) -> str:
        return f"{self.host}:{self.port}" if self.transport == "tcp" else f"{self.port} (RTU)"


class ModbusTable:
    """engine.core.devices.Turntable on a Modbus controller (see the module docstring)."""

    name = "modbus"

    def __init__(self, station: Station, clock=None, config: ModbusConfig | None = None):
        self.station = station
        self.clock = clock
        self.config = config or ModbusConfig.from_settings(station.table)
        self.map = self.config.registers
        self._client = None
        self.requests = 0
        self.reconnects = 0
        self._was_connected = False
        self.last_error = ""
        self._setpoint_deg: dict[str, float | None] = dict.fromkeys(FRAMES)  # None: unknown
        self._status_blocks = self.map.blocks(self.map.status_fields())
        self._fault_blocks = self.map.blocks(["fault_code", "fault_text"])

    # -- transport -----------------------------------------------------------------------------
    def _make_client(self):
        # pymodbus logs every failed connect and dumps frames on errors; this driver reports them
        # through DriverFault instead. Respect a level the user set.
        log = logging.getLogger("pymodbus")
        if log.level == logging.NOTSET:
            log.setLevel(logging.CRITICAL)
        c = self.config
        if c.transport == "tcp":
            from pymodbus.client import ModbusTcpClient  # start-up: on connect only

            return ModbusTcpClient(c.host, port=int(c.port), timeout=c.timeout, retries=0)
        from pymodbus.client import ModbusSerialClient  # start-up: on connect only

        return ModbusSerialClient(c.port, baudrate=c.baud, timeout=c.timeout, retries=0)

    def _call(self, what: str, fn_name: str, *args, repeatable: bool = True, **kwargs):
        """One request with retries and reconnects; DriverFault when the controller is gone.

        A request that may have reached the controller (it was sent, then no reply came) is sent
        again only when `repeatable`: a second copy of it leaves the controller as one would. For
        the others `_NoReply` is raised after the first such failure, and the caller decides."""
        from pymodbus.exceptions import ModbusException  # start-up: on connect only

        err = ""
        for attempt in range(self.config.retries + 1):
            sent = False
            try:
                if self._client is None or not self._client.connected:
                    if self._client is None:
                        self._client = self._make_client()
                    if not self._client.connect():
                        raise ConnectionError("connection refused")
                    if self._was_connected:
                        self.reconnects += 1
                    self._was_connected = True
                self.requests += 1
                sent = True
                rr = getattr(self._client, fn_name)(*args, device_id=self.config.device_id, **kwargs)
                if rr.isError():
                    # An exception response is an answer: the controller is there but refuses.
                    raise DriverFault(f"modbus table {self.config.where}: {what} refused: {rr}")
                if getattr(rr, "function_code", None) != _FUNCTION_CODES[fn_name] or (
                        fn_name == "read_holding_registers" and len(rr.registers) != kwargs["count"]):
                    # RTU has no transaction ids: a late reply to an earlier request can arrive in
                    # this one's place. It is not this request's answer.
                    raise ConnectionError(f"a reply that is not this request's ({type(rr).__name__})")
                return rr
            except DriverFault:
                raise
            except (ModbusException, OSError, ConnectionError) as e:
                err = f"{type(e).__name__}: {e}"
                self.last_error = err
                try:
                    self._client.close()
                except Exception:  # noqa: BLE001 - a broken socket may fail to close in any way
                    pass
                if sent and not repeatable:
                    raise _NoReply(err) from None
                if attempt < self.config.retries:
                    time.sleep(min(0.02 * (attempt + 1), self.config.timeout))
        raise LinkLost(f"modbus table {self.config.where} stopped answering ({what}; "
                       f"{self.config.retries + 1} attempts, timeout {self.config.timeout:g} s): {err}")

    def _write(self, what: str, address: int, values: list[int], repeatable: bool = True) -> None:
        if len(values) == 1:
            self._call(what, "write_register", address, values[0], repeatable=repeatable)
        else:
            self._call(what, "write_registers", address, values, repeatable=repeatable)

    def _read_blocks(self, blocks: list[tuple[int, int]]) -> dict[int, int]:
        regs: dict[int, int] = {}
        for address, count in blocks:
            got = self._call("read status", "read_holding_registers", address, count=count).registers
            regs.update(zip(range(address, address + count), got))
        return regs

    # -- protocol ------------------------------------------------------------------------------
    def connect(self) -> None:
        self.status()  # proves the controller answers and the map is readable

    def enable(self) -> None:
        self._write("enable", self.map.command, [GLOBAL_ENABLE])

    def disable(self) -> None:
        self._forget_setpoints()
        self._write("disable", self.map.command, [GLOBAL_DISABLE])

    def stop(self) -> None:
        self._forget_setpoints()  # the controller now holds wherever each frame comes to rest
        self._write("stop", self.map.command, [GLOBAL_STOP])

    def hold(self) -> None:
        self._forget_setpoints()
        self._write("hold", self.map.command, [GLOBAL_HOLD])

    def clear_fault(self) -> None:
        self._forget_setpoints()
        self._write("clear fault", self.map.command, [GLOBAL_CLEAR])

    def _forget_setpoints(self) -> None:
        self._setpoint_deg = dict.fromkeys(FRAMES)

    def move_to(self, frame: str, angle: float, rate: float | None = None) -> None:
        self._move(frame, FRAME_MOVE_TO, angle, rate, f"move {frame} to {angle / DEG:.6f} deg")

    def move_by(self, frame: str, delta: float, rate: float | None = None) -> None:
        self._move(frame, FRAME_MOVE_BY, delta, rate, f"step {frame} by {delta / DEG * 3600:.4f} arcsec")

    def _move(self, frame: str, cmd: int, value: float, rate: float | None, what: str) -> None:
        """Every command that moves the table must be safe to send twice, because a request whose
        reply does not come is sent again (the controller may have carried it out and only the
        reply was late; it may also carry the first copy out after the second). An absolute target
        is: a second copy, in either order, leaves the same demand. So a step is sent as the
        absolute target setpoint + step whenever the driver knows the setpoint: it commanded the
        frame's target since connecting, and no stop, hold, disable, clear or fault came since.
        Otherwise it travels as the controller's increment (command 2) and is never re-sent: no
        reply is a DriverFault saying so."""
        if frame not in self.map.frames:
            raise ValueError(f"unknown frame {frame!r}")
        base = self._setpoint_deg[frame]
        self._setpoint_deg[frame] = None  # unknown until this command is confirmed
        if cmd == FRAME_MOVE_TO or base is not None:
            # The setpoint is kept unrounded, so that n steps of d land within half a float32
            # quantum of n*d instead of adding up n roundings.
            target = value / DEG if cmd == FRAME_MOVE_TO else base + value / DEG
            self._send_move(frame, _f32(target), rate, FRAME_MOVE_TO, what)
            self._setpoint_deg[frame] = target
            return
        try:
            self._send_move(frame, _f32(value / DEG), rate, FRAME_MOVE_BY, what, repeatable=False)
        except _NoReply as e:
            raise DriverFault(
                f"modbus table {self.config.where}: {what}: no reply ({e}); not re-sent: the controller "
                "may have carried it out, and with its setpoint unknown the step cannot be sent as an "
                "absolute target") from None

    def _send_move(self, frame: str, deg: float, rate: float | None, cmd: int, what: str,
                   repeatable: bool = True) -> None:
        f = self.map.frames[frame]
        sp = self.map.float_to_regs(deg)
        rt = self.map.float_to_regs(0.0 if rate is None else rate / DEG)
        if f["rate"] == f["setpoint"] + 2 and f["command"] == f["setpoint"] + 4:
            self._write(what, f["setpoint"], sp + rt + [cmd], repeatable)
        else:
            # Setpoint and rate do nothing until the command word arrives: only that write moves.
            self._write(what, f["setpoint"], sp)
            self._write(what, f["rate"], rt)
            self._write(what, f["command"], [cmd], repeatable)

    def status(self) -> TableStatus:
        m = self.map
        regs = self._read_blocks(self._status_blocks)
        word = regs[m.status]
        positions, in_pos = {}, {}
        moving = m.bit(word, "moving")
        faulted = ["global status"] if m.bit(word, "fault") else []
        for name, f in m.frames.items():
            positions[name] = m.regs_to_float([regs[f["position"]], regs[f["position"] + 1]]) * DEG
            fw = regs[f["status"]]
            in_pos[name] = m.bit(fw, "in_position")
            moving = moving or m.bit(fw, "moving")
            if m.bit(fw, "fault"):
                faulted.append(f"{name} frame")
        reason = ""
        if faulted:
            # The fault bit of any frame faults the table, as the global one does (and as the SCPI
            # driver does for any axis). The text and code are read only then.
            self._forget_setpoints()
            more = self._read_blocks(self._fault_blocks)
            code = more[m.fault_code]
            text = regs_to_text([more[r] for r in range(m.fault_text, m.fault_text + FAULT_TEXT_REGISTERS)])
            reason = text or f"{f'fault code {code}' if code else 'fault bit set'} ({', '.join(faulted)})"
        return TableStatus(positions, in_pos, m.bit(word, "enabled"), bool(faulted), reason, moving)

    def reopen(self) -> None:
        """Close the connection: the next request opens a new one (a socket the controller may have
        forgotten, or a serial port in a bad state, is not used again)."""
        if self._client is not None:
            try:
                self._client.close()
            except Exception:  # noqa: BLE001 - a broken socket may fail to close in any way
                pass

    def close(self) -> None:
        if self._client is not None:
            try:
                self._client.close()
            finally:
                self._client = None


register_hardware_driver("table", "modbus", ModbusTable, ModbusConfig)
