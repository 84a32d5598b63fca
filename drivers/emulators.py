"""Emulated hardware: the simulator's physics, in real time, behind the real protocols.

- `ModbusTableServer`: a pymodbus TCP (or RTU) server with the register map of drivers/modbus_table.py.
- `ScpiTableServer`: an Acutrol-style ASCII command line on a TCP port or a pty.
- `ImuStreamer`: IMU frames (drivers/imu_frames.py) on a pty or a TCP port.

One `EmulatedStation` holds one SimTurntable (and the SimImu riding on it) on a RealClock; every
server touches the physics under its lock, so a table emulator and the IMU emulator in one process
share the same pose. Servers bind 127.0.0.1 unless told otherwise.

Faults on request (`EmulatedStation.apply(command)`, reachable from the command line and from the
control channel of `tiltlab emulate`):

    fault REASON          raise the controller's fault bit (the table brakes to rest)
    clear                 clear the fault bit
    drop table|imu [S]    close the link (TCP: close connections and refuse new ones for S seconds;
                          pty: go silent for S seconds)
    mute table [S]        the table stops answering requests (timeouts), for S seconds or for good
    delay table S [N [TEXT]]  the next N requests (default 1; SCPI: lines that contain TEXT) are
                          carried out at once but answered S seconds late
    kill table            shut the table server down for good (as if its process had died)
    corrupt RATE          corrupt each IMU byte with probability RATE (0 stops)
    stall [on|off]        the IMU stops producing samples (or resumes)
    scpi-error CODE MSG   the next SCPI set command fails with that error
"""

from __future__ import annotations

import asyncio
import errno
import logging
import math
import os
import select
import socket
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from tiltlab.drivers.clock import RealClock
from tiltlab.drivers.imu_frames import encode
from tiltlab.drivers.modbus_table import (
    FAULT_TEXT_REGISTERS,
    FRAME_HOLD,
    FRAME_MOVE_BY,
    FRAME_MOVE_TO,
    FRAME_RATE,
    FRAME_STOP,
    GLOBAL_CLEAR,
    GLOBAL_DISABLE,
    GLOBAL_ENABLE,
    GLOBAL_HOLD,
    GLOBAL_STOP,
    RegisterMap,
    text_to_regs,
)
from tiltlab.drivers.sim.imu import SimImu
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import Station

DEG = math.pi / 180.0
HOST = "127.0.0.1"


@dataclass
class FaultState:
    table_dropped_until: float = 0.0
    imu_dropped_until: float = 0.0
    table_muted_until: float = 0.0
    table_killed: bool = False
    table_delay: float = 0.0  # seconds by which the next table_delays replies come late
    table_delays: int = 0
    table_delay_match: str = ""  # SCPI: only replies to lines that contain this text
    corrupt_rate: float = 0.0
    scpi_error: tuple[int, str] | None = None
    log: list[str] = field(default_factory=list)


