"""The scan engine: runs a checked procedure on a station, PLC style (DESIGN.md §6).

Every scan, at a fixed period (station.scan_period):

1. inputs are latched into the process image (`Image`): table positions and status, the IMU's new
   samples and counters, the clock;
2. faults and interlocks are evaluated on that image, in every step;
3. the active step's logic runs on the same image: each statement is a generator that yields an
   `sfc.Transition` whenever it waits (time, condition, TON, motion complete, window complete), and
   is resumed on the first scan where the transition fires;
4. outputs (driver commands) queued by the logic are written to the drivers at the end of the scan.

States: idle → running ⇄ paused → completed | aborted | faulted. A fault, an interlock trip, a
failed `assert`, a signal (SIGINT/SIGTERM through `request_abort`) or a watchdog trip runs the
station's safe-state sequence, records why, and keeps every sample.

Time: `img.t = clock.now() + t_offset`. On a simulated station the clock is virtual and the loop
advances it by one period per scan, so nothing sleeps; on hardware it is real, overruns are counted
and `station.watchdog_overruns` consecutive ones fault the run.
"""

from __future__ import annotations

import math
import operator
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import deadband
from . import expr as ex
from . import ir
from . import units as u
from .criteria import window_has_data
from .model import FRAMES, increment
from .noise import back_weights
from .runfolder import Journal, SampleWriter
from .sfc import At, Held, NextScan, Transition, Until
from .station import Station
from tiltlab.drivers.protocols import DriverFault

G0 = u.STANDARD_GRAVITY
AXES = ("x", "y", "z")

IDLE, RUNNING, PAUSED, COMPLETED, ABORTED, FAULTED = "idle", "running", "paused", "completed", "aborted", "faulted"

# signal name -> (image attribute, dimension or None for a boolean): the names of dsl.SIGNALS.
# Accelerations are kept in g in the image (as journalled) and scaled to the canonical m/s^2 when an
# expression reads them.
SIGNALS: dict[str, tuple[str, tuple | None]] = {
    "table.outer": ("outer", u.ANGLE),
    "table.middle": ("middle", u.ANGLE),
    "table.inner": ("inner", u.ANGLE),
    "table.fault": ("fault", None),
    "table.in_position": ("in_position", None),
    "imu.x": ("ax", u.ACCELERATION),
    "imu.y": ("ay", u.ACCELERATION),
    "imu.z": ("az", u.ACCELERATION),
    "imu.temp": ("temp", u.TEMPERATURE),
    "imu.alive": ("alive", None),
    "imu.dropped": ("dropped", u.DIMENSIONLESS),
    "clock.t": ("t", u.TIME),
}
_SCALE = {"ax": G0, "ay": G0, "az": G0}

# How long a started IMU may stay silent before its interlocks are armed anyway (a real device
# needs a moment for its first frame), and how long a window waits for its last sample.
IMU_GRACE_S = 2.0
WINDOW_LATENCY_S = 2.0
SAFE_STOP_TIMEOUT_S = 60.0


class Image:
    """The process image: the inputs of one scan, latched at its start. Mutated in place every scan."""

    __slots__ = ("t", "scan", "outer", "middle", "inner", "fault", "fault_reason", "in_position", "moving",
                 "enabled", "ax", "ay", "az", "temp", "alive", "dropped", "samples", "last_t", "imu_on")

    def __init__(self) -> None:
        self.t = 0.0
        self.scan = 0
        self.outer = self.middle = self.inner = 0.0
        self.fault = False
        self.fault_reason = ""
        self.in_position = True
        self.moving = False
        self.enabled = False
        self.ax = self.ay = self.az = math.nan
        self.temp = math.nan
        self.alive = False
        self.dropped = 0
        self.samples = 0
        self.last_t = -math.inf  # time of the newest sample
        self.imu_on = False

    def pose(self) -> np.ndarray:
        return np.array([self.outer, self.middle, self.inner])

    def signal(self, name: str) -> ex.Value:
        """A signal as the expression interpreter sees it (a Quantity or a bool)."""
        attr, dim = SIGNALS[name]  # KeyError: unknown signal (Env turns it into E303)
        v = getattr(self, attr)
        if dim is None:
            return bool(v)
        return u.Quantity(float(v) * _SCALE.get(attr, 1.0), dim)


# ---------------------------------------------------------------- fast conditions

