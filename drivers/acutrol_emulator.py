"""An ACUTROL3000 (or ACT2000) controller on the simulator's physics, as strict as the real one.

`AcutrolController` is the controller: it parses each message with drivers/acutrol/language.py in
its dialect, refuses what the dialect lacks, demands on an axis whose interlock is not closed, demands
the axis's mode does not take, a mode change out of rate mode with the rate demand not at zero, and
values beyond its limits; each refusal is a non-zero reply code and an entry in the error queue
(`:Status:MSG? EQ`, `*CLS` clears it; an ACT2000 has only the reply code and the program-error bit).
A message runs its commands in order and stops at the first refused one. `AcutrolServer` serves it
on a TCP port (`socket://`) or a pty with the reply framing of drivers/acutrol/framing.py, and takes
the link faults of drivers/emulators.py (drop, mute, delay, kill).

Its own fault commands (the control channel of `tiltlab emulate`):

    interlock open AXIS | close AXIS   the axis's hardware interlock string opens (the axis faults
                                        and brakes; its status freezes until :Interlock:Reset) or closes
    trip rate|tracking AXIS             a rate trip or a tracking-error fault on the axis
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from tiltlab.drivers.acutrol import framing as fr
from tiltlab.drivers.acutrol import status as st
from tiltlab.drivers.acutrol.language import (
    E_COMMAND,
    E_DIALECT,
    E_INTERLOCK,
    E_LIMIT,
    E_MISSING,
    E_MODE,
    E_RANGE,
    E_RATE_NOT_ZERO,
    ERROR_TEXT,
    AclError,
    Command,
    parse_message,
)
from tiltlab.drivers.emulators import HOST, EmulatedStation, ScpiTableServer
from tiltlab.engine.model.gimbal import FRAMES

DEG = math.pi / 180.0
MODE_LETTERS = {"P": "Position", "R": "Rate", "A": "ARate", "O": "Off"}
ERROR_QUEUE_MAX = 32


def _argument(c: Command, i: int, parse, missing: str, bad: str):
    """The command's argument i parsed; a refusal the controller queues when it is absent (`missing`)
    or does not parse (`bad`, formatted with the argument)."""
    if len(c.args) <= i:
        raise AclError(E_MISSING, f"{c.text!r}: {missing}")
    try:
        return parse(c.args[i])
    except ValueError:
        raise AclError(E_RANGE, f"{c.text!r}: {bad.format(c.args[i])}") from None


@dataclass
class Axis:
    frame: str
    number: int
    interlock: str = "Open"  # Close | Open | Fault (the :Interlock? answer)
    mode: str = "Off"  # Position | Rate | RRate | ARate | Off
    rate_demand_deg: float = 0.0
    position_demand_deg: float = 0.0
    limits: dict = field(default_factory=dict)  # (mode letter, kind) -> value; kind: rate, acc, hi, lo, vtrip
    string_open: bool = False  # the hardware interlock string (fault injection)
    intlk_bits: int = 0  # frozen A(n)INTLK
    swflt_bits: int = 0  # frozen A(n)SWFLT


class AcutrolController:
    def __init__(self, emu: EmulatedStation, dialect: str, axes: dict[str, int] | None = None):
        self.emu = emu
        self.dialect = dialect
        axes = axes or {"outer": 1, "middle": 2, "inner": 3}
        self.axes: dict[int, Axis] = {}
        for frame in FRAMES:
            g = emu.station.gimbal(frame)
            ax = Axis(frame, axes[frame])
            for m in ("P", "R", "A", "O"):
                ax.limits[(m, "rate")] = g.max_rate / DEG
                ax.limits[(m, "acc")] = g.max_accel / DEG
                ax.limits[(m, "vtrip")] = 1.1 * g.max_rate / DEG
                lo, hi = g.travel if g.travel is not None else (-math.inf, math.inf)
                ax.limits[(m, "lo")], ax.limits[(m, "hi")] = lo / DEG, hi / DEG
            self.axes[axes[frame]] = ax
        self.errors: list[tuple[int, str]] = []
        self.messages = 0
        with emu.lock:
            emu.table.enable()  # the simulator's drive is on; each axis's interlock gates it here
        emu.verbs.update(interlock=self._fault_interlock, trip=self._fault_trip)

    # -- messages ----------------------------------------------------------------------------
    def handle(self, message: str) -> tuple[int, str]:
        """Run one message; (reply code, reply text)."""
        self.messages += 1
        answers: list[str] = []
        try:
            commands = parse_message(message, self.dialect)
            with self.emu.lock:
                self._sync_faults()
                for c in commands:
                    a = self._one(c)
                    if a is not None:
                        answers.append(a)
        except AclError as e:
            text = f"{e.code},{ERROR_TEXT.get(e.code, 'error')}: {e.detail}"
            self.errors.append((e.code, text))
            del self.errors[:-ERROR_QUEUE_MAX]
            return e.code, text
        return 0, ";".join(answers) if answers else "OK"

    def _axis(self, c: Command, i: int = 0) -> Axis:
        n = _argument(c, i, int, "no axis", "axis {!r}")
        if n not in self.axes:
            raise AclError(E_RANGE, f"{c.text!r}: no axis {n}")
        return self.axes[n]

    def _value(self, c: Command, i: int) -> float:
        v = _argument(c, i, float, f"{i + 1} arguments needed", "{!r} is not a number")
        if not math.isfinite(v):
            raise AclError(E_RANGE, f"{c.text!r}: {c.args[i]!r}")
        return v

    def _mode_letter(self, c: Command, i: int) -> str:
        if len(c.args) <= i:
            raise AclError(E_MISSING, f"{c.text!r}: no mode")
        word = c.args[i].strip().lower()
        for letter, name in MODE_LETTERS.items():
            if word and name.lower().startswith(word):
                return letter
        raise AclError(E_RANGE, f"{c.text!r}: mode {c.args[i]!r}")

    def _one(self, c: Command) -> str | None:
        t = self.emu.table
        path = c.path
        if path[0].startswith("*"):
            return self._common(path[0])
        if path[0] == "Read":
            ax = self._axis(c)
            i = FRAMES.index(ax.frame)
            if path[1] == "Position":
                return f"{t.status().positions[ax.frame] / DEG:.7f}"
            if path[1] == "Rate":
                return f"{t.rate()[i] / DEG:.6f}"
            return "0.000000"
        if path == ("Interlock",):
            return self._axis(c).interlock
        if path[0] == "Interlock":
            if path[1] == "Reset":
                for ax in self.axes.values():
                    if ax.interlock == "Fault" and not ax.string_open:
                        ax.interlock, ax.intlk_bits, ax.swflt_bits = "Open", 0, 0
                return None
            ax = self._axis(c)
            if path[1] == "Open":
                if ax.interlock == "Close":
                    ax.interlock = "Open"
                t.brake(ax.frame)
                return None
            if ax.interlock == "Fault":
                raise AclError(E_INTERLOCK, f"{c.text!r}: axis {ax.number} is faulted (:Interlock:Reset first)")
            if ax.string_open:
                self._trip(ax, intlk=1 << 7)
                raise AclError(E_INTERLOCK, f"{c.text!r}: axis {ax.number}: the interlock string is open")
            ax.interlock = "Close"
            ax.position_demand_deg = t.setpoints()[ax.frame] / DEG
            return None
        if path[0] == "Mode":
            if c.query:
                return self._axis(c).mode
            if len(path) == 1:  # `:Mode n,MODE`
                ax = self._axis(c)
                return self._set_mode(ax, MODE_LETTERS[self._mode_letter(c, 1)], c)
            return self._set_mode(self._axis(c), path[1], c)
        if path[0] == "Demand":
            ax = self._axis(c)
            if c.query:
                return {"Position": f"{ax.position_demand_deg:.7f}", "Rate": f"{ax.rate_demand_deg:.6f}"}.get(
                    path[1], "0.0000000")
            v = self._value(c, 1)
            return self._demand(ax, path[1], v, c)
        if path[0] == "Limit":
            return self._limit(c)
        if path[0] == "Status":
            return self._status(c)
        if path == ("Query", "Error"):
            code = int(self._value(c, 0)) if c.args else 0
            return '"' + ERROR_TEXT.get(code, "no error" if code == 0 else "unknown error code") + '"'
        raise AclError(E_COMMAND, f"{c.text!r}: not served by this emulator")

    def _common(self, name: str) -> str | None:
        if name == "*IDN?":
            return f"tiltlab,emulated {self.dialect},0,1"
        if name == "*CLS":
            self.errors.clear()
            return None
        if name == "*RST":
            for ax in self.axes.values():
                self._stop_axis(ax)
            return None
        if name == "*ESR?":
            return "0"
        return str(self._stb())

    def _stb(self) -> int:
        si = self._si()
        word = (1 << st.STB_SI if si else 0) | (1 << st.STB_EQ if self.errors else 0)
        return word | (1 << st.STB_MSS if word else 0)

    def _si(self) -> int:
        w = 0
        for n, ax in self.axes.items():
            w |= (bool(ax.intlk_bits) or ax.interlock == "Fault" and not ax.swflt_bits) << (2 * n)
            w |= bool(ax.swflt_bits) << (2 * n + 1)
        return w

    def _set_mode(self, ax: Axis, mode: str, c: Command) -> None:
        if ax.mode in ("Rate", "RRate", "ARate") and mode != ax.mode and ax.rate_demand_deg != 0.0:
            raise AclError(E_RATE_NOT_ZERO, f"{c.text!r}: axis {ax.number} leaves rate mode with a rate demand "
                                            f"of {ax.rate_demand_deg:g} (demand 0 first)")
        t = self.emu.table
        if mode == "Off":
            t.brake(ax.frame)
        elif mode == "Position" and ax.mode != "Position":
            t.brake(ax.frame)
            ax.position_demand_deg = t.setpoints()[ax.frame] / DEG  # bumpless: the demand is where it stops
        elif mode in ("Rate", "RRate", "ARate") and ax.mode not in ("Rate", "RRate", "ARate"):
            ax.rate_demand_deg = 0.0
            t.brake(ax.frame)
        ax.mode = mode
        return None

    def _demand(self, ax: Axis, what: str, v: float, c: Command) -> None:
        t = self.emu.table
        if what == "Rate" and v == 0.0:  # a zero rate demand is taken in any mode (it moves nothing)
            ax.rate_demand_deg = 0.0
            if ax.mode in ("Rate", "RRate", "ARate"):
                t.brake(ax.frame)
            return None
        if ax.interlock != "Close":
            raise AclError(E_INTERLOCK, f"{c.text!r}: axis {ax.number}'s interlock is {ax.interlock.lower()}")
        if what in ("Position", "Deltaposition"):
            if ax.mode != "Position":
                raise AclError(E_MODE, f"{c.text!r}: axis {ax.number} is in {ax.mode} mode, not Position")
            target = v if what == "Position" else ax.position_demand_deg + v
            lo, hi = ax.limits[("P", "lo")], ax.limits[("P", "hi")]
            if not lo <= target <= hi:
                raise AclError(E_LIMIT, f"{c.text!r}: {target:g} is outside [{lo:g}, {hi:g}]")
            ax.position_demand_deg = target
            t.move_to(ax.frame, target * DEG, ax.limits[("P", "rate")] * DEG)
            return None
        if what == "Rate":
            if ax.mode not in ("Rate", "RRate", "ARate"):
                raise AclError(E_MODE, f"{c.text!r}: axis {ax.number} is in {ax.mode} mode, not a rate mode")
            lim = ax.limits[("R", "rate")]
            if abs(v) > lim * (1 + 1e-9):
                raise AclError(E_LIMIT, f"{c.text!r}: {v:g} exceeds the rate-mode rate limit {lim:g}")
            ax.rate_demand_deg = v
            t.rotate(ax.frame, v * DEG)
            return None
        raise AclError(E_COMMAND, f"{c.text!r}: :Demand:{what} is not served by this emulator")

    def _limit(self, c: Command) -> str | None:
        kind = {"Rate": "rate", "Acceleration": "acc", "HighPosition": "hi", "LowPosition": "lo",
                "Vtrip": "vtrip"}[c.path[1]]
        mode = self._mode_letter(c, 0)
        ax = self._axis(c, 1)
        if c.query:
            return f"{ax.limits[(mode, kind)]:.6f}"
        v = self._value(c, 2)
        g = self.emu.station.gimbal(ax.frame)
        absolute = {"rate": g.max_rate / DEG, "acc": g.max_accel / DEG, "vtrip": 1.1 * g.max_rate / DEG}
        if kind in absolute and not 0 < v <= absolute[kind] * (1 + 1e-9):
            raise AclError(E_LIMIT, f"{c.text!r}: {v:g} is outside (0, {absolute[kind]:g}] (the absolute limit)")
        ax.limits[(mode, kind)] = v
        return None

    def _status(self, c: Command) -> str:
        t = self.emu.table
        if c.path[1] == "ECP":
            ax = self._axis(c)
            word = int(self._value(c, 1))
            if word not in (1, 2, 3):
                raise AclError(E_RANGE, f"{c.text!r}: word {word}")
            mode = {"Position": 0, "Rate": 1, "RRate": 1, "Off": 1, "ARate": 2}[ax.mode]
            s = 0
            s |= t.status().in_position[ax.frame] << st.ECP_PROFILE_COMPLETE
            s |= (ax.interlock == "Close") << st.ECP_PA_ACK
            s |= (ax.interlock == "Fault" and not ax.swflt_bits) << 27
            s |= bool(ax.swflt_bits & 2) << 14
            s |= bool(ax.swflt_bits & 4) << 15
            s |= bool(self.errors) << 21
            return {1: str(mode), 2: str(s), 3: f"{mode},{s}"}[word]
        if c.path[1] == "STB":
            return str(self._stb())
        if c.path[1] == "MSG":
            if not c.args or c.args[0].upper() != "EQ":
                raise AclError(E_RANGE, f"{c.text!r}: queue {c.args[0] if c.args else ''!r} (EQ is served)")
            return '"' + self.errors.pop(0)[1].replace('"', "'") + '"' if self.errors else '""'
        reg = (c.args[0] if c.args else "").upper()
        if reg == "SI":
            return str(self._si())
        for n, ax in self.axes.items():
            if reg == f"A{n}INTLK":
                return str(ax.intlk_bits)
            if reg == f"A{n}SWFLT":
                return str(ax.swflt_bits)
            if reg == f"A{n}DYN":
                done = ax.mode == "Position" and t.status().in_position[ax.frame]
                # The rate profile is complete at a zero demand when the axis has come to rest (and
                # stays so until the next command), at another once the rate is reached.
                at_rest = t.status().in_position[ax.frame]
                rate_done = ax.mode in ("Rate", "RRate", "Off") and (
                    at_rest if ax.rate_demand_deg == 0.0
                    else abs(t.rate()[FRAMES.index(ax.frame)] / DEG - ax.rate_demand_deg) < 1e-3)
                return str(done << st.DYN_POSITION_PROFILE_COMPLETE | rate_done << st.DYN_RATE_PROFILE_COMPLETE)
            if reg == f"A{n}STATE":
                return str((ax.interlock == "Close") << 4)
        raise AclError(E_RANGE, f"{c.text!r}: register {reg!r}")

    # -- faults ------------------------------------------------------------------------------
    def _stop_axis(self, ax: Axis) -> None:
        ax.rate_demand_deg = 0.0
        self.emu.table.brake(ax.frame)

    def _trip(self, ax: Axis, intlk: int = 0, swflt: int = 0) -> None:
        ax.interlock = "Fault"
        ax.intlk_bits |= intlk
        ax.swflt_bits |= swflt
        ax.mode, ax.rate_demand_deg = "Off", 0.0  # an aborted axis comes to rest and stays unservoed
        self.emu.table.brake(ax.frame)

    def _sync_faults(self) -> None:
        t = self.emu.table
        if t.fault:  # a fault injected on the simulator (`fault REASON`): every axis aborts
            for ax in self.axes.values():
                if ax.interlock != "Fault":
                    self._trip(ax, swflt=1)
            t.clear_fault()
            t.enable()

    def _axis_arg(self, args: list[str]) -> Axis | None:
        try:
            return self.axes.get(int(args[1]))
        except (IndexError, ValueError):
            return None

    def _fault_interlock(self, args: list[str]) -> str:
        ax = self._axis_arg(args)
        if ax is None or args[0] not in ("open", "close"):
            return "error: interlock open|close AXIS"
        with self.emu.lock:
            ax.string_open = args[0] == "open"
            if ax.string_open and ax.interlock == "Close":
                self._trip(ax, intlk=1 << 7)
        return "ok"

    def _fault_trip(self, args: list[str]) -> str:
        ax = self._axis_arg(args)
        if ax is None or args[0] not in ("rate", "tracking"):
            return "error: trip rate|tracking AXIS"
        with self.emu.lock:
            self._trip(ax, swflt=2 if args[0] == "rate" else 4)
        return "ok"


class AcutrolServer(ScpiTableServer):
    """The controller on a TCP port or a pty: one message a line in, one framed reply out, always."""

    def __init__(self, emu: EmulatedStation, dialect: str = "acl3000", framing: str = "prefixed-le",
                 host: str = HOST, port: int = 9878, pty: bool = False, axes: dict[str, int] | None = None):
        super().__init__(emu, host=host, port=port, pty=pty, axes=axes)
        self.controller = AcutrolController(emu, dialect, axes)
        self.framing = framing
        self.transcript: list[tuple[str, int, str]] = []  # every message and its reply (for tests)

    def _reply(self, line: bytes, errors) -> bytes | None:
        self._answerable()
        text = line.decode("ascii", "replace").rstrip("\r")
        if not text.strip():
            return None  # an empty line is no message
        code, answer = self.controller.handle(text)
        self.transcript.append((text, code, answer))
        late = self.emu.take_delay(text)
        if late > 0:
            time.sleep(late)  # carried out at once, answered late; later messages wait their turn
        return fr.encode(code, answer, self.framing)


__all__ = ["AcutrolController", "AcutrolServer", "E_DIALECT"]