class EmulatedStation:
    """The physics every emulator of one process shares."""

    def __init__(self, station: Station, seed: int = 0, clock=None, with_imu: bool = True):
        self.station = station
        self.clock = clock or RealClock()
        self.lock = threading.RLock()
        self.table = SimTurntable(station, self.clock, seed=seed)
        self.table.connect()
        self.imu = None
        # a station with several units (`imus:`): each unit's triad, by name, on the one table, from
        # its own seed stream as in a simulated run (drivers/sim/imu.py); `imu` is the first
        self.imus: dict[str, SimImu] = {}
        if with_imu and station.multi_unit:
            for k, view in enumerate(station.units):
                self.imus[view.unit_name] = SimImu(view, self.table, self.clock, seed=seed, unit_stream=k)
                self.imus[view.unit_name].start()
            self.imu = self.imus[station.units[0].unit_name]
        elif with_imu:
            self.imu = SimImu(station, self.table, self.clock, seed=seed)
            self.imu.start()
        self.faults = FaultState()
        self._rng = np.random.default_rng(seed + 1)
        self.listeners: list = []  # servers told about drops and kills
        self.verbs: dict[str, Callable[[list[str]], str]] = {}  # fault commands a server adds

    def now(self) -> float:
        return self.clock.now()

    # -- faults ------------------------------------------------------------------------------
    def apply(self, command: str) -> str:
        """Run one fault command (see the module docstring); returns a one-line answer."""
        words = command.strip().split()
        if not words:
            return "error: empty command"
        verb, args = words[0].lower(), words[1:]
        now = self.now()
        f = self.faults
        try:
            if verb == "fault":
                reason = " ".join(args) or "injected fault"
                with self.lock:
                    self.table.inject_fault(reason)
            elif verb == "clear":
                with self.lock:
                    self.table.clear_fault()
            elif verb in ("drop", "mute"):
                what = args[0] if args else "table"
                secs = float(args[1]) if len(args) > 1 else math.inf
                if what not in ("table", "imu") or (verb == "mute" and what != "table"):
                    return f"error: {verb} table" + ("|imu" if verb == "drop" else "")
                setattr(f, f"{what}_{'dropped' if verb == 'drop' else 'muted'}_until", now + secs)
                for li in self.listeners:
                    li.on_fault(verb, what)
            elif verb == "delay":
                if not args or args[0] != "table" or len(args) < 2:
                    return "error: delay table SECONDS [COUNT [TEXT]]"
                secs, count = float(args[1]), int(args[2]) if len(args) > 2 else 1
                if not (secs >= 0 and math.isfinite(secs)) or count < 0:
                    return "error: delay table SECONDS [COUNT [TEXT]] with SECONDS >= 0, COUNT >= 0"
                f.table_delay, f.table_delays, f.table_delay_match = secs, count, " ".join(args[3:])
            elif verb == "kill":
                f.table_killed = True
                for li in self.listeners:
                    li.on_fault("kill", "table")
            elif verb == "corrupt":
                rate = float(args[0])
                if not 0 <= rate <= 1:
                    return "error: corrupt RATE with 0 <= RATE <= 1"
                f.corrupt_rate = rate
            elif verb == "stall":
                on = not args or args[0].lower() in ("on", "1", "true")
                with self.lock:
                    if self.imu is None:
                        return "error: no IMU in this emulator"
                    self.imu.stall(on)
            elif verb in self.verbs:  # a controller emulator's own faults (drivers/acutrol_emulator.py)
                answer = self.verbs[verb](args)
                if answer != "ok":
                    return answer
            elif verb == "scpi-error":
                f.scpi_error = (int(args[0]), " ".join(args[1:]) or "Execution error")
            else:
                return f"error: unknown command {verb!r}"
        except (ValueError, IndexError) as e:
            return f"error: {e}"
        f.log.append(f"{now:.3f} {command.strip()}")
        return "ok"

    def take_delay(self, line: str = "") -> float:
        """How late the reply to the request just carried out goes out (`delay table`), 0 if on time."""
        f = self.faults
        if f.table_delays <= 0 or f.table_delay_match not in line:
            return 0.0
        f.table_delays -= 1
        return f.table_delay

    def corrupt(self, data: bytes) -> bytes:
        rate = self.faults.corrupt_rate
        if rate <= 0 or not data:
            return data
        a = np.frombuffer(data, np.uint8).copy()
        hit = self._rng.random(a.size) < rate
        a[hit] ^= self._rng.integers(1, 256, int(hit.sum()), dtype=np.uint8)
        return a.tobytes()


# ---------------------------------------------------------------------------------------------
# Modbus