_CMP = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}
_ARITH = {"+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv, "^": operator.pow}
_FUNCS = {"sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
          "atan": math.atan, "sqrt": math.sqrt, "abs": abs, "exp": math.exp, "log10": math.log10,
          "round": lambda x: float(round(x)), "floor": lambda x: float(math.floor(x)),
          "ceil": lambda x: float(math.ceil(x)), "atan2": math.atan2, "min": min, "max": max}


class _NotFast(Exception):
    pass


def _raw(v):
    return v.value if isinstance(v, u.Quantity) else v


def _fast(node: ir.Expr, env: ex.Env) -> Callable[[Image], object]:
    """A closure computing the same value as expr.evaluate, on raw canonical floats and bools.

    Dimensions are not re-checked here: `condition()` runs expr.evaluate once first, which checks
    them, and signals never change dimension. Anything unusual raises _NotFast and the caller falls
    back to the interpreter for that expression.
    """
    if isinstance(node, (ir.Num, ir.Bool, ir.Str)):
        value = node.value
        return lambda img: value
    if isinstance(node, ir.Name):
        if node.kind == "signal":
            attr, dim = SIGNALS[node.name]
            scale = _SCALE.get(attr)
            if dim is None:
                getter = operator.attrgetter(attr)
                return getter
            if scale is not None:
                return lambda img: getattr(img, attr) * scale
            return operator.attrgetter(attr)
        if node.kind == "param":
            value = _raw(env.params[node.name])
            if isinstance(value, list):
                raise _NotFast
            return lambda img: value
        variables, params, name = env.variables, env.params, node.name
        if name not in variables and name in params:
            value = _raw(params[name])
            return lambda img: value

        def var(img):
            v = variables[name]
            if isinstance(v, list):
                raise _NotFast
            return _raw(v)
        return var
    if isinstance(node, ir.Unary):
        f = _fast(node.operand, env)
        if node.op == "not":
            return lambda img: not f(img)
        if node.op == "-":
            return lambda img: -f(img)
        return f
    if isinstance(node, ir.Binary):
        a, b = _fast(node.left, env), _fast(node.right, env)
        op = node.op
        if op == "and":
            return lambda img: bool(a(img)) and bool(b(img))
        if op == "or":
            return lambda img: bool(a(img)) or bool(b(img))
        if op in _CMP:
            cmp = _CMP[op]
            return lambda img: cmp(a(img), b(img))
        if op in ("==", "!="):
            want = op == "=="

            def eq(img):
                x, y = a(img), b(img)
                if isinstance(x, float) and isinstance(y, float):
                    return math.isclose(x, y, rel_tol=1e-12, abs_tol=1e-300) == want
                return (x == y) == want
            return eq
        if op in _ARITH:
            f = _ARITH[op]
            return lambda img: f(a(img), b(img))
        raise _NotFast
    if isinstance(node, ir.Call) and node.func in _FUNCS:
        f = _FUNCS[node.func]
        args = tuple(_fast(x, env) for x in node.args)
        if len(args) == 1:
            (a0,) = args
            return lambda img: f(a0(img))
        return lambda img: f(*(g(img) for g in args))
    raise _NotFast


def condition(node: ir.Expr, env: ex.Env, img: Image) -> Callable[[Image], bool]:
    """A condition for per-scan use: checked once by the interpreter, then run as closures.

    Raises EvalError (a DiagnosticError with the expression's place) if it is not a condition or has
    a unit error. The closures must agree with the interpreter on the current image, or the
    interpreter is used on every scan; an arithmetic error at run time (a division by zero) goes back
    to the interpreter too, so that the message is the interpreter's, with file:line:col.
    """
    first = _interp_bool(node, env)
    try:
        fast = _fast(node, env)
        probe = fast(img)
    except (_NotFast, KeyError, ArithmeticError, ValueError, TypeError):
        return lambda img: _interp_bool(node, env)
    if not isinstance(probe, bool) or probe != first:
        return lambda img: _interp_bool(node, env)

    def cond(img: Image) -> bool:
        try:
            return fast(img)
        except (_NotFast, KeyError, ArithmeticError, ValueError, TypeError):
            return _interp_bool(node, env)
    return cond


def _interp_bool(node: ir.Expr, env: ex.Env) -> bool:
    v = ex.evaluate(node, env)
    if not isinstance(v, bool):
        raise ex.EvalError(_loc(node), "E304", f"expected a condition (true/false), got {ex.type_name(v)}")
    return v


def _loc(node):
    return getattr(node, "loc", None)


def expr_text(node: ir.Expr) -> str:
    """The expression back as text, for journal messages (`not table.fault`)."""
    if isinstance(node, ir.Num):
        if node.unit:
            try:
                return f"{u.Quantity(node.value, node.dim, node.unit).to(node.unit):g} {node.unit}"
            except u.UnitError:
                pass
        return f"{node.value:g}"
    if isinstance(node, ir.Bool):
        return "true" if node.value else "false"
    if isinstance(node, ir.Str):
        return repr(node.value)
    if isinstance(node, ir.Name):
        return ("$" if node.kind == "param" else "") + node.name
    if isinstance(node, ir.Unary):
        return f"{node.op} {expr_text(node.operand)}" if node.op == "not" else f"{node.op}{expr_text(node.operand)}"
    if isinstance(node, ir.Binary):
        def side(x):
            t = expr_text(x)
            return f"({t})" if isinstance(x, ir.Binary) else t
        return f"{side(node.left)} {node.op} {side(node.right)}"
    if isinstance(node, ir.Call):
        return f"{node.func}({', '.join(expr_text(a) for a in node.args)})"
    if isinstance(node, ir.ListExpr):
        return "[" + ", ".join(expr_text(a) for a in node.items) + "]"
    return str(node)


_DISPLAY = {u.ANGLE: "deg", u.ACCELERATION: "ug", u.TIME: "s", u.TEMPERATURE: "degC"}


def format_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, u.Quantity):
        unit = v.unit or _DISPLAY.get(v.dim)
        if unit:
            try:
                return f"{v.to(unit):.6g} {unit}"
            except u.UnitError:
                pass
        return f"{v.value:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    return str(v)


# ---------------------------------------------------------------- results


class RunStop(Exception):
    """Raised inside the logic to end the run: a fault, a failed assert, an abort request."""

    def __init__(self, status: str, source: str, reason: str):
        super().__init__(reason)
        self.status, self.source, self.reason = status, source, reason


class Window:
    """A sampling window [t0, t1], both ends included (as the reports read it): `t0` is the scan
    that opens it, `t1 = t0 + dwell`, so a 60 s window at 200 Hz holds 12 001 samples on the
    simulator's aligned grid (12 000 on a grid not aligned with t0: docs/run-folder.md). Times are
    compared in integer microseconds, the resolution samples.csv records them with."""

    __slots__ = ("t0_us", "t1_us", "rate", "chunks", "n", "missing", "mean_g", "first_seq", "last_seq")

    def __init__(self, t0_us: int, t1_us: int, rate: float = 0.0):
        self.t0_us, self.t1_us, self.rate = t0_us, t1_us, rate
        self.chunks: list[tuple] = []
        self.n = 0
        self.missing = 0
        self.mean_g = np.full(3, np.nan)
        self.first_seq: int | None = None
        self.last_seq: int | None = None

    def finish(self) -> "Window":
        if self.chunks:
            t = np.concatenate([c[0] for c in self.chunks])
            seq = np.concatenate([c[1] for c in self.chunks])
            accel = np.concatenate([c[2] for c in self.chunks])
            t_us = np.rint(t * 1e6).astype(np.int64)
            m = (t_us >= self.t0_us) & (t_us <= self.t1_us)
            self.n = int(m.sum())
            if self.n:
                self.mean_g = accel[m].mean(axis=0)
                idx = np.flatnonzero(m)
                self.first_seq, self.last_seq = int(seq[idx[0]]), int(seq[idx[-1]])
                self.missing = _missing(seq, t_us, int(idx[0]), int(idx[-1]), self.t0_us, self.t1_us, self.rate)
        self.chunks = []
        if not self.n:
            self.missing = expected_samples((self.t1_us - self.t0_us) / 1e6, self.rate) if self.rate else 0
        return self

    def mean(self) -> np.ndarray:
        return self.mean_g

    @property
    def span(self) -> list[float]:
        return [self.t0_us / 1e6, self.t1_us / 1e6]