class ModbusTableServer:
    """pymodbus server whose registers are the SimTurntable's state, refreshed on every request."""

    def __init__(self, emu: EmulatedStation, rmap: RegisterMap | None = None, host: str = HOST, port: int = 5020,
                 transport: str = "tcp", serial_port: str | None = None, baud: int = 115200):
        """transport "rtu" without a serial_port serves on one end of a PtyBridge; `client_port` is
        then the other end, for the driver."""
        self.emu = emu
        self.map = rmap or RegisterMap.default()
        self.host, self.port = host, port
        self.transport = transport
        self.bridge = None
        if transport == "rtu" and serial_port is None:
            self.bridge = PtyBridge()
            serial_port = self.bridge.a
        self.serial_port, self.baud = serial_port, baud
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.requests = 0
        self._mapped = {r for _, a, w in self.map.fields() for r in range(a, a + w)}
        emu.listeners.append(self)

    # registers --------------------------------------------------------------------------------
    def _refresh(self, regs: list[int], start: int) -> None:
        m = self.map
        st = self.emu.table.status()

        def put(addr, values):
            regs[addr - start: addr - start + len(values)] = values

        any_moving = st.moving
        for name, f in m.frames.items():
            put(f["position"], m.float_to_regs(st.positions[name] / DEG))
            put(f["status"], [m.bits_word(enabled=st.enabled, in_position=st.in_position[name], fault=st.fault,
                                          moving=not st.in_position[name] and st.moving)])
        put(m.status, [m.bits_word(enabled=st.enabled, in_position=all(st.in_position.values()), fault=st.fault,
                                   moving=any_moving)])
        put(m.fault_code, [1 if st.fault else 0])
        put(m.fault_text, text_to_regs(st.fault_reason if st.fault else "", FAULT_TEXT_REGISTERS))

    def _written(self, regs: list[int], start: int, address: int, values: list[int]) -> bool:
        """Carries out a write; False when the controller refuses a value (exception 3, illegal data
        value): a rate-mode command whose rate is 0 or not a number."""
        m = self.map
        regs[address - start: address - start + len(values)] = values
        touched = range(address, address + len(values))
        t = self.emu.table
        if m.command in touched:
            cmd = regs[m.command - start]
            {GLOBAL_ENABLE: t.enable, GLOBAL_DISABLE: t.disable, GLOBAL_STOP: t.stop, GLOBAL_HOLD: t.hold,
             GLOBAL_CLEAR: t.clear_fault}.get(cmd, lambda: None)()
        for name, f in m.frames.items():
            if f["command"] not in touched:
                continue
            cmd = regs[f["command"] - start]
            sp = m.regs_to_float(regs[f["setpoint"] - start: f["setpoint"] - start + 2])
            signed = m.regs_to_float(regs[f["rate"] - start: f["rate"] - start + 2])
            rate = signed * DEG if signed > 0 else None
            if cmd == FRAME_MOVE_TO:
                t.move_to(name, sp * DEG, rate)
            elif cmd == FRAME_MOVE_BY:
                t.move_by(name, sp * DEG, rate)
            elif cmd in (FRAME_STOP, FRAME_HOLD):
                t.brake(name)  # this frame only: to rest at its max_accel, held there
            elif cmd == FRAME_RATE:
                if signed == 0.0 or not math.isfinite(signed):
                    return False  # a rate mode with no rate: stop is command 3
                t.rotate(name, signed * DEG)  # beyond max_rate or disabled: the fault bit, as for a move
        return True

    async def _action(self, function_code, start_address, address, count, registers, set_values):
        from pymodbus.constants import ExcCodes  # start-up: Modbus emulator only

        self.requests += 1
        f = self.emu.faults
        while (self.emu.now() < f.table_muted_until or f.table_killed
               or (self.transport != "tcp" and self.emu.now() < f.table_dropped_until)):
            await asyncio.sleep(0.05)  # no answer: the client times out (a dropped serial line is silent)
        if not self._mapped.issuperset(range(address, address + count)):
            # As many PLCs do: a register that is not in the map does not exist.
            return ExcCodes.ILLEGAL_ADDRESS
        with self.emu.lock:
            if set_values is None:
                self._refresh(registers, start_address)
            elif not self._written(registers, start_address, address, list(set_values)):
                return ExcCodes.ILLEGAL_VALUE
            late = self.emu.take_delay()
        if late > 0:
            await asyncio.sleep(late)  # carried out at once, answered late
        return None

    # server -----------------------------------------------------------------------------------
    def _device(self):
        from pymodbus.simulator import (  # start-up: Modbus emulator only
            DataType,
            SimData,
            SimDevice,
        )

        lo, count = self.map.span()
        data = SimData(0, count=lo + count + 1, values=0, datatype=DataType.REGISTERS)
        return SimDevice(0, simdata=[data], action=self._action)

    async def _main(self) -> None:
        from pymodbus.server import (  # start-up: Modbus emulator only
            ModbusSerialServer,
            ModbusTcpServer,
        )

        if self.transport == "tcp":
            self._server = ModbusTcpServer(self._device(), address=(self.host, self.port))
            self._refuse_while_dropped(self._server)
        else:
            self._server = ModbusSerialServer(self._device(), port=self.serial_port, baudrate=self.baud)
        await self._server.serve_forever(background=True)
        if self.transport == "tcp":
            self.port = self._server.transport.sockets[0].getsockname()[1]
        self._ready.set()
        await self._server.serving

    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._main())
        except BaseException as e:  # noqa: BLE001 - reported to start()
            self._error = e
            self._ready.set()
        finally:
            # Requests still parked (a muted or killed table) end here, not as "Task was destroyed
            # but it is pending" on stderr at exit.
            pending = asyncio.all_tasks(self._loop)
            for task in pending:
                task.cancel()
            if pending:
                self._loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            self._loop.close()

    def start(self) -> "ModbusTableServer":
        log = logging.getLogger("pymodbus")
        if log.level == logging.NOTSET:
            log.setLevel(logging.CRITICAL)  # connection chatter; faults are reported by the drivers
        self._thread = threading.Thread(target=self._run, name="modbus-emulator", daemon=True)
        self._thread.start()
        self._ready.wait(10)
        if self._error:
            raise RuntimeError(f"modbus emulator could not start on {self.host}:{self.port}: {self._error}")
        return self

    @property
    def url(self) -> str:
        return f"tcp://{self.host}:{self.port}" if self.transport == "tcp" else f"rtu:{self.client_port}"

    @property
    def client_port(self) -> str:
        """Where a driver connects: host:port (tcp) or the serial device (rtu)."""
        if self.transport == "tcp":
            return f"{self.host}:{self.port}"
        return self.bridge.b if self.bridge else self.serial_port

    def _refuse_while_dropped(self, server) -> None:
        """`drop table S` refuses new connections for S seconds (as the SCPI emulator does): a client
        that connects meanwhile is disconnected at once, before any request is read."""
        make = server.callback_new_connection

        def new_connection():
            handler = make()
            if self.emu.now() < self.emu.faults.table_dropped_until:
                made = handler.connection_made

                def refuse(transport):
                    made(transport)
                    transport.abort()

                handler.connection_made = refuse
            return handler

        server.callback_new_connection = new_connection

    def on_fault(self, verb: str, what: str) -> None:
        if what != "table" or self._loop is None or self._server is None:
            return
        if verb in ("drop", "kill"):
            self._loop.call_soon_threadsafe(self._drop_connections, verb == "kill")

    def _drop_connections(self, shutdown: bool) -> None:
        for conn in list(self._server.active_connections.values()):
            conn.close()
        if shutdown:
            asyncio.ensure_future(self._server.shutdown())

    def stop(self) -> None:
        if self._loop is not None and self._server is not None and self._loop.is_running():
            fut = asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop)
            try:
                fut.result(5)
            except Exception:  # noqa: BLE001 - already down
                pass
        if self._thread is not None:
            self._thread.join(5)
        if self.bridge is not None:
            self.bridge.close()


# ---------------------------------------------------------------------------------------------
# Line transports shared by the SCPI table and the IMU stream


def open_pty() -> tuple[int, int, str]:
    """A pty in raw mode: (master fd, slave fd, slave path). The slave stays open here so that a
    driver closing and reopening it does not hang the line up."""
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


class PtyBridge:
    """A null-modem cable between two ptys: whatever one side's program writes to its serial device
    (`a` or `b`, a /dev/pts path) the other side's program reads. The Modbus RTU emulator opens one
    end, the driver the other, both through pyserial as they would a real RS-485 adapter."""

    def __init__(self) -> None:
        self._ends = [open_pty(), open_pty()]
        for master, _, _ in self._ends:
            os.set_blocking(master, True)
        self.a, self.b = self._ends[0][2], self._ends[1][2]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pty-bridge", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        ma, mb = self._ends[0][0], self._ends[1][0]
        peer = {ma: mb, mb: ma}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([ma, mb], [], [], 0.1)
                for fd in ready:
                    try:
                        data = os.read(fd, 4096)
                    except OSError as e:
                        if e.errno == errno.EIO:  # no program has that end open right now
                            time.sleep(0.01)
                            continue
                        raise
                    if data:
                        os.write(peer[fd], data)
            except (OSError, ValueError):
                return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        for master, slave, _ in self._ends:
            for fd in (master, slave):
                try:
                    os.close(fd)
                except OSError:
                    pass