def _missing(seq, t_us, first: int, last: int, t0_us: int, t1_us: int, rate: float) -> int:
    """Samples lost from a window whose samples are seq[first..last], counted as the reports count
    them (reports/analysis.py window_missing): sequence gaps inside it, and at each end the periods
    between the window's edge and its outermost sample, no more than the seq gap to the sample
    beyond that end where one was received (a grid not aligned with t0 loses nothing there)."""
    s = seq[first:last + 1]
    gaps = np.diff(s)
    lost = int(np.sum(gaps[gaps > 1] - 1))
    if rate:
        tol = 0.1  # µs: exact lattice offsets come out within the microsecond rounding
        lead = math.floor((int(t_us[first]) - t0_us + tol) * rate / 1e6)
        trail = math.floor((t1_us - int(t_us[last]) + tol) * rate / 1e6)
        if first > 0:
            g = int(seq[first]) - int(seq[first - 1]) - 1
            lead = min(lead, g) if g >= 0 else lead
        if last < len(seq) - 1:
            g = int(seq[last + 1]) - int(seq[last]) - 1
            trail = min(trail, g) if g >= 0 else trail
        lost += max(lead, 0) + max(trail, 0)
    return lost


def expected_samples(duration_s: float, rate_hz: float) -> int:
    """Samples a window of `duration_s` holds at `rate_hz` when a sample falls on its start (the
    simulated station's grid): floor(D·R) + 1, both ends being included."""
    return int(math.floor(duration_s * rate_hz + 1e-9)) + 1


def measurement_has_data(rec: dict) -> bool:
    """Whether both windows of a `measurement` record pass the coverage rule (True when the record
    does not say, as one written before `window_n` existed)."""
    wn, wm = rec.get("window_n"), rec.get("window_missing")
    if not wn or not wm:
        return True
    return all(window_has_data(int(wn[p]), int(wm[p])) for p in ("before", "after"))


@dataclass
class RunResult:
    status: str
    reason: str
    source: str | None
    run_dir: Path | None
    samples: int  # rows of samples.csv written by this run (segment)
    last_completed_step: int
    measurements: list[dict]
    checks: list[dict]
    station_time_s: float
    wall_s: float
    scans: int
    overruns: int
    safe_state_ok: bool | None
    record_errors: list[str] = field(default_factory=list)
    step_results: dict[int, str] = field(default_factory=dict)
    report: dict | None = None


@dataclass(frozen=True)
class ResumePoint:
    """Where a resumed run starts: after `step`, at the commanded `pose` (rad), IMU on or off."""

    step: int
    pose: tuple[float, float, float] | None
    imu_on: bool
    next_measurement: int = 0
    resumed_from: str | None = None
    superseded: tuple[int, ...] = ()
    variables: dict | None = None  # `set` variables at that step's end (encode_vars form)


def encode_vars(variables: dict) -> dict:
    """`set` variables as JSON for step_end, so that a resumed run sees what the earlier steps set."""
    def enc(v):
        if isinstance(v, bool) or isinstance(v, str):
            return v
        if isinstance(v, u.Quantity):
            return {"value": v.value, "dim": [str(x) for x in v.dim], "unit": v.unit}
        if isinstance(v, list):
            return [enc(x) for x in v]
        return None
    return {k: enc(v) for k, v in variables.items()}


def decode_vars(data: dict) -> dict:
    from fractions import Fraction

    def dec(v):
        if isinstance(v, dict):
            return u.Quantity(float(v["value"]), tuple(Fraction(x) for x in v["dim"]), v.get("unit", ""))
        if isinstance(v, list):
            return [dec(x) for x in v]
        return v
    return {k: dec(v) for k, v in data.items() if v is not None}


class Observer:
    """What the CLI's progress display hears; every method is optional and must be cheap.

    `tick` is called every `tick_every` scans, and at most once per `tick_seconds` of wall time.
    """

    tick_every = 32
    tick_seconds = 0.1

    def state(self, old: str, new: str, reason: str) -> None: ...
    def step_start(self, step: ir.Step) -> None: ...
    def step_end(self, step: ir.Step) -> None: ...
    def tick(self, ex_: "Executor") -> None: ...
    def event(self, record: dict) -> None: ...


# ---------------------------------------------------------------- the executor


class Executor:
    """Runs one procedure on one station's drivers; `run()` returns a RunResult, whatever happens.

    The drivers are used through drivers/protocols.py only. `journal` and `samples` are the run
    folder's writers (engine/runfolder.py); without them (a dry use in tests) nothing is written.
    `resume` starts after a completed step of an earlier segment; `t_offset` shifts this segment's
    clock so that its times follow the earlier ones.
    """

    def __init__(self, proc: ir.Procedure, station: Station, table, imu, clock, *,
                 journal: Journal | None = None, samples: SampleWriter | None = None,
                 run_dir: Path | None = None, realtime: bool = False, t_offset: float = 0.0,
                 pace: float | None = None, observer: Observer | None = None, resume: ResumePoint | None = None,
                 run_start: dict | None = None):
        self.proc, self.station = proc, station
        self.table, self.imu, self.clock = table, imu, clock
        self.journal, self.samples, self.run_dir = journal, samples, run_dir
        self.realtime = realtime
        self.t_offset = float(t_offset)
        self.pace = pace
        self.observer = observer or Observer()
        self.resume = resume
        self.run_start = run_start or {}
        self.period = station.scan_period
        self.geometry = station.geometry
        self.img = Image()
        self.state = IDLE
        self.params = {p.name: p.value for p in proc.params}
        self.variables: dict[str, ex.Value] = {}
        self.env = ex.Env(self.params, None, self.img.signal, tuple(SIGNALS))
        self.env.variables = self.variables  # shared, so SetVar is seen by compiled conditions
        if resume is not None and resume.variables:
            self.variables.update(decode_vars(resume.variables))
        self.setpoint = np.zeros(3)
        # the dead band's history along the commanded path, as the checker tracks it (engine/deadband.py)
        self.play = deadband.PlayHistory(0.5 * (station.imu_resolution or 1e-6))
        self._last_rate = None
        self.step: ir.Step | None = None
        self.step_index = 0
        self.last_completed = resume.step if resume else 0
        self.measurement_id = resume.next_measurement if resume else 0
        self.measurements: list[dict] = []
        self.checks: list[dict] = []
        self.step_results: dict[int, str] = {}
        self.windows: list[Window] = []
        self.interlocks: list[tuple[Callable[[Image], bool], str, bool]] = []
        self._active: list[tuple[Callable[[Image], bool], str]] = []  # the armed ones
        self._outputs: list[tuple] = []
        self._abort: tuple[str, str] | None = None
        self._pause_requested = False
        self._imu_started_at: float | None = None
        self._imu_armed = False
        self._counters: dict[str, int] = {}
        self._last_flush = 0.0
        self.overruns = 0
        self._consecutive_overruns = 0
        self.scans = 0
        self._batch = None
        self._last_tick = 0.0
        self.safe_state_ok: bool | None = None
        self.record_errors: list[str] = []  # journal/sample writes that failed after a fault
        self._safe = False  # in the safe-state sequence
        self.stop: RunStop | None = None

    # ------------------------------------------------ control from outside (signal handlers, UI)

    def request_abort(self, reason: str, source: str = "signal") -> None:
        """Safe to call from a signal handler: the next scan stops the run."""
        if self._abort is None:
            self._abort = (source, reason)

    def request_pause(self) -> None:
        """Pause at the end of the current top-level step (a measurement is never cut in two)."""
        self._pause_requested = True

    def request_resume(self) -> None:
        self._pause_requested = False

    # ------------------------------------------------ journal helpers

    def _j(self, event: str, **fields) -> None:
        if self.journal is not None:
            rec = self.journal.write(event, self.img.t, **fields)
            self._tell("event", rec)

    def _tell(self, method: str, *args) -> None:
        """The display hears of the run; if it fails (a closed pipe, a dead terminal) the run goes on
        without it: a measurement is never lost to its progress bar."""
        try:
            getattr(self.observer, method)(*args)
        except Exception as e:
            self.observer = Observer()
            if self.journal is not None:
                self.journal.write("log", self.img.t, step=self.step_index, line=0,
                                   message=f"the display failed and was turned off ({type(e).__name__}: {e})")

    def _sync(self) -> None:
        self._flush_samples()
        if self.journal is not None:
            self.journal.sync()

    def _set_state(self, new: str, reason: str = "") -> None:
        old = self.state
        if old == new:
            return
        self.state = new
        self._j("state", **{"from": old, "to": new, "reason": reason})
        self._tell("state", old, new, reason)

    def pose_deg(self, pose=None) -> dict[str, float]:
        pose = self.setpoint if pose is None else pose
        # full precision (JSON writes repr floats): a reader recomputing the expected increment from
        # pose_deg/move_deg gets the runtime's own value, not one off by the rounding of a 2-arcsec move
        return {f: math.degrees(float(a)) for f, a in zip(FRAMES, pose)}

    def measured_deg(self) -> dict[str, float]:
        return self.pose_deg(self.img.pose())

    # ------------------------------------------------ the scan

    def now(self) -> float:
        return self.clock.now() + self.t_offset

    def _latch(self) -> None:
        img = self.img
        img.t = self.clock.now() + self.t_offset
        img.scan = self.scans
        try:
            st = self.table.status()
        except DriverFault as e:
            raise RunStop(FAULTED, "table", f"table: {e}") from None
        pos = st.positions
        # plain floats and bools: the compiled conditions compare them without numpy scalars
        img.outer, img.middle, img.inner = float(pos["outer"]), float(pos["middle"]), float(pos["inner"])
        img.in_position = all(st.in_position.values())
        img.fault = bool(st.fault)
        img.fault_reason = st.fault_reason
        img.moving = bool(st.moving)
        img.enabled = bool(st.enabled)
        if img.imu_on:
            try:
                batch = self.imu.read()
                alive = self.imu.alive()
            except DriverFault as e:
                raise RunStop(FAULTED, "imu", f"IMU: {e}") from None
            seq = batch.seq
            n = seq.shape[0]
            if n:
                t = batch.t + self.t_offset if self.t_offset else batch.t
                accel = batch.accel
                img.ax, img.ay, img.az = accel[-1].tolist()
                img.temp = float(batch.temp[-1])
                img.samples += n
                img.last_t = float(t[-1])
                if self.samples is not None:
                    self.samples.add(seq, t, accel, batch.temp)
                self._batch = chunk = (t, seq, accel)
                # Open windows keep references to the arrays; the arithmetic happens once, at the end.
                for w in self.windows:
                    w.chunks.append(chunk)
                if not self._imu_armed:
                    self._arm_imu()
            else:
                self._batch = None
            if batch.counters and batch.counters != self._counters:
                self._counters = dict(batch.counters)
                img.dropped = int(self._counters.get("dropped", 0))
                self._j("imu_counters", bad_checksum=int(self._counters.get("bad_checksum", 0)),
                        dropped=img.dropped, skipped_bytes=int(self._counters.get("skipped_bytes", 0)))
            img.alive = bool(alive)
            if not self._imu_armed and img.t - self._imu_started_at >= IMU_GRACE_S:
                self._arm_imu()
        if img.t - self._last_flush >= 1.0 - 1e-9:
            self._last_flush = img.t
            self._flush_samples()

    def _flush_samples(self) -> None:
        if self.samples is None:
            return
        try:
            self.samples.flush()
        except OSError as e:
            if self._safe:  # the sequence goes on; the loss is on the record
                self.record_errors.append(f"samples.csv: {e.strerror or e}")
            else:
                raise RunStop(FAULTED, "runtime", f"cannot write samples.csv: {e.strerror or e}") from None

    def _arm_imu(self, on: bool = True) -> None:
        """Interlocks on imu.* signals hold from the IMU's first sample (or the grace time) on,
        until `stop imu`: before `start imu` the IMU is not sending, by the procedure's own intent."""
        self._imu_armed = on
        self._active = [(c, t) for c, t, uses_imu in self.interlocks if on or not uses_imu]

    def _check(self) -> None:
        """Faults and interlocks on this scan's image; raises RunStop."""
        img = self.img
        if self._abort is not None:
            source, reason = self._abort
            raise RunStop(ABORTED, source, reason)
        if img.fault:
            raise RunStop(FAULTED, "table", f"table fault: {img.fault_reason or 'fault bit set'}")
        if img.imu_on and self._imu_armed and not img.alive:
            raise RunStop(FAULTED, "imu", "the IMU stopped sending samples")
        for cond, text in self._active:
            if not cond(img):
                raise RunStop(FAULTED, "interlock", f"interlock tripped: {text}")

    def _write_outputs(self) -> None:
        outs = self._outputs
        if not outs:
            return
        self._outputs = []
        for cmd, args in outs:
            self._j("command", step=self.step_index, command=cmd, args=args)
            try:
                self._send(cmd, args)
            except DriverFault as e:
                source = "imu" if cmd.startswith("imu") else "table"
                raise RunStop(FAULTED, source, f"{cmd}: {e}") from None

    def _send(self, cmd: str, args: dict) -> None:
        if cmd == "move_to":
            self.table.move_to(args["frame"], math.radians(args["angle_deg"]), _rate(args))
        elif cmd == "move_by":
            self.table.move_by(args["frame"], math.radians(args["delta_deg"]), _rate(args))
        elif cmd == "enable":
            self.table.enable()
        elif cmd == "stop":
            self.table.stop()
        elif cmd == "hold":
            self.table.hold()
        elif cmd == "imu_start":
            self.imu.start()
            self.img.imu_on = True
            self._imu_started_at = self.img.t
            self._arm_imu(False)
        elif cmd == "imu_stop":
            self.imu.stop()
            self.img.imu_on = False
            self.img.alive = False
            self._arm_imu(False)
        else:  # pragma: no cover - a programming error, not a user one
            raise AssertionError(f"unknown output {cmd}")

    def run(self) -> RunResult:
        wall0 = time.perf_counter()
        status, reason, source = COMPLETED, "all steps completed", None
        trace = None
        self.img.t = self.now()
        self._j("run_start", **{k: v for k, v in self.run_start.items() if not k.startswith("_")})
        try:
            self.table.connect()
            self._latch()
            self.setpoint = self.img.pose()
            self._compile_interlocks()
            self._set_state(RUNNING, "resumed" if self.resume else "started")
            self._out("enable", {})
            self._write_outputs()
            self._loop(wall0)
        except RunStop as stop:
            self.stop = stop
            status, reason, source = stop.status, stop.reason, stop.source
        except ex.EvalError as e:
            d = e.diagnostics[0]
            status, source = ABORTED, "assert"
            reason = f"{d.file}:{d.line}:{d.column}: {d.message}"
        except KeyboardInterrupt:
            status, reason, source = ABORTED, "interrupted (SIGINT)", "signal"
        except Exception as e:  # a driver's own error (not a DriverFault): the safe state must still run
            status, source = FAULTED, "table" if isinstance(e, DriverFault) else "runtime"
            reason = f"{type(e).__name__}: {e}"
            if not isinstance(e, DriverFault):  # a bug: the one-line reason is not enough to find it
                trace = traceback.format_exc()
        # From here on nothing may stop the safe state: a record that cannot be written (a full
        # disk) is noted in `record_errors`, and the sequence still runs.
        if status != COMPLETED:
            self._fault(status, source, reason, trace)
        self._guard(self._set_state, status, reason)
        self._drain()
        self._guard(self._j, "run_end", status=status, reason=reason, samples=self.samples_total(),
                    last_completed_step=self.last_completed)
        self._guard(self._sync)
        return RunResult(status=status, reason=reason, source=source, run_dir=self.run_dir,
                         samples=self.img.samples, last_completed_step=self.last_completed,
                         measurements=self.measurements, checks=self.checks, station_time_s=self.img.t,
                         wall_s=time.perf_counter() - wall0, scans=self.scans, overruns=self.overruns,
                         safe_state_ok=self.safe_state_ok, record_errors=self.record_errors,
                         step_results=self.step_results)

    def samples_total(self) -> int:
        return int(self.run_start.get("_samples_before", 0)) + self.img.samples

    def _compile_interlocks(self) -> None:
        for node in self.proc.interlocks:
            uses_imu = any(n.startswith("imu.") for n in _signals_of(node))
            self.interlocks.append((condition(node, self.env, self.img), expr_text(node), uses_imu))
        self._arm_imu(False)

    def _loop(self, wall0: float) -> None:
        img = self.img
        program = self._program()
        wait: Transition | None = None
        period = self.period
        t_first = img.t
        k = 0  # scan number: scan k is at t_first + k * period (no accumulated rounding)
        wall_start = time.perf_counter()
        tick_every = max(1, int(getattr(self.observer, "tick_every", 32)))
        tick_seconds = float(getattr(self.observer, "tick_seconds", 0.1))
        clock = self.clock
        realtime, pace = self.realtime, self.pace
        watchdog = self.station.watchdog_overruns
        check, latch, write = self._check, self._latch, self._write_outputs
        while True:
            # 2. faults and interlocks, 3. logic: on the image latched at the start of this scan
            check()
            if wait is None or wait.fire(img):
                try:
                    wait = program.send(None)
                except StopIteration:
                    write()
                    return
            # 4. outputs
            if self._outputs:
                write()
            self.scans += 1
            k += 1
            t_next = t_first + k * period
            if realtime:
                late = self.now() - t_next
                if late > 0:
                    self.overruns += 1
                    self._consecutive_overruns += 1
                    if self._consecutive_overruns >= watchdog:
                        latch()
                        raise RunStop(FAULTED, "watchdog",
                                      f"watchdog: {self._consecutive_overruns} consecutive scan overruns "
                                      f"(scan period {period * 1e3:g} ms)")
                    # skip to the next grid point rather than run a burst of late scans
                    k += math.ceil(late / period)
                    t_next = t_first + k * period
                else:
                    self._consecutive_overruns = 0
            clock.sleep_until(t_next - self.t_offset)
            if pace:
                lag = wall_start + (t_next - t_first) / pace - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
            # 1. inputs
            latch()
            if k % tick_every == 0:
                now = time.perf_counter()
                if now - self._last_tick >= tick_seconds:
                    self._last_tick = now
                    self._tell("tick", self)

    def _drain(self) -> None:
        """Whatever the IMU delivered up to the end is kept, and everything goes to disk."""
        try:
            if self.img.imu_on:
                self._latch()
        except Exception:
            pass
        self._guard(self._sync)

    # ------------------------------------------------ faults and the safe state

    def _guard(self, fn, *args, **kwargs) -> None:
        try:
            fn(*args, **kwargs)
        except Exception as e:
            self.record_errors.append(f"{type(e).__name__}: {e}")

    def _fault(self, status: str, source: str, reason: str, trace: str | None = None) -> None:
        extra = {"traceback": trace} if trace else {}
        self._guard(self._j, "fault", step=self.step_index, reason=reason, source=source, **extra)
        self._guard(self._sync)
        self._safe_state()

    def _safe_state(self) -> None:
        self._safe = True
        actions, errors = [], []
        self._outputs = []
        for action in self.station.safe_state:
            try:
                if action == "stop":
                    self.table.stop()
                    if not self._scan_until(lambda img: not img.moving and img.in_position, SAFE_STOP_TIMEOUT_S):
                        errors.append(f"stop: the table did not come to rest in {SAFE_STOP_TIMEOUT_S:g} s")
                elif action == "hold":
                    self.table.hold()
                elif action == "disable":
                    self.table.disable()
                elif action == "home":
                    for f in FRAMES:
                        self.table.move_to(f, 0.0, None)
                    tol = np.array([max(g.accuracy, g.resolution) for g in self.station.gimbals])

                    def at_home(img):
                        err = _wrap(np.array([img.outer, img.middle, img.inner]))
                        return img.in_position and not img.moving and bool(np.all(np.abs(err) <= tol))
                    # a faulted controller ignores motion commands: then home is not reached, and says so
                    if not self._scan_until(at_home, 600.0):
                        errors.append(f"home: the table did not reach 0 deg (at {self.measured_deg()} deg)")
                elif action == "stop imu":
                    if self.img.imu_on:
                        self._latch()
                        self.imu.stop()
                        self.img.imu_on = False
                actions.append(action)
            except Exception as e:  # keep going: every later action is still worth trying
                actions.append(action)
                errors.append(f"{action}: {type(e).__name__}: {e}")
        fields = {"actions": actions, "ok": not errors}
        try:  # what the table says after the sequence, so the record shows the state it was left in
            st = self.table.status()
            fields["table"] = {"moving": bool(st.moving), "in_position": all(st.in_position.values()),
                               "enabled": bool(st.enabled), "fault": bool(st.fault),
                               "positions_deg": {f: math.degrees(float(st.positions[f])) for f in FRAMES}}
            if st.moving:
                errors.append("the table still reports motion after the safe-state sequence")
                fields["ok"] = False
        except Exception as e:
            errors.append(f"status: {type(e).__name__}: {e}")
            fields["ok"] = False
        self.safe_state_ok = not errors
        if errors:
            fields["errors"] = errors
        self._guard(self._j, "safe_state", **fields)
        self._guard(self._sync)

    def _scan_until(self, cond, timeout: float) -> bool:
        """Scans (latching, recording samples) without step logic, until cond (True) or timeout."""
        t_end = self.img.t + timeout
        t_scan = self.img.t
        for _ in range(int(timeout / self.period) + 2):
            t_scan += self.period
            self.clock.sleep_until(t_scan - self.t_offset)
            try:
                self._latch()
            except Exception:
                return False
            if cond(self.img):
                return True
            if self.img.t >= t_end:
                return False
        return False

    # ------------------------------------------------ the program: steps and statements

    def _program(self):
        img = self.img
        if self.resume is not None:
            yield from self._resume_preamble()
        start = self.resume.step + 1 if self.resume else 1
        for step in self.proc.steps:
            if step.index < start:
                continue
            self.step, self.step_index = step, step.index
            self._j("step_start", step=step.index, line=step.loc.line, text=step.text, pose_deg=self.pose_deg(),
                    **({"name": step.name} if step.name else {}))
            self._sync()
            self._tell("step_start", step)
            self._step_checks_failed = False
            scan0 = self.scans
            yield from self._stmt(step.stmt)
            if self.scans == scan0:  # an SFC step is active for at least one scan
                yield NextScan()
            self.last_completed = step.index
            self.step_results.setdefault(step.index, "pass")
            self._j("step_end", step=step.index, pose_deg=self.pose_deg(), measured_deg=self.measured_deg(),
                    imu_on=img.imu_on, vars=encode_vars(self.variables))
            self._sync()
            self._tell("step_end", step)
            if self._pause_requested:
                self._set_state(PAUSED, "pause requested")
                yield Until(lambda img: not self._pause_requested, what="resume")
                self._set_state(RUNNING, "resumed by the operator")
        self.step = None

    def _resume_preamble(self):
        r = self.resume
        if r.imu_on:
            self._out("imu_start", {})
        if r.pose is not None:
            self._j("log", step=r.step, line=0, message=f"resume: moving back to the pose of step {r.step}")
            for f, a in zip(FRAMES, r.pose):
                self._out("move_to", {"frame": f, "angle_deg": math.degrees(a)})
            self.setpoint = np.array(r.pose, dtype=float)
            yield NextScan()
            yield self._motion_complete(self.img.pose(), "resume move")
            yield Held(_in_position, self.station.settle_time, self.img.t + 600.0, "settle")
        else:
            yield NextScan()

    def _out(self, cmd: str, args: dict) -> None:
        self._outputs.append((cmd, args))

    def _eval(self, node: ir.Expr, dim=None, what: str = "value"):
        v = ex.evaluate(node, self.env)
        if dim is not None:
            if not isinstance(v, u.Quantity) or v.dim != dim:
                raise ex.EvalError(_loc(node), "E305", f"{what}: expected {u.dim_name(dim)}, got {ex.type_name(v)}")
            return v.value
        return v

    def _stmt(self, s: ir.Stmt):
        if isinstance(s, ir.Move):
            yield from self._move(s)
        elif isinstance(s, ir.Home):
            yield from self._move_abs({f: 0.0 for f in FRAMES}, None, True, "home")
        elif isinstance(s, ir.StartImu):
            self._out("imu_start", {})
            yield NextScan()
        elif isinstance(s, ir.StopImu):
            self._out("imu_stop", {})
            yield NextScan()
        elif isinstance(s, ir.Wait):
            d = self._eval(s.duration, u.TIME, "wait")
            yield At(self.img.t + d)
        elif isinstance(s, ir.WaitUntil):
            cond = condition(s.condition, self.env, self.img)
            timeout = self._eval(s.timeout, u.TIME, "timeout") if s.timeout is not None else math.inf
            if cond(self.img):
                return
            w = Until(cond, self.img.t + timeout, "wait until")
            yield w
            if w.timed_out:
                raise RunStop(FAULTED, "timeout", f"line {s.loc.line}: timeout after {timeout:g} s waiting until "
                                                  f"{expr_text(s.condition)}")
        elif isinstance(s, ir.Settle):
            d = self._eval(s.duration, u.TIME, "settle")
            yield from self._settle(d)
        elif isinstance(s, ir.Sample):
            d = self._eval(s.duration, u.TIME, "sample")
            w = yield from self._window(d)
            self._j("window", step=self.step_index, measurement=None, repeat=None, phase=s.name or "sample",
                    t0=w.span[0], t1=w.span[1], n=w.n, missing=w.missing,
                    seq=[w.first_seq, w.last_seq])
        elif isinstance(s, ir.Measure):
            yield from self._measure(s)
        elif isinstance(s, ir.SetVar):
            self.variables[s.name] = self._eval(s.value)
        elif isinstance(s, ir.Log):
            msg = "".join(p if isinstance(p, str) else format_value(self._eval(p)) for p in s.parts)
            self._j("log", step=self.step_index, line=s.loc.line, message=msg)
        elif isinstance(s, ir.Check):
            v = self._eval(s.condition)
            if not isinstance(v, bool):
                raise ex.EvalError(_loc(s.condition), "E304", f"expected a condition (true/false), got {ex.type_name(v)}")
            rec = {"step": self.step_index, "line": s.loc.line, "hard": s.hard, "passed": v,
                   "text": expr_text(s.condition), "message": s.message or ""}
            self.checks.append(rec)
            self._j("check", **rec)
            if not v:
                self.step_results[self.step_index] = "fail"
                if s.hard:
                    raise RunStop(ABORTED, "assert", f"line {s.loc.line}: assert failed: "
                                                     f"{s.message or expr_text(s.condition)}")
        elif isinstance(s, ir.Repeat):
            n = self._eval(s.count)
            count = int(round(_raw(n))) if isinstance(n, u.Quantity) else int(n)
            for _ in range(count):
                for b in s.body:
                    yield from self._stmt(b)
        elif isinstance(s, ir.For):
            values = self._eval(s.values)
            if not isinstance(values, list):
                values = [values]
            for v in values:
                self.variables[s.var] = v
                for b in s.body:
                    yield from self._stmt(b)
        elif isinstance(s, ir.If):
            c = self._eval(s.condition)
            for b in (s.then if c is True else s.otherwise):
                yield from self._stmt(b)
        else:  # pragma: no cover - the IR is closed
            raise AssertionError(f"unknown statement {type(s).__name__}")

    # ------------------------------------------------ motion

    def _targets(self, move: ir.Move) -> tuple[np.ndarray, np.ndarray, list]:
        """New setpoint, the commanded change (rad), and the commands to send."""
        new = self.setpoint.copy()
        rate = self._eval(move.rate, u.ANGULAR_RATE, "rate") if move.rate is not None else None
        cmds = []
        for tgt in move.targets:
            k = FRAMES.index(tgt.frame)
            a = self._eval(tgt.value, u.ANGLE, f"{tgt.frame} angle")
            args = {"frame": tgt.frame}
            if tgt.relative:
                new[k] += a
                args["delta_deg"] = math.degrees(a)
                cmd = "move_by"
            else:
                new[k] = a
                args["angle_deg"] = math.degrees(a)
                cmd = "move_to"
            if rate is not None:
                args["rate_deg_s"] = math.degrees(rate)
            cmds.append((cmd, args))
        self._last_rate = rate
        return new, new - self.setpoint, cmds

    def _track(self, delta, rate=None) -> None:
        """Feed the dead band's history with a move from the current setpoint (before it changes)."""
        if not np.any(delta):
            return
        if deadband.is_slew(self.station, delta, rate):
            self.play.slew()
        else:
            self.play.move(increment(self.geometry, self.setpoint.copy(), np.asarray(delta, dtype=float)))

    def _move(self, move: ir.Move):
        new, delta, cmds = self._targets(move)
        self._track(delta, self._last_rate)
        for cmd, args in cmds:
            self._out(cmd, args)
        old = self.setpoint
        self.setpoint = new
        yield NextScan()
        if move.wait:
            yield self._motion_complete(old, "move")

    def _move_abs(self, angles: dict[str, float], rate, wait: bool, what: str):
        old = self.setpoint.copy()
        self._track(np.array([angles.get(f, old[k]) for k, f in enumerate(FRAMES)]) - old, rate)
        for f, a in angles.items():
            self.setpoint[FRAMES.index(f)] = a
            self._out("move_to", {"frame": f, "angle_deg": math.degrees(a)})
        yield NextScan()
        if wait:
            yield self._motion_complete(old, what)

    def _motion_complete(self, old: np.ndarray, what: str) -> Transition:
        """In position on every frame, and either seen moving, at the setpoint, or given 0.5 s.

        The table's in-position bit alone is not enough: a controller may report the previous
        position as in position for a scan or two after a command.
        """
        target = self.setpoint.copy()
        delta = _wrap(target - old)
        tol = []
        for k, g in enumerate(self.station.gimbals):
            tol.append(max(g.resolution, min(g.accuracy, abs(delta[k]) / 2.0)))
        tol = np.array(tol)
        t_cmd = self.img.t
        seen = [False]
        # generous: the trapezoid time at the station's limits, twice, plus 30 s
        timeout = 30.0
        for k, g in enumerate(self.station.gimbals):
            timeout = max(timeout, 2 * g.move_time(delta[k]) + 30.0)

        def done(img: Image) -> bool:
            if not img.in_position:
                seen[0] = True
                return False
            if seen[0] or img.t - t_cmd >= 0.5:
                return True
            err = _wrap(np.array([img.outer, img.middle, img.inner]) - target)
            return bool(np.all(np.abs(err) <= tol))

        return _Motion(done, t_cmd + timeout, what, self, target)

    def _settle(self, d: float):
        w = Held(_in_position, d, self.img.t + d + 600.0, "settle")
        yield w
        if w.timed_out:
            raise RunStop(FAULTED, "timeout", f"the table did not stay in position for {d:g} s within 600 s")

    # ------------------------------------------------ sampling and measuring

    def _window(self, d: float):
        """Sample [t, t + d]: yields until the IMU has delivered a sample at or after the end."""
        img = self.img
        if not img.imu_on:
            raise RunStop(FAULTED, "imu", f"step {self.step_index}: sampling with the IMU stopped (start imu first)")
        t0 = int(round(img.t * 1e6))
        w = Window(t0, t0 + int(round(d * 1e6)), self.station.imu_rate)
        if self._batch is not None:  # this scan's samples were latched before the window opened
            w.chunks.append(self._batch)
        self.windows.append(w)
        t_end = (w.t1_us - 0.5) / 1e6
        end = Until(lambda img: img.last_t >= t_end, w.t1_us / 1e6 + WINDOW_LATENCY_S, "window")
        yield end
        self.windows.remove(w)
        w.finish()
        if end.timed_out:
            raise RunStop(FAULTED, "imu", f"the IMU sent no sample after the window end ({w.t1_us / 1e6:.3f} s)")
        return w

    def _measure(self, m: ir.Measure):
        dwell = self._default(m.dwell, "dwell", 60.0)
        settle = self._default(m.settle, "settle", self.station.settle_time)
        size = self._approach_size(m)
        back = m.design == "before-after-back"
        for r in range(1, m.repeat + 1):
            mid = self.measurement_id
            self.measurement_id += 1
            pose = self.setpoint.copy()
            new, delta, cmds = self._targets(m.move)
            expected = increment(self.geometry, pose, delta)
            sizes = []
            if m.approach is not None and not (back and r > 1):
                # (the last repeat's back window followed an excursion at this very pose)
                sizes = deadband.excursion(self.station, delta, size, pose)
                yield from self._excursion(pose, sizes, delta * 0.0, settle, "measure approach")
            history = {a: self.play.kind(i, float(expected[i])) for i, a in enumerate(AXES) if a in m.axes}
            before = yield from self._window(dwell)
            self._j("window", step=self.step_index, measurement=mid, repeat=r, phase="before",
                    t0=before.span[0], t1=before.span[1], n=before.n, missing=before.missing,
                    seq=[before.first_seq, before.last_seq])
            for cmd, args in cmds:
                self._out(cmd, args)
            self.play.move(expected)
            self.setpoint = new
            yield NextScan()
            yield self._motion_complete(pose, "measure move")
            yield from self._settle(settle)
            after = yield from self._window(dwell)
            self._j("window", step=self.step_index, measurement=mid, repeat=r, phase="after",
                    t0=after.span[0], t1=after.span[1], n=after.n, missing=after.missing,
                    seq=[after.first_seq, after.last_seq])
            windows = [before, after]
            if back:
                # back to the start pose by an excursion, so the play is re-centred at the start input
                out = deadband.excursion(self.station, delta, size, pose)
                yield from self._excursion(pose, out, delta, settle, "measure back")
                third = yield from self._window(dwell)
                self._j("window", step=self.step_index, measurement=mid, repeat=r, phase="back",
                        t0=third.span[0], t1=third.span[1], n=third.n, missing=third.missing,
                        seq=[third.first_seq, third.last_seq])
                windows.append(third)
            if back:
                w1, w2 = deadband_weights(before, after, windows[2])
                observed = after.mean() - (w1 * before.mean() + w2 * windows[2].mean())
            else:
                observed = after.mean() - before.mean()
            rec = {"id": mid, "step": self.step_index, "line": m.loc.line, "label": m.label, "repeat": r,
                   "axes": list(m.axes), "pose_deg": self.pose_deg(pose), "move_deg": self.pose_deg(delta),
                   "expected_g": {a: float(expected[i]) for i, a in enumerate(AXES)},
                   "before": before.span, "after": after.span,
                   "observed_g": {a: float(observed[i]) for i, a in enumerate(AXES)},
                   "window_n": {"before": before.n, "after": after.n},
                   "window_missing": {"before": before.missing, "after": after.missing},
                   "design": m.design, "history": history}
            if back:
                rec["back"] = windows[2].span
                rec["window_n"]["back"] = windows[2].n
                rec["window_missing"]["back"] = windows[2].missing
            if sizes:
                rec["approach_deg"] = {f: math.degrees(sizes[k]) for k, f in enumerate(FRAMES) if sizes[k]}
            self.measurements.append(rec)
            # Samples first, then the event, then fsync: a run killed after any repeat has that
            # repeat's event and every sample of its windows on disk, so its report shows it.
            self._flush_samples()
            self._j("measurement", **rec)
            if self.journal is not None:
                self.journal.sync()
            if m.return_after and not back:
                back_from = self.setpoint.copy()
                self._track(pose - back_from)
                self.setpoint = pose.copy()
                for k, f in enumerate(FRAMES):
                    if delta[k] != 0.0:
                        self._out("move_by", {"frame": f, "delta_deg": -math.degrees(delta[k])})
                yield NextScan()
                yield self._motion_complete(back_from, "measure return")
                yield from self._settle(settle)

    def _approach_size(self, m: ir.Measure) -> float | None:
        if m.approach is None or m.approach is True:
            return None
        return self._eval(m.approach, u.ANGLE, "approach")

    def _excursion(self, pose: np.ndarray, sizes, offset: np.ndarray, settle: float, what: str):
        """From pose + offset out by `sizes` and back to `pose`, each leg at the frames' limits (a slew),
        then settle: the dead band's play is re-centred at the input of `pose`."""
        out = pose + offset + np.asarray(sizes, dtype=float)
        for target in (out, pose):
            old = self.setpoint.copy()
            self.setpoint = target.copy()
            for k, f in enumerate(FRAMES):
                if target[k] != old[k]:
                    self._out("move_by", {"frame": f, "delta_deg": math.degrees(target[k] - old[k])})
            yield NextScan()
            yield self._motion_complete(old, what)
        self.setpoint = pose.copy()
        self.play.slew()
        yield from self._settle(settle)

    def _default(self, node, param: str, fallback: float) -> float:
        if node is not None:
            return self._eval(node, u.TIME, param)
        v = self.params.get(param)
        if isinstance(v, u.Quantity) and v.dim == u.TIME:
            return v.value
        return fallback