class _TcpListener:
    def __init__(self, host: str, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.listen(4)
        self.host, self.port = host, self.sock.getsockname()[1]

    def accept_in_thread(self, name: str, stop: threading.Event, on_conn: Callable[[socket.socket], None],
                         refuse: Callable[[], bool] = lambda: False) -> None:
        """Accept connections in a daemon thread until `stop` is set or the socket is closed; a
        connection arriving while `refuse()` holds (a dropped or killed link) is closed at once."""
        threading.Thread(target=self._accept, args=(stop, on_conn, refuse), name=name, daemon=True).start()

    def _accept(self, stop, on_conn, refuse) -> None:
        while not stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            if refuse():
                conn.close()
                continue
            on_conn(conn)

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


class _LineTransport:
    """What the SCPI table and the IMU stream share: a pty or a TCP listener on host:port, and the
    URL a pyserial driver opens to reach either (subclasses set host, port, _pty, _listener, _stop)."""

    @property
    def url(self) -> str:
        return self._pty[2] if self._pty else f"socket://{self.host}:{self.port}"

    def _listen(self, name: str, on_conn: Callable[[socket.socket], None], refuse: Callable[[], bool]) -> None:
        self._listener = _TcpListener(self.host, self.port)
        self.port = self._listener.port
        self._listener.accept_in_thread(name, self._stop, on_conn, refuse)

    def _close_transport(self) -> None:
        if self._listener:
            self._listener.close()
        if self._pty:
            for fd in self._pty[:2]:
                try:
                    os.close(fd)
                except OSError:
                    pass


# ---------------------------------------------------------------------------------------------
# SCPI (Acutrol-style)

SCPI_ERRORS = {
    -100: "Command error", -102: "Syntax error", -109: "Missing parameter", -113: "Undefined header",
    -200: "Execution error", -221: "Settings conflict", -222: "Data out of range",
}
STATUS_BITS = {"enabled": 0, "in_position": 1, "fault": 2, "moving": 3}
_ERROR_QUERIES = (":SYST:ERR?", "SYST:ERR?", ":SYSTEM:ERROR?")


class ScpiTableServer(_LineTransport):
    """The ASCII command line of docs/stations.md ("SCPI templates") on a TCP port or a pty.

    Lines end in LF (CR LF accepted); commands in a line are separated by ';'; the replies of the
    queries in a line come back as one line, separated by ';'. Set commands answer nothing; errors go
    to the error queue (`:SYST:ERR?`, `code,"message"`), as in SCPI. After an error the rest of the
    line is discarded (error queries right after the failed command still answer).
    """

    def __init__(self, emu: EmulatedStation, host: str = HOST, port: int = 5025, pty: bool = False,
                 axes: dict[str, int] | None = None):
        self.emu = emu
        self.host, self.port = host, port
        self.use_pty = pty
        self.axes = axes or {"outer": 1, "middle": 2, "inner": 3}
        self._by_number = {v: k for k, v in self.axes.items()}
        self._rate: dict[str, float | None] = {k: None for k in FRAMES}
        self._mode: dict[str, str] = dict.fromkeys(FRAMES, "P")  # P position | R rate, per axis
        self._rate_demand: dict[str, float] = dict.fromkeys(FRAMES, 0.0)  # deg/s, in rate mode
        self._listener: _TcpListener | None = None
        self._pty = None
        self._stop = threading.Event()
        self._conns: list[socket.socket] = []
        self.commands = 0
        emu.listeners.append(self)

    # protocol ---------------------------------------------------------------------------------
    def handle_line(self, line: str, errors: list[tuple[int, str]]) -> str | None:
        replies = []
        parts = [p.strip() for p in line.strip().split(";")]
        i = 0
        while i < len(parts):
            part = parts[i]
            i += 1
            if not part:
                continue
            self.commands += 1
            try:
                r = self._one(part, errors)
            except _ScpiError as e:
                errors.append((e.code, e.message))
                # The rest of the line is discarded, except the error queries that report it.
                while i < len(parts) and parts[i].upper() in _ERROR_QUERIES:
                    replies.append(self._one(parts[i], errors))
                    i += 1
                break
            if r is not None:
                replies.append(r)
        return ";".join(replies) if replies else None

    def _axis(self, arg: str) -> str:
        try:
            n = int(arg)
        except ValueError:
            raise _ScpiError(-102, f"axis {arg!r} is not a number") from None
        if n not in self._by_number:
            raise _ScpiError(-222, f"no axis {n}")
        return self._by_number[n]

    def _one(self, cmd: str, errors) -> str | None:
        header, _, rest = cmd.partition(" ")
        header = header.upper()
        args = [a.strip() for a in rest.split(",")] if rest.strip() else []
        t = self.emu.table
        query = header.endswith("?")
        if header == "*IDN?":
            return "tiltlab,emulated-acutrol,0,1"
        if header in _ERROR_QUERIES:
            code, msg = errors.pop(0) if errors else (0, "No error")
            return f'{code},"{msg}"'
        if not query and self.emu.faults.scpi_error is not None:
            code, msg = self.emu.faults.scpi_error
            self.emu.faults.scpi_error = None
            raise _ScpiError(code, msg)
        with self.emu.lock:
            if header == ":R:P?":
                return f"{t.status().positions[self._axis(_need(args, 1)[0])] / DEG:.7f}"
            if header == ":R:S?":
                st = t.status()
                a = self._axis(_need(args, 1)[0])
                word = sum(1 << STATUS_BITS[k] for k, v in (("enabled", st.enabled), ("in_position", st.in_position[a]),
                                                           ("fault", st.fault), ("moving", st.moving and not st.in_position[a])) if v)
                return str(word)
            if header == ":R:I?":
                st = t.status()
                return "0" if st.fault else "1"
            if header == ":R:F?":
                st = t.status()
                return '"' + (st.fault_reason.replace('"', "'") if st.fault else "") + '"'
            if query:
                raise _ScpiError(-113, f"unknown query {header}")
            if header in (":M:P", ":M:R"):
                a = _need(args, 1)[0]
                frame = self._axis(a)
                mode = header[-1]
                if mode == "P" and self._mode[frame] == "R" and self._rate_demand[frame] != 0.0:
                    raise _ScpiError(-221, f"axis {a}: leaving rate mode with a rate demand of "
                                           f"{self._rate_demand[frame]:g} deg/s (:D:R {a},0 first)")
                if mode != self._mode[frame]:
                    t.brake(frame)  # a change of mode starts from rest (position: the demand is where it stops)
                    self._rate_demand[frame] = 0.0
                self._mode[frame] = mode
                return None
            if header == ":D:R":
                a, value = _need(args, 2)
                frame = self._axis(a)
                rate = _number(value)
                if rate == 0.0:  # a zero rate demand is taken in any mode: it moves nothing
                    self._rate_demand[frame] = 0.0
                    if self._mode[frame] == "R":
                        t.brake(frame)
                    return None
                if self._mode[frame] != "R":
                    raise _ScpiError(-221, f"axis {a}: a rate demand in position mode (:M:R {a} first)")
                if t.fault:
                    raise _ScpiError(-221, f"axis {a}: the controller is faulted ({t.fault_reason})")
                if not t.enabled:
                    raise _ScpiError(-221, f"axis {a}: interlock open (drive disabled)")
                if not self.emu.station.gimbal(frame).rate_allowed(abs(rate) * DEG):
                    raise _ScpiError(-222, f"axis {a}: rate {rate} deg/s is beyond the frame's max_rate")
                self._rate_demand[frame] = rate
                t.rotate(frame, rate * DEG)
                return None
            if header in (":D:P", ":D:I"):
                a, value = _need(args, 2)
                frame = self._axis(a)
                deg = _number(value)
                if self._mode[frame] == "R":
                    raise _ScpiError(-221, f"axis {a}: a position demand in rate mode (:M:P {a} first)")
                if t.fault:
                    raise _ScpiError(-221, f"axis {a}: the controller is faulted ({t.fault_reason})")
                if not t.enabled:
                    raise _ScpiError(-221, f"axis {a}: interlock open (drive disabled)")
                target = deg * DEG if header == ":D:P" else t.setpoints()[frame] + deg * DEG
                g = self.emu.station.gimbal(frame)
                if not g.within_travel(target):
                    raise _ScpiError(-222, f"axis {a}: {target / DEG:.4f} deg is beyond travel")
                (t.move_to(frame, deg * DEG, self._rate[frame]) if header == ":D:P"
                 else t.move_by(frame, deg * DEG, self._rate[frame]))
                return None
            if header == ":L:R":
                a, value = _need(args, 2)
                frame = self._axis(a)
                rate = _number(value)
                if rate < 0 or (rate > 0 and not self.emu.station.gimbal(frame).rate_allowed(rate * DEG)):
                    raise _ScpiError(-222, f"axis {a}: rate {rate} deg/s is beyond the frame's max_rate")
                self._rate[frame] = rate * DEG if rate > 0 else None
                return None
            if header in (":I:C", ":I:O", ":A", ":H", ":C:F"):
                {":I:C": t.enable, ":I:O": t.disable, ":A": t.stop, ":H": t.hold, ":C:F": t.clear_fault}[header]()
                if header in (":I:O", ":A", ":H"):  # every axis brakes and holds in position mode
                    self._mode = dict.fromkeys(FRAMES, "P")
                    self._rate_demand = dict.fromkeys(FRAMES, 0.0)
                return None
        raise _ScpiError(-113, f"unknown command {header}")

    # transport --------------------------------------------------------------------------------
    def start(self) -> "ScpiTableServer":
        if self.use_pty:
            master, slave, path = open_pty()
            self._pty = (master, slave, path)
            self._pty_thread = threading.Thread(target=self._serve_pty, name="scpi-pty", daemon=True)
            self._pty_thread.start()
        else:
            self._listen("scpi-accept", self._connected, self._refusing)
        return self

    def _refusing(self) -> bool:
        f = self.emu.faults
        return self.emu.now() < f.table_dropped_until or f.table_killed

    def _connected(self, conn: socket.socket) -> None:
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._conns.append(conn)
        threading.Thread(target=self._serve_socket, args=(conn,), daemon=True).start()

    def _serve_socket(self, conn: socket.socket) -> None:
        errors: list[tuple[int, str]] = []
        buf = b""
        try:
            while not self._stop.is_set():
                data = conn.recv(4096)
                if not data:
                    return
                buf += data
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    reply = self._reply(line, errors)
                    if reply is not None:
                        conn.sendall(reply)
        except OSError:
            return
        finally:
            try:
                conn.close()
            except OSError:
                pass
            if conn in self._conns:
                self._conns.remove(conn)

    def _answerable(self) -> None:
        """Waits out a muted table; a killed one drops the line (OSError), as the injected faults say."""
        f = self.emu.faults
        while self.emu.now() < f.table_muted_until and not self._stop.is_set():
            time.sleep(0.02)
        if f.table_killed:
            raise OSError("killed")

    def _reply(self, line: bytes, errors) -> bytes | None:
        self._answerable()
        text = line.decode("ascii", "replace")
        reply = self.handle_line(text, errors)
        if reply is None:
            return None
        late = self.emu.take_delay(text)
        if late > 0:
            time.sleep(late)  # carried out at once, answered late; later lines wait their turn
        return reply.encode("ascii", "replace") + b"\n"

    def _serve_pty(self) -> None:
        master = self._pty[0]
        errors: list[tuple[int, str]] = []
        buf = b""
        while not self._stop.is_set():
            try:
                r, _, _ = select.select([master], [], [], 0.1)
            except (OSError, ValueError):
                return
            if not r:
                continue
            try:
                data = os.read(master, 4096)
            except OSError as e:
                if e.errno in (errno.EAGAIN, errno.EIO):
                    time.sleep(0.01)
                    continue
                return
            buf += data
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                if self.emu.now() < self.emu.faults.table_dropped_until:
                    continue
                try:
                    reply = self._reply(line, errors)
                except OSError:
                    return
                if reply is not None:
                    os.write(master, reply)

    def on_fault(self, verb: str, what: str) -> None:
        if what == "table" and verb in ("drop", "kill"):
            for c in list(self._conns):
                try:
                    c.shutdown(socket.SHUT_RDWR)
                    c.close()
                except OSError:
                    pass
            if verb == "kill" and self._listener:
                self._listener.close()

    def stop(self) -> None:
        self._stop.set()
        self.on_fault("drop", "table")
        if self._pty:
            self._pty_thread.join(2)
        self._close_transport()


class _ScpiError(Exception):
    def __init__(self, code: int, detail: str):
        super().__init__(detail)
        self.code = code
        self.message = f"{SCPI_ERRORS.get(code, 'Error')} - {detail}"


def _need(args: list[str], n: int) -> list[str]:
    if len(args) < n:
        raise _ScpiError(-109, f"expected {n} parameter(s), got {len(args)}")
    return args[:n]


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _ScpiError(-102, f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise _ScpiError(-222, f"{text!r} is not finite")
    return v


# ---------------------------------------------------------------------------------------------
# IMU stream


class ImuStreamer(_LineTransport):
    """Streams the SimImu's samples as frames on a pty (default) or to TCP clients, in real time.

    Samples are produced and sent every `period` seconds (a real IMU sends each frame as it is
    sampled; batching by a few ms only adds latency, not loss). Bytes the reader does not take fill
    the pty's buffer; beyond it they are dropped and counted in `overflow_bytes`, as a UART would.
    """

    def __init__(self, emu: EmulatedStation, fmt: str = "binary", pty: bool = True, host: str = HOST, port: int = 5030,
                 period: float = 0.005, unit: str | None = None):
        """`unit`: which unit of a station with several (`imus:`) this streams; None: the station's IMU."""
        if emu.imu is None:
            raise ValueError("the emulated station has no IMU")
        self.emu = emu
        self.imu = emu.imus[unit] if unit is not None else emu.imu
        self.fmt = fmt
        self.use_pty = pty
        self.host, self.port = host, port
        self.period = period
        self._pty = None
        self._listener: _TcpListener | None = None
        self._clients: list[socket.socket] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent_frames = 0
        self.sent_bytes = 0
        self.overflow_bytes = 0
        self.record: list | None = None  # tests: set to [] to keep (seq, accel) of every frame sent
        emu.listeners.append(self)

    def start(self) -> "ImuStreamer":
        if self.use_pty:
            self._pty = open_pty()
        else:
            self._listen("imu-accept", self._connected, lambda: self.emu.now() < self.emu.faults.imu_dropped_until)
        self._thread = threading.Thread(target=self._run, name="imu-stream", daemon=True)
        self._thread.start()
        return self

    def _connected(self, conn: socket.socket) -> None:
        conn.setblocking(False)
        self._clients.append(conn)

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += self.period
            with self.emu.lock:
                batch = self.imu.read()
            if len(batch):
                data = encode(self.fmt, batch.seq, batch.t, batch.accel, batch.temp, batch.gyro)
                if self.record is not None:
                    self.record.append((batch.seq.copy(), batch.accel.copy()))
                self.sent_frames += len(batch)
                if self.emu.now() >= self.emu.faults.imu_dropped_until:
                    self._send(self.emu.corrupt(data))
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def _send(self, data: bytes) -> None:
        self.sent_bytes += len(data)
        if self._pty:
            try:
                n = os.write(self._pty[0], data)
            except BlockingIOError:
                n = 0
            except OSError:
                return
            self.overflow_bytes += len(data) - n
            return
        for c in list(self._clients):
            try:
                n = c.send(data)
                self.overflow_bytes += len(data) - n
            except BlockingIOError:
                self.overflow_bytes += len(data)
            except OSError:
                self._clients.remove(c)
                c.close()

    def on_fault(self, verb: str, what: str) -> None:
        if what == "imu" and verb == "drop":
            for c in list(self._clients):
                self._clients.remove(c)
                try:
                    c.close()
                except OSError:
                    pass

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2)
        self.on_fault("drop", "imu")
        self._close_transport()


# ---------------------------------------------------------------------------------------------
# Control channel


class ControlServer:
    """One command per line (the fault commands of the module docstring, plus `status`); one reply line each."""

    def __init__(self, emu: EmulatedStation, host: str = HOST, port: int = 0):
        self.emu = emu
        self._listener = _TcpListener(host, port)
        self.host, self.port = host, self._listener.port
        self._stop = threading.Event()

    def start(self) -> "ControlServer":
        self._listener.accept_in_thread("emulator-control", self._stop, self._connected)
        return self

    def _connected(self, conn: socket.socket) -> None:
        threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        with conn, conn.makefile("rwb") as f:
            for line in f:
                cmd = line.decode("ascii", "replace").strip()
                if cmd == "status":
                    with self.emu.lock:
                        st = self.emu.table.status()
                    pose = " ".join(f"{k}={v / DEG:.6f}" for k, v in st.positions.items())
                    reply = (f"ok t={self.emu.now():.3f} {pose} enabled={int(st.enabled)} fault={int(st.fault)} "
                             f"moving={int(st.moving)}")
                    for li in self.emu.listeners:
                        if isinstance(li, ImuStreamer):
                            reply += f" imu_sent={li.sent_frames}"
                else:
                    reply = self.emu.apply(cmd)
                f.write(reply.encode() + b"\n")
                f.flush()

    def stop(self) -> None:
        self._stop.set()
        self._listener.close()


def control(host: str, port: int, command: str, timeout: float = 5.0) -> str:
    """Send one command to an emulator's control channel; returns its reply."""
    with socket.create_connection((host, port), timeout=timeout) as s, s.makefile("rwb") as f:
        f.write(command.encode() + b"\n")
        f.flush()
        return f.readline().decode().strip()