def deadband_weights(before: "Window", after: "Window", back: "Window") -> tuple[float, float]:
    """The before-after-back design's weights of before and back (engine/noise.back_weights)."""
    c = [0.5 * (w.span[0] + w.span[1]) for w in (before, after, back)]
    return back_weights(c[0], c[1], c[2])


class _Motion(Transition):
    __slots__ = ("done", "ex", "target")

    def __init__(self, done, timeout_at, what, ex_, target):
        super().__init__(timeout_at, what)
        self.done = done
        self.ex = ex_
        self.target = target

    def fire(self, img) -> bool:
        if self.done(img):
            self._check_arrival(img)
            return True
        if img.t >= self.deadline:
            raise RunStop(FAULTED, "timeout", f"{self.what}: the table did not reach its setpoint "
                                              f"{self.ex.pose_deg()} (deg) in time")
        return False


    def _check_arrival(self, img) -> None:
        """The encoders against the setpoint once the move is complete: a table that reports in
        position somewhere else (a wrong word order, a controller in the wrong units, a frame that
        never got the command) must not pass for one that got there."""
        err = _wrap(img.pose() - self.target)
        gimbals = self.ex.station.gimbals
        for k, f in enumerate(FRAMES):
            acc = gimbals[k].accuracy
            if abs(err[k]) > acc:
                raise RunStop(FAULTED, "table",
                              f"{self.what}: the {f} frame ended at {math.degrees(img.pose()[k]):.6f} deg, "
                              f"target {math.degrees(self.target[k]):.6f} deg: off by "
                              f"{math.degrees(abs(err[k])) * 3600:.4g} arcsec, outside its accuracy "
                              f"{math.degrees(acc) * 3600:.4g} arcsec")


def _in_position(img: Image) -> bool:
    return img.in_position


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _rate(args: dict):
    r = args.get("rate_deg_s")
    return None if r is None else math.radians(r)


def _signals_of(node) -> list[str]:
    out = []
    if isinstance(node, ir.Name):
        if node.kind == "signal":
            out.append(node.name)
    elif isinstance(node, ir.Unary):
        out += _signals_of(node.operand)
    elif isinstance(node, ir.Binary):
        out += _signals_of(node.left) + _signals_of(node.right)
    elif isinstance(node, ir.Call):
        for a in node.args:
            out += _signals_of(a)
    elif isinstance(node, ir.ListExpr):
        for a in node.items:
            out += _signals_of(a)
    return out
