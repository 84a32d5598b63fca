"""The scan engine: runs a checked procedure on a station, PLC style (docs/runtime.md).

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

import copy
import math
import time
import traceback
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Callable

import numpy as np

from tiltlab.engine.core.devices import DriverFault, LinkLost
from tiltlab.engine.core.interpreter import (
    Interpreter,
    MeasureSpec,
    MovePlan,
    RotationPlan,
    armed_interlocks,
    nothing,
    signals_of,
)
from tiltlab.engine.core.run.scan_timing import ScanTiming
from tiltlab.engine.core.run.sfc import At, Held, NextScan, Transition, Until
from tiltlab.engine.core.run.sequential_looks import journal_fields, verdicts
from tiltlab.engine.core.run.window_sums import WindowSums
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang import ir, signals
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.signals import AXES, FRAMES, SIGNALS
from tiltlab.engine.core.run.other_units import OtherUnits, UnitFault
from tiltlab.engine.model import gimbal, limits
from tiltlab.engine.model.criteria import window_has_data
from tiltlab.engine.model.noise import back_weights
from tiltlab.engine.model.station import Station, at_setpoint
from tiltlab.engine.model.window_samples import expected_samples
from tiltlab.engine.record import events as journal_events
from tiltlab.engine.record.run_folder import Journal, ResumePoint, SampleWriter

IDLE, RUNNING, PAUSED, COMPLETED, ABORTED, FAULTED = "idle", "running", "paused", "completed", "aborted", "faulted"

# How long a started IMU may stay silent before its interlocks are armed anyway (a real device
# needs a moment for its first frame), and how long a window waits for its last sample.
IMU_GRACE_S = 2.0
WINDOW_LATENCY_S = 2.0
SAFE_STOP_TIMEOUT_S = 60.0
SAFE_RETRY_EVERY_S = 0.5  # between tries of a safe-state command whose table link is down


class Image:
    """The process image: the inputs of one scan, latched at its start. Mutated in place every scan."""

    __slots__ = ("t", "scan", "outer", "middle", "inner", "fault", "fault_reason", "in_position", "moving",
                 "enabled", "ax", "ay", "az", "temp", "alive", "dropped", "samples", "last_t", "imu_on",
                 "frames_in_position")

    def __init__(self) -> None:
        self.t = 0.0
        self.scan = 0
        self.outer = self.middle = self.inner = 0.0
        self.fault = False
        self.fault_reason = ""
        self.in_position = True
        self.frames_in_position = (True, True, True)  # per frame, in FRAMES' order (rate mode waits on one)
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
        return signals.value(name, getattr(self, SIGNALS[name].attr))  # KeyError: unknown (E303)


# ---------------------------------------------------------------- conditions

def condition(node: ir.Expr, env: ex.Env) -> Callable[[Image], bool]:
    """A condition for per-scan use (an interlock, a `wait until`): checked once now, then asked of
    the interpreter on every scan, with the scan's image behind `env`'s signals and the variables as
    they are then.

    Raises EvalError (a DiagnosticError with the expression's place) if it is not a condition or has
    a unit error; an error on a later scan (a division by zero, a variable set to another kind) is
    the interpreter's too, with file:line:col.
    """
    _interp_bool(node, env)
    return lambda img: _interp_bool(node, env)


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
        return str(u.Quantity(node.value, node.dim, node.unit))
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


# ---------------------------------------------------------------- results


class _GaveUp(Exception):
    """A safe-state command that could not reach the table before its retries ran out."""


class RunStop(Exception):
    """Raised inside the logic to end the run: a fault, a failed assert, an abort request."""

    def __init__(self, status: str, source: str, reason: str):
        super().__init__(reason)
        self.status, self.source, self.reason = status, source, reason


class Window:
    """A sampling window [t0, t1], both ends included (as the reports read it): `t0` is the scan
    that opens it, `t1 = t0 + dwell`, so a 60 s window at 200 Hz holds 12 001 samples on the
    simulator's aligned grid (12 000 on a grid not aligned with t0: docs/run-folder.md). Times are
    compared in integer microseconds, the resolution samples.rec records them with."""

    __slots__ = ("t0_us", "t1_us", "rate", "sums", "n", "missing", "mean_g", "first_seq", "last_seq", "look",
                 "decided")

    def __init__(self, t0_us: int, t1_us: int, rate: float = 0.0):
        self.t0_us, self.t1_us, self.rate = t0_us, t1_us, rate
        # Running sums, not the batches: memory stays flat however long the window (window_sums.py).
        self.sums = WindowSums(t0_us, t1_us)
        self.n = 0
        self.missing = 0
        self.mean_g = np.full(3, np.nan)
        self.first_seq: int | None = None
        self.last_seq: int | None = None
        self.look = 0  # a sequential window: the look it ended at (0: none)
        self.decided: dict = {}  # and each measured axis's verdict there (None: not decided)

    def add(self, chunk: tuple) -> None:
        self.sums.add(chunk)

    def restart(self, rate: float) -> None:
        """Its sums from nothing, for another unit's samples at `rate` (Executor._imu_failed)."""
        self.rate = rate
        self.sums = WindowSums(self.t0_us, self.t1_us)

    def extend(self, t1_us: int) -> None:
        """A sequential window not decided at a look goes on to the next one."""
        self.t1_us = self.sums.t1_us = t1_us

    def running_mean(self) -> np.ndarray:
        """The mean so far, the window left as it is (a copy of its sums is folded)."""
        return copy.deepcopy(self.sums).mean()

    def finish(self) -> "Window":
        s = self.sums
        self.mean_g = s.mean()
        self.n = s.n
        if self.n:
            self.first_seq, self.last_seq = s.first_seq, s.last_seq
            self.missing = s.missing(self.rate)
        else:
            self.missing = expected_samples((self.t1_us - self.t0_us) / 1e6, self.rate) if self.rate else 0
        return self

    def mean(self) -> np.ndarray:
        return self.mean_g

    @property
    def span(self) -> list[float]:
        return [self.t0_us / 1e6, self.t1_us / 1e6]


def measurement_has_data(rec: dict) -> bool:
    """Whether both windows of a `measurement` record pass the coverage rule (True when the record
    does not say, as one written before `window_n` existed)."""
    wn, wm = rec.get("window_n"), rec.get("window_missing")
    if not wn or not wm:
        return True
    return all(window_has_data(int(wn[p]), int(wm[p])) for p in ("before", "after", "back") if p in wn and p in wm)


@dataclass
class RunResult:
    status: str
    reason: str
    source: str | None
    run_dir: Path | None
    samples: int  # samples written to the run folder by this run (segment)
    last_completed_step: int
    measurements: list[dict]
    checks: list[dict]
    station_time_s: float
    wall_s: float
    scans: int
    overruns: int
    safe_state_ok: bool | None
    record_errors: list[str] = field(default_factory=list)
    record_kept: list[str] = field(default_factory=list)  # what the folder holds, when errors
    step_results: dict[int, str] = field(default_factory=dict)
    report: dict | None = None  # result.json's dict, once the application layer has written the reports
    reports_not_written: object | None = None  # ... or why it could not (engine/app/reports.py)
    stopped_in_step: int | None = None  # the step under way when the run faulted or was aborted
    scan_timing: dict | None = None  # real time: wake-up lateness, work, period (engine/core/run/scan_timing.py)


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

    The drivers are used through engine/core/devices.py only. `journal` and `samples` are the run
    folder's writers (engine/record/run_folder.py); without them (a dry use in tests) nothing is written.
    `resume` starts after a completed step of an earlier segment; `t_offset` shifts this segment's
    clock so that its times follow the earlier ones.
    """

    def __init__(self, proc: ir.Procedure, station: Station, table, imu, clock, *,
                 journal: Journal | None = None, samples: SampleWriter | None = None,
                 run_dir: Path | None = None, realtime: bool = False, t_offset: float = 0.0,
                 pace: float | None = None, observer: Observer | None = None, resume: ResumePoint | None = None,
                 run_start: dict | None = None, stop_after: int | None = None,
                 other_units: OtherUnits | None = None):
        self.proc, self.station = proc, station
        # an `imus:` station's units after the first (engine/core/run/other_units.py); None: one unit
        self.other_units = other_units
        if other_units is not None:
            other_units.bind(self._j, IMU_GRACE_S)
        self.table, self.imu, self.clock = table, imu, clock
        # the unit `self.imu` is (an `imus:` station's first, until it fails under `on_unit_fault:
        # continue` and the next live one takes its place: _imu_failed) and the rate of its windows
        first = station.units[0] if station.units else station
        self._unit_name, self._unit_serial = first.unit_name, first.unit
        self._imu_rate = station.imu_rate
        self._promoted = False  # the first unit has failed and another is `self.imu`
        self._unit = None  # ... that other one's Unit (other_units.py): its live values are kept there
        self._first_samples = 0  # the samples the first unit sent: samples.rec's (run_end, the live page)
        self.journal, self.samples, self.run_dir = journal, samples, run_dir
        self._first_writer = samples  # samples.rec's: `self.samples` is another unit's once the first failed
        self.realtime = realtime
        self.t_offset = float(t_offset)
        self.pace = pace
        self.observer = observer or Observer()
        self.resume = resume
        self.stop_after = stop_after  # the last step to run (tiltlab.testing runs a range of steps)
        self.run_start = run_start or {}
        self.period = station.scan_period
        self.geometry = station.geometry
        self.img = Image()
        self.state = IDLE
        self.interp = Interpreter(proc, self, station,
                                  imu_on=bool(resume.imu_on) if resume else False,
                                  next_measurement=resume.next_measurement if resume else 1)
        self.params = self.interp.params
        self.variables: dict[str, ex.Value] = self.interp.variables
        self.env = ex.Env(self.params, None, self.img.signal, tuple(SIGNALS))
        self.env.variables = self.variables  # shared, so SetVar is seen by compiled conditions
        if resume is not None and resume.variables:
            self.variables.update(decode_vars(resume.variables))
        self.step: ir.Step | None = None
        self.step_index = 0
        self.last_completed = resume.step if resume else 0
        self._step_scan0 = 0
        self.measurements: list[dict] = []
        self.checks: list[dict] = []
        self.step_results: dict[int, str] = {}
        self.windows: list[Window] = []
        # What the live page shows of a measure (engine/app/console_server.py): the window being recorded
        # ({measurement, repeat, repeats, label, phase, t0, t1}) and the measurement's before window
        # ({measurement, t0, mean_g}), the reference its plot is drawn from.
        self.recording: dict | None = None
        self.reference: dict | None = None
        self.before: Window | None = None  # the last before window (a sequential after window's reference)
        self.interlocks: list[tuple[Callable[[Image], bool], str]] = []
        self._active: list[tuple[Callable[[Image], bool], str]] = []  # the armed ones
        self._interlock_kinds: list[frozenset] = []  # what each interlock reads (_signal_kinds)
        self._active_kinds: frozenset = frozenset()  # ... and the armed ones together
        self._active_on_samples: list[Callable[[Image], bool]] = []  # the armed ones on imu.x/y/z/temp
        self._outputs: list[tuple] = []
        self._abort: tuple[str, str] | None = None
        self._pause_requested = False
        self._imu_started_at: float | None = None
        self._imu_armed = False
        self._counters: dict[str, int] = {}
        self._last_flush = -math.inf  # station time of the last once-a-second flush; run() starts it
        self.overruns = 0
        self._consecutive_overruns = 0
        self.timing = None  # real time: a ScanTiming (engine/core/run/scan_timing.py), made by the loop
        self.scans = 0
        self._batch = None
        # wall time (perf_counter) of the observer's last tick: none yet, so the first is due at once
        # whatever the clock's origin (on Linux it counts from boot: 0.0 kept a fresh machine's first
        # tick waiting for tick_seconds after the boot)
        self._last_tick = -math.inf
        self.safe_state_ok: bool | None = None
        self.record_errors: list[str] = []  # journal/sample writes that failed after a fault
        self._safe = False  # in the safe-state sequence
        self._imu_lost: str | None = None  # why the IMU could no longer be read in the safe state
        self.stop: RunStop | None = None
        self.calibration_id = 0  # the last `calibrate:`'s number, from 1 as measurements (calibrate_run.py)

    @property
    def setpoint(self) -> np.ndarray:
        """The commanded pose (rad): the interpreter's."""
        return np.array(self.interp.pose, dtype=float)

    @setpoint.setter
    def setpoint(self, pose) -> None:
        self.interp.pose = [float(a) for a in pose]

    # ------------------------------------------------ control from outside (signal handlers, UI)

    def request_abort(self, reason: str, source: str = "signal") -> None:
        """Safe to call from a signal handler: the next scan stops the run."""
        if self._abort is None:
            self._abort = (source, reason)

    @property
    def abort_requested(self) -> bool:
        return self._abort is not None

    def request_pause(self) -> None:
        """Pause at the end of the current top-level step (a measurement is never cut in two)."""
        self._pause_requested = True

    def request_resume(self) -> None:
        self._pause_requested = False

    # ------------------------------------------------ journal helpers

    def _j(self, event: str, **fields) -> None:
        if self.journal is not None:
            try:
                rec = self.journal.write(event, self.img.t, **fields)
            except OSError as e:
                if self._safe:  # the sequence goes on; the writer lists what it lost
                    raise
                raise RunStop(FAULTED, "runtime", f"cannot write journal.jsonl: {e.strerror or e}") from None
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
        self._fsync_journal()

    def _fsync_journal(self) -> None:
        """Step boundaries, measurements and faults: the journal on the disk, not only in the page
        cache, so that a power cut loses no completed step. Not in virtual time: there every write
        still goes to the OS at once (a killed run loses nothing), the run folder is fsynced when
        closed, and a simulated run that a power cut interrupts is quickly repeated, while an fsync at
        every step would cost more than the rest of its scan loop (docs/decisions.md)."""
        if self.journal is not None and self.realtime:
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
        self._latch_table()
        if img.imu_on:
            self._latch_imu()
            if self.other_units is not None:
                try:
                    self.other_units.latch(img.t, self.t_offset)
                except UnitFault as e:
                    raise RunStop(FAULTED, "imu", str(e)) from None
        self._flush_every_second()

    def _latch_table(self) -> None:
        img = self.img
        try:
            st = self.table.status()
        except DriverFault as e:
            raise RunStop(FAULTED, "table", f"table: {e}") from None
        pos = st.positions
        # plain floats and bools: the compiled conditions compare them without numpy scalars
        img.outer, img.middle, img.inner = float(pos["outer"]), float(pos["middle"]), float(pos["inner"])
        img.frames_in_position = tuple(bool(st.in_position[f]) for f in FRAMES)
        img.in_position = all(img.frames_in_position)
        img.fault = bool(st.fault)
        img.fault_reason = st.fault_reason
        img.moving = bool(st.moving)
        img.enabled = bool(st.enabled)

    def _latch_imu(self) -> None:
        img = self.img
        try:
            batch = self.imu.read()
            alive = self.imu.alive()
        except DriverFault as e:
            self._imu_failed(f"IMU: {e}")  # returns only when the next unit took its place
            self._latch_imu()  # ... read at once: this scan's samples are its
            return
        seq = batch.seq
        n = seq.shape[0]
        if n:
            t = batch.t + self.t_offset if self.t_offset else batch.t
            accel = batch.accel
            img.ax, img.ay, img.az = accel[-1].tolist()
            img.temp = float(batch.temp[-1])
            img.samples += n
            if self._unit is None:
                self._first_samples += n
            else:
                self._unit.samples, self._unit.last_g = self._unit.samples + n, (img.ax, img.ay, img.az)
            img.last_t = float(t[-1])
            if self.samples is not None:
                self.samples.add(seq, t, accel, batch.temp, batch.gyro)
            self._batch = chunk = (t, seq, accel)
            # Open windows hold the arrays until a few thousand samples have gathered, then fold them.
            for w in self.windows:
                w.add(chunk)
            if not self._imu_armed:
                self._arm_imu()
        else:
            self._batch = None
        if batch.counters and batch.counters != self._counters:
            self._counters = dict(batch.counters)
            img.dropped = int(self._counters.get("dropped", 0))
            if self._unit is None:  # the journal's are the first unit's, as no other unit's are journalled
                self._j("imu_counters", **{k: int(v) for k, v in self._counters.items()})  # every counter
        img.alive = bool(alive)
        if self._unit is not None:
            self._unit.alive = img.alive
        if not self._imu_armed and img.t - self._imu_started_at >= IMU_GRACE_S:
            self._arm_imu()

    def _flush_every_second(self) -> None:
        img = self.img
        if img.t - self._last_flush >= 1.0 - 1e-9:
            self._last_flush = img.t
            self._flush_samples()

    def _safe_latch(self) -> str | None:
        """A scan's inputs during the safe state and the drain: the IMU is read and recorded
        whatever the table does (a dead table link must not stop the record); returns why the
        table's status could not be read, or None."""
        img = self.img
        img.t = self.now()
        img.scan = self.scans
        why = None
        try:
            self._latch_table()
        except RunStop as e:
            why = e.reason
        except Exception as e:  # a driver's own error: reported, the IMU is still read
            why = f"{type(e).__name__}: {e}"
        self._record_imu()
        self._flush_every_second()
        return why

    def _record_imu(self) -> None:
        """Read the IMU once, in the safe state: what it delivered while an action blocked is kept.
        A read that fails is noted once (in the safe state's errors) and the IMU is not read again."""
        if not self.img.imu_on or self._imu_lost is not None:
            return
        if self.other_units is not None:  # every unit's record goes on through the safe state
            try:
                self.other_units.latch(self.img.t, self.t_offset)
            except Exception:  # that unit's record ends here; the others' go on
                pass
        try:
            self._latch_imu()
        except RunStop as e:
            self._imu_lost = e.reason
        except Exception as e:
            self._imu_lost = f"IMU: {type(e).__name__}: {e}"

    def _flush_samples(self) -> None:
        if self.samples is None:
            return
        try:
            if self.other_units is not None:
                self.other_units.flush()
            self.samples.flush()
        except OSError as e:
            if self._safe:  # the sequence goes on; the writer counts what it lost
                msg = f"{self.samples.name}: {e.strerror or e}"
                if msg not in self.record_errors:
                    self.record_errors.append(msg)
            else:
                raise RunStop(FAULTED, "runtime", f"cannot write {self.samples.name}: {e.strerror or e}") from None

    def _arm_imu(self, on: bool = True) -> None:
        """Interlocks on imu.* signals hold from the IMU's first sample (or the grace time) on,
        until `stop imu`: before `start imu` the IMU is not sending, by the procedure's own intent."""
        self._imu_armed = on
        armed = armed_interlocks(self.proc.interlocks, on)
        self._active = [self.interlocks[i] for i in armed]
        self._active_kinds = frozenset().union(*(self._interlock_kinds[i] for i in armed))
        self._active_on_samples = [self.interlocks[i][0] for i in armed if "sample" in self._interlock_kinds[i]]

    def _check(self) -> None:
        """Faults and interlocks on this scan's image; raises RunStop."""
        img = self.img
        if self._abort is not None:
            source, reason = self._abort
            raise RunStop(ABORTED, source, reason)
        if img.fault:
            raise RunStop(FAULTED, "table", f"table fault: {img.fault_reason or 'fault bit set'}")
        if img.imu_on and self._imu_armed and not img.alive:
            why = getattr(self.imu, "stale_reason", None)  # a driver that can tell what happened says so
            self._imu_failed((why() if why else "") or "the IMU stopped sending samples")
        for cond, text in self._active:
            if not cond(img):
                raise RunStop(FAULTED, "interlock", f"interlock tripped: {text}")

    def _imu_failed(self, reason: str) -> None:
        """`self.imu` failed. On a station with several units under `on_unit_fault: continue`, its record
        ends (what arrived is flushed to its file), the next live unit becomes `self.imu` and this
        returns; otherwise, or when every unit has failed, the run stops (RunStop)."""
        ou = self.other_units
        if ou is None or ou.on_fault != "continue" or self._unit_name in ou.names_lost():
            raise RunStop(FAULTED, "imu", reason)  # (the last: every unit has failed, journalled once)
        self._flush_samples()
        try:
            self.imu.stop()
        except Exception:  # it failed already: its stop is a courtesy
            pass
        img = self.img
        nxt = ou.promote(self._unit_name, self._unit_serial, reason, self._first_samples, (img.ax, img.ay, img.az))
        if nxt is None:
            raise RunStop(FAULTED, "imu", f"unit {self._unit_name}: {reason} (every unit has failed)")
        self.imu, self.samples = nxt.imu, nxt.writer
        self._unit_name, self._unit_serial, self._promoted, self._unit = nxt.name, nxt.serial, True, nxt
        self._imu_rate = self.station.view(nxt.name).imu_rate
        # an open window's sums so far are the failed unit's: it starts again on the new unit's samples,
        # never a mean of two units (their mountings differ)
        for w in self.windows:
            w.restart(self._imu_rate)
        self._batch = None
        self._counters = {}
        img.alive = nxt.alive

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
        elif cmd == "rotate":
            self.table.rotate(args["frame"], math.radians(args["rate_deg_s"]))
        elif cmd == "brake":
            self.table.brake(args["frame"])
        elif cmd == "enable":
            self.table.enable()
        elif cmd == "stop":
            self.table.stop()
        elif cmd == "hold":
            self.table.hold()
        elif cmd == "imu_start":
            self.imu.start()
            if self._unit is not None:  # the unit that took the first's place: its column on the live page
                self._unit.running = True
            if self.other_units is not None:
                self.other_units.start(self.img.t)
            self.img.imu_on = True
            self._imu_started_at = self.img.t
            self._arm_imu(False)
        elif cmd == "imu_stop":
            self.imu.stop()
            if self._unit is not None:
                self._unit.running = False
            if self.other_units is not None:
                self.other_units.stop(self.img.t)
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
        self._last_flush = self.img.t  # once a second from the run's start, wherever its clock began
        self._j("run_start", **{"journal_format": journal_events.FORMAT, "procedure": self.proc.name,
                                **{k: v for k, v in self.run_start.items() if not k.startswith("_")}})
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
        lost = int(getattr(self._first_writer, "lost", 0) or 0)
        timing = self.timing.summary(self.overruns) if self.timing is not None else None
        self._guard(self._j, "run_end", status=status, reason=reason, samples=self.samples_total(),
                    last_completed_step=self.last_completed, **({"samples_not_written": lost} if lost else {}),
                    **({"scan_timing": timing} if timing else {}))
        self._guard(self._sync)
        return RunResult(status=status, reason=reason, source=source, run_dir=self.run_dir,
                         samples=self.img.samples, last_completed_step=self.last_completed,
                         measurements=self.measurements, checks=self.checks, station_time_s=self.img.t,
                         wall_s=time.perf_counter() - wall0, scans=self.scans, overruns=self.overruns,
                         safe_state_ok=self.safe_state_ok, record_errors=self.record_errors,
                         step_results=self.step_results, scan_timing=timing,
                         stopped_in_step=(self.step_index or None) if status != COMPLETED and self.step else None)

    def samples_total(self) -> int:
        return int(self.run_start.get("_samples_before", 0)) + self._first_samples

    def _compile_interlocks(self) -> None:
        for node in self.proc.interlocks:
            self.interlocks.append((condition(node, self.env), expr_text(node)))
            self._interlock_kinds.append(_signal_kinds(node))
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
        # real time: the sleep is timed, wake-up lateness apart from the scan's work (scan_timing.py)
        sleep_until = self._timed_sleep() if realtime else clock.sleep_until
        skip = self._skipper(t_first, period, tick_every, tick_seconds)
        while True:
            # 2. faults and interlocks, 3. logic: on the image latched at the start of this scan
            check()
            fresh = False
            if wait is None or wait.fire(img):
                try:
                    wait = program.send(None)
                except StopIteration:
                    write()
                    return
                fresh = True
            # 4. outputs
            if self._outputs:
                write()
            if skip is not None and not fresh:  # virtual time: skip the scans that would only record samples
                m = skip(wait, k)
                self.scans += m
                k += m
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
            sleep_until(t_next - self.t_offset)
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

    def _timed_sleep(self):
        self.timing = ScanTiming(self.clock)
        return self.timing.sleep_until

    coalesce = True  # skip quiet scans in virtual time (tests turn it off to compare with every scan run)

    def _skipper(self, t_first: float, period: float, tick_every: int, tick_seconds: float):
        """The skip of quiet scans in virtual time, or None where it does not apply.

        On a virtual clock, with drivers that say what their next scans will read (the simulators'
        `horizon()`), the scans before the next one on which anything could happen are not run one
        by one: the clock jumps to that scan, whose latch reads every sample since the last one (the
        record and the windows get the same samples, in fewer batches: window_sums.py sums them the
        same to the bit). A skipped scan is one on which, scan by scan, no interlock, fault or
        transition could fire, no samples would be flushed and no observer would tick: what the
        run records is the same as with every scan run (tests/core/test_quiet_scans.py compares them).
        An observer ticks on every `tick_every`-th scan once `tick_seconds` of wall time have passed
        since its last tick; while they have not (the skip itself takes microseconds), no scan ahead
        could tick, so none is run for it: the terminal's display, which asks for a tick every 0.1 s,
        had every 32nd scan of a virtual-time run run for ticks that the clock then refused.
        Never in real time or paced runs, nor on any driver without `horizon()` (the hardware ones).
        """
        if not self.coalesce or self.realtime or self.pace or not self.clock.virtual:
            return None
        table_h, imu_h = getattr(self.table, "horizon", None), getattr(self.imu, "horizon", None)
        if table_h is None or imu_h is None:
            return None
        peek = getattr(self.imu, "peek", None)
        img, off = self.img, self.t_offset
        ticks = getattr(type(self.observer), "tick", None) not in (None, Observer.tick)

        def skip(wait: Transition, k: int) -> int:
            """How many scans after scan k can be skipped (wait: the transition scan k left waiting,
            already tested on scan k's image)."""
            if self._abort is not None or self._outputs or type(wait) not in _FORESEEN:
                return 0
            if "now" in self._active_kinds:
                return 0  # an interlock on the clock: every scan counts
            # conditions on each sample (interlocks, a `wait until`) are tested on each skipped scan's
            # samples, peeked from the IMU before the jump (_first_on_samples)
            wait_cond = wait.cond if type(wait) is _SignalUntil and "sample" in wait.kinds else None
            on_samples = img.imu_on and (bool(self._active_on_samples) or wait_cond is not None)
            if on_samples and peek is None:
                return 0
            h = table_h()
            if h is None:
                return 0
            until = {"flags": h[0] + off, "pos": h[1] + off, "now": -math.inf}
            if img.imu_on:
                a = imu_h() if self._imu_armed else None
                if a is None:  # not yet armed (arming is a change), stopped, stalled, or no promise
                    return 0
                until["imu"], until["sample"] = a + off, (math.inf if on_samples else -math.inf)
            else:  # the IMU is not read: its signals stay as they are
                until["imu"] = until["sample"] = math.inf
            t = min(_quiet_until(wait, img, until), until["flags"], until["imu"], img.t + MAX_SKIP_S)
            for kind in self._active_kinds:
                t = min(t, until[kind])
            if self.samples is not None:  # the once-a-second flush (_flush_every_second) stays on its scan
                t = min(t, self._last_flush + 1.0 - 1e-9)
            t -= QUIET_MARGIN_S
            if not t > img.t:
                return 0
            # the next scan to run is the first at or after t (scan i is at t_first + i * period)
            i = max(k + 1, math.ceil((t - t_first) / period))
            while i > k + 1 and t_first + (i - 1) * period >= t:
                i -= 1
            if ticks and time.perf_counter() - self._last_tick >= tick_seconds:
                i = min(i, (k // tick_every + 1) * tick_every)  # every scan that may tick is run
            if on_samples and i > k + 1:
                i = self._first_on_samples(peek, wait_cond, k, i, t_first, period)
            return i - (k + 1)
        return skip

    def _first_on_samples(self, peek, wait_cond, k: int, i: int, t_first: float, period: float) -> int:
        """The first of scans k+1 … i-1 on whose image (its latest sample) an interlock on samples
        is false or `wait_cond` true, else i: that scan is then run, and trips or fires as it would
        have scan by scan. The image is set to each scan's sample in turn, and put back."""
        img, off = self.img, self.t_offset
        got = peek([t_first + j * period - off for j in range(k + 1, i)])  # each scan's clock, as _loop sets it
        if got is None:
            return k + 1
        accel, temp, due = got
        conds = self._active_on_samples
        saved = (img.ax, img.ay, img.az, img.temp)
        last = 0
        try:
            for j, n in enumerate(due, k + 1):
                if n == last:  # no new sample on scan j: its image is the one already tested
                    continue
                last = n
                img.ax, img.ay, img.az = accel[n - 1].tolist()
                img.temp = float(temp[n - 1])
                for cond in conds:
                    if not cond(img):
                        return j
                if wait_cond is not None and wait_cond(img):
                    return j
        except Exception:  # an error (the interpreter's, with its place) is raised on scan j itself
            return j
        finally:
            img.ax, img.ay, img.az, img.temp = saved
        return i

    def _drain(self) -> None:
        """Whatever the IMU delivered up to the end is kept, and everything goes to disk."""
        self.img.t = max(self.img.t, self.now())
        self._record_imu()
        self._guard(self._sync)

    # ------------------------------------------------ faults and the safe state

    def _guard(self, fn, *args, **kwargs) -> None:
        try:
            fn(*args, **kwargs)
        except Exception as e:
            msg = f"{type(e).__name__}: {e}"
            if msg not in self.record_errors:  # a full disk refuses every write: say it once
                self.record_errors.append(msg)

    def _fault(self, status: str, source: str, reason: str, trace: str | None = None) -> None:
        self.img.t = max(self.img.t, self.now())  # a read that blocked before it failed took time
        extra = {"traceback": trace} if trace else {}
        self._guard(self._j, "fault", step=self.step_index, reason=reason, source=source, **extra)
        self._guard(self._sync)
        self._safe_state()

    def _safe_state(self) -> None:
        self._safe = True
        actions, errors = [], []
        self._outputs = []
        # A command that cannot reach the table (its link is down) is tried again on a reopened
        # link until this time: a link back within it still gets the table stopped, where it would
        # otherwise carry on to its setpoint (the controller's own watchdog aside, docs/stations.md).
        deadline = self.now() + self.station.safe_state_retry_s
        for action in self.station.safe_state:
            try:
                if action == "stop":
                    self._command(action, self.table.stop, deadline)
                    why = self._scan_until(lambda img: not img.moving and img.in_position, SAFE_STOP_TIMEOUT_S,
                                           f"the table did not come to rest in {SAFE_STOP_TIMEOUT_S:g} s")
                    if why:
                        errors.append(f"stop: {why}")
                elif action == "hold":
                    self._command(action, self.table.hold, deadline)
                elif action == "disable":
                    self._command(action, self.table.disable, deadline)
                elif action == "home":

                    def home():
                        for f in FRAMES:  # absolute targets: sending them again on a retry is harmless
                            self.table.move_to(f, 0.0, None)

                    self._command(action, home, deadline)
                    tol = np.array([max(g.accuracy, g.resolution) for g in self.station.gimbals])

                    def at_home(img):
                        err = _wrap(np.array([img.outer, img.middle, img.inner]))
                        return img.in_position and not img.moving and bool(np.all(np.abs(err) <= tol))
                    # a faulted controller ignores motion commands: then home is not reached, and says so
                    why = self._scan_until(at_home, 600.0, "the table did not reach 0 deg")
                    if why:
                        errors.append(f"home: {why} (at {self.measured_deg()} deg)")
                elif action == "stop imu":
                    if self.img.imu_on:
                        self._record_imu()
                        self.imu.stop()
                        if self.other_units is not None:
                            self.other_units.stop(self.img.t)
                        self.img.imu_on = False
                actions.append(action)
            except _GaveUp as e:
                actions.append(action)
                errors.append(f"{action}: {e}")
            except Exception as e:  # keep going: every later action is still worth trying
                actions.append(action)
                errors.append(f"{action}: {type(e).__name__}: {e}")
            # an action that blocked (a driver waiting out its timeouts) held up the scans: what the
            # IMU sent meanwhile is read now, so the record goes on through the whole sequence
            self._record_imu()
        if self._imu_lost is not None:
            errors.append(f"the IMU could not be read during the safe state ({self._imu_lost}); "
                          "samples end there")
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
        self.img.t = max(self.img.t, self.now())  # the event's own time: the sequence took time
        self._guard(self._j, "safe_state", **fields)
        self._guard(self._sync)

    def _command(self, action: str, send: Callable[[], None], deadline: float) -> None:
        """Send one safe-state command. While the table cannot be reached (LinkLost) it is tried
        again SAFE_RETRY_EVERY_S after each failed try, the link reopened before each retry and the
        IMU recorded in between, until `deadline`; then _GaveUp says so. Each try of a command whose first one
        failed is journalled (`safe_state_try`)."""
        n = 0
        while True:
            n += 1
            try:
                send()
            except LinkLost as e:
                self.img.t = max(self.img.t, self.now())  # the try took the driver's timeouts
                self._guard(self._j, "safe_state_try", **{"action": action, "try": n, "ok": False, "error": str(e)})
                if self.img.t >= deadline - 0.5 * self.period:  # (the last wait ends at the deadline)
                    raise _GaveUp(f"not carried out: the table's link did not come back within "
                                  f"{self.station.safe_state_retry_s:g} s ({n} {'try' if n == 1 else 'tries'}, "
                                  f"the link reopened before each retry): {e}") from None
                self._record_until(min(self.img.t + SAFE_RETRY_EVERY_S, deadline))
                reopen = getattr(self.table, "reopen", None)  # a driver on a link has one
                if reopen is not None:
                    reopen()
                continue
            if n > 1:
                self.img.t = max(self.img.t, self.now())
                self._guard(self._j, "safe_state_try", **{"action": action, "try": n, "ok": True})
            return

    def _record_until(self, t_end: float) -> None:
        """Scans that record the IMU and nothing else, the last one at t_end: the table's link is
        down, and a status read would only wait out the driver's timeouts again."""
        t_scan = self.img.t
        while t_scan < t_end:
            t_scan = min(t_scan + self.period, t_end)
            self.clock.sleep_until(t_scan - self.t_offset)
            self.img.t = max(self.img.t, self.now())
            self.img.scan = self.scans
            self._record_imu()
            self._flush_every_second()

    def _scan_until(self, cond, timeout: float, timeout_text: str) -> str | None:
        """Scans (latching, recording samples) without step logic, until cond: None when it holds,
        else why not: `timeout_text` after `timeout` s, or the real cause at once when the table's
        status cannot be read (waiting out the timeout on a dead link would only hide it)."""
        t_end = self.img.t + timeout
        t_scan = self.img.t
        for _ in range(int(timeout / self.period) + 2):
            t_scan += self.period
            self.clock.sleep_until(t_scan - self.t_offset)
            why = self._safe_latch()
            if why is not None:
                return f"the table's status could not be read ({why})"
            if cond(self.img):
                return None
            if self.img.t >= t_end:
                return timeout_text
        return timeout_text

    # ------------------------------------------------ the program: steps and statements

    def _program(self):
        if self.resume is not None:
            yield from self._resume_preamble()
        yield from self.interp.program(self.resume.step + 1 if self.resume else 1, self.stop_after)
        self.step = None

    def _resume_preamble(self):
        r = self.resume
        if r.imu_on:
            self._out("imu_start", {})
        if r.pose is not None:
            self._j("log", step=r.step, line=0, message=f"resume: moving back to the pose of step {r.step}")
            for f, a in zip(FRAMES, r.pose):
                self._out("move_to", {"frame": f, "angle_deg": math.degrees(a)})
            old = self.setpoint
            self.setpoint = np.array(r.pose, dtype=float)
            yield NextScan()
            yield self._motion_complete(old, "resume move")
            yield Held(_in_position, self.station.settle_time, self.img.t + 600.0, "settle")
        else:
            yield NextScan()

    def _out(self, cmd: str, args: dict) -> None:
        self._outputs.append((cmd, args))

    # ------------------------------------------------ the interpreter's back end (engine/core/interpreter.py)

    symbolic = False  # an `if` takes the branch its condition gives

    def evaluate(self, node: ir.Expr):
        return ex.evaluate(node, self.env), False

    def statement(self, s: ir.Stmt) -> None:
        pass

    def recover(self, s: ir.Stmt, error) -> bool:
        return False  # an error ends the run (aborted, with file:line:col)

    def loop(self, s: ir.Stmt, iterations: int, body: tuple) -> None:
        pass

    def fork(self):  # pragma: no cover - only a symbolic back end explores both branches
        raise AssertionError("the runtime does not fork")

    restore = join = fork

    def step_start(self, step: ir.Step):
        self.step, self.step_index = step, step.index
        self._j("step_start", step=step.index, line=step.loc.line, text=step.text, pose_deg=self.pose_deg(),
                **({"name": step.name} if step.name else {}))
        self._sync()
        self._tell("step_start", step)
        self._step_scan0 = self.scans
        return nothing()

    def step_end(self, step: ir.Step):
        img = self.img
        if self.scans == self._step_scan0:  # an SFC step is active for at least one scan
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

    def limits(self, plan: MovePlan) -> None:
        # the table's controller refuses what is beyond its limits (a fault); `check` told before. A move
        # too slow to end within max_duration (`at 1e-300 deg/s`) is refused here, before it is sent.
        self._within_limit(max(g.move_time(d, plan.rate) for g, d in zip(self.station.gimbals, plan.delta)),
                           f"step {self.step_index}: {plan.what}")

    def _within_limit(self, seconds: float, what: str) -> None:
        """Refuse, before it starts, a wait, window or move longer than the station's max_duration:
        a run reached without `tiltlab check` (E411) must not hang (engine/model/limits.py)."""
        if limits.too_long(seconds, self.station.max_duration):
            raise RunStop(FAULTED, "timeout", limits.too_long_message(what, seconds, self.station.max_duration))

    def move(self, plan: MovePlan, wait: bool):
        rate = {"rate_deg_s": math.degrees(plan.rate)} if plan.rate is not None else {}
        for t in plan.targets:
            frame = FRAMES[t.frame]
            if t.relative:
                self._out("move_by", {"frame": frame, "delta_deg": math.degrees(t.value), **rate})
            else:
                self._out("move_to", {"frame": frame, "angle_deg": math.degrees(t.value), **rate})
        yield NextScan()
        if wait:
            yield self._motion_complete(np.array(plan.old), plan.what, plan.rate)

    def rotation_limits(self, plan: RotationPlan) -> None:
        # the table refuses a rate beyond its limit (a fault); a timed segment longer than max_duration
        # is refused here, before it starts (as a move)
        if plan.duration_s is not None:
            self._within_limit(plan.ramp_s + plan.duration_s, f"step {self.step_index}: {plan.what}")

    def rotate(self, plan: RotationPlan):
        """The rate on this scan's outputs, then the ramp at max_accel; with a duration, the time at the
        rate and the brake: returns the encoder angle the frame came to rest at."""
        t_cmd = self.img.t
        self._out("rotate", {"frame": FRAMES[plan.frame], "rate_deg_s": math.degrees(plan.rate), **plan.sampled_as})
        yield NextScan()
        yield At(t_cmd + plan.ramp_s + (plan.duration_s or 0.0), plan.what)
        if plan.duration_s is None:
            return None
        return (yield from self._brake(plan))

    def stop_rotation(self, plan: RotationPlan):
        return (yield from self._brake(plan))

    def _brake(self, plan: RotationPlan):
        """The frame's rate to zero; until it is in position (seen out of it, or given 0.5 s, as after a
        move); its encoder then is where the segment left it."""
        k = plan.frame
        frame = FRAMES[k]
        t_cmd = self.img.t
        self._out("brake", {"frame": frame})
        yield NextScan()
        seen = [False]

        def at_rest(img: Image) -> bool:
            if not img.frames_in_position[k]:
                seen[0] = True
                return False
            return seen[0] or img.t - t_cmd >= 0.5

        g = self.station.gimbals[k]
        timeout = 2 * max(abs(plan.rate), abs(plan.from_rate)) / g.max_accel + 30.0
        w = Until(at_rest, t_cmd + timeout, f"{plan.what}: at rest")
        yield w
        if w.timed_out:
            raise RunStop(FAULTED, "timeout", f"{plan.what}: the {frame} frame did not come to rest "
                                              f"within {timeout:g} s of its brake")
        return float(self.img.pose()[k])

    def imu_power(self, s: ir.Stmt, on: bool):
        self._out("imu_start" if on else "imu_stop", {})
        yield NextScan()

    def no_imu(self, s: ir.Stmt, what: str) -> None:
        raise RunStop(FAULTED, "imu", f"step {self.step_index}: sampling with the IMU stopped (start imu first)")

    def wait(self, seconds: float):
        self._within_limit(seconds, f"step {self.step_index}: wait")
        yield At(self.img.t + seconds)

    def wait_until(self, s: ir.WaitUntil, timeout: float | None):
        cond = condition(s.condition, self.env)
        timeout = math.inf if timeout is None else timeout
        if cond(self.img):
            return
        w = _SignalUntil(cond, self.img.t + timeout, "wait until", _signal_kinds(s.condition))
        yield w
        if w.timed_out:
            raise RunStop(FAULTED, "timeout", f"line {s.loc.line}: timeout after {timeout:g} s waiting until "
                                              f"{expr_text(s.condition)}")

    def settle(self, d: float):
        self._within_limit(d, f"step {self.step_index}: settle")
        w = Held(_in_position, d, self.img.t + d + 600.0, "settle")
        yield w
        if w.timed_out:
            raise RunStop(FAULTED, "timeout", f"the table did not stay in position for {d:g} s within 600 s")

    def sample(self, s: ir.Stmt, seconds: float, phase: str, measurement=None, stop=None):
        self._within_limit(seconds, f"line {s.loc.line}: the {phase} window")
        mid, r = measurement if measurement is not None else (None, None)
        if measurement is not None:
            self.recording = {"measurement": mid, "repeat": r, "repeats": getattr(s, "repeat", 1),
                              "label": getattr(s, "label", None), "phase": phase, "t0": self.img.t,
                              "t1": self.img.t + seconds}
            if phase == "before":
                self.reference = {"measurement": mid, "t0": self.img.t, "mean_g": None}
        try:
            w = yield from self.window(seconds, stop)
        finally:
            self.recording = None
        if phase == "before" and self.reference is not None and self.reference["measurement"] == mid:
            self.reference = dict(self.reference, mean_g=[float(v) for v in w.mean()])
        if phase == "before":
            self.before = w  # what a sequential after window is judged against
        self._j("window", step=self.step_index, measurement=mid, repeat=r, phase=phase,
                t0=w.span[0], t1=w.span[1], n=w.n, missing=w.missing, seq=[w.first_seq, w.last_seq])
        return w

    def check(self, s: ir.Check, passed: bool, live: bool):
        rec = {"step": self.step_index, "line": s.loc.line, "hard": s.hard, "passed": passed,
               "text": expr_text(s.condition), "message": s.message or ""}
        self.checks.append(rec)
        self._j("check", **rec)
        if not passed:
            self.step_results[self.step_index] = "fail"
            if s.hard:
                raise RunStop(ABORTED, "assert", f"line {s.loc.line}: assert failed: "
                                                 f"{s.message or expr_text(s.condition)}")
        return nothing()

    def branch(self, s: ir.If, taken: str) -> None:
        self._j("branch", step=self.step_index, line=s.loc.line, taken=taken)

    def log(self, s: ir.Log, message: str):
        self._j("log", step=self.step_index, line=s.loc.line, message=message)
        return nothing()

    def measured(self, spec: MeasureSpec, before: "Window", after: "Window", back: "Window | None" = None):
        if back is not None:  # the before-after-back design: before and back weighted to the after time
            w1, w2 = deadband_weights(before, after, back)
            observed = after.mean() - (w1 * before.mean() + w2 * back.mean())
        else:
            observed = after.mean() - before.mean()
        # the plan `tiltlab check` predicted (engine/record/measurement.py), and the windows
        rec = spec.planned(self.step_index).journal()
        rec.update(before=before.span, after=after.span,
                   observed_g={a: float(observed[i]) for i, a in enumerate(AXES)},
                   window_n={"before": before.n, "after": after.n},
                   window_missing={"before": before.missing, "after": after.missing})
        if back is not None:
            rec["back"] = back.span
            rec["window_n"]["back"] = back.n
            rec["window_missing"]["back"] = back.missing
        if spec.sequential is not None and after.look:
            rec["sequential"] = journal_fields(spec.sequential, spec.dwell, after.look, after.decided)
        if self.station.units:
            rec["units"] = self._units_record(spec)
        self.measurements.append(rec)
        # durable: a run killed after any repeat has that repeat's event and every sample of its
        # windows on disk, so its report shows it
        self.record("measurement", rec, durable=True)
        return nothing()

    def _units_record(self, spec: MeasureSpec) -> dict:
        """Each unit's own increment of the measure's move (its mounting and output convention), and
        whether it was still recorded: what the report judges per unit (reports/analysis/units.py)."""
        lost = set(self.other_units.names_lost()) if self.other_units is not None else set()
        pose, delta = np.asarray(spec.pose, dtype=float), np.asarray(spec.move.delta, dtype=float)
        out = {}
        for view in self.station.units:
            inc = gimbal.increment(view.geometry, pose, delta)
            out[view.unit_name] = {"unit": view.unit, "expected_g": {a: float(inc[k]) for k, a in enumerate(AXES)},
                                   **({"lost": True} if view.unit_name in lost else {})}
        return out

    def record(self, event: str, fields: dict, durable: bool = False) -> None:
        """`event` in the journal. `durable` (a measurement, a calibration position): the samples
        before it flushed first, and the journal fsynced after it."""
        if durable:
            self._flush_samples()
        self._j(event, **fields)
        if durable:
            self._fsync_journal()

    def calibration(self, spec):  # engine/core/run/calibrate_run.py: the journal's calibration events
        # start-up: the calibration's modules (through calibrate_check) only where a procedure calibrates
        from tiltlab.engine.core.run.calibrate_run import started

        started(self, spec)
        return nothing()

    def calibration_window(self, spec, k: int):
        # start-up: as in `calibration`
        from tiltlab.engine.core.run.calibrate_run import window

        return window(self, spec, k)

    # ------------------------------------------------ motion

    def _motion_complete(self, old: np.ndarray, what: str, rate: float | None = None) -> Transition:
        """In position on every frame, and either seen moving, at the setpoint, or given 0.5 s.

        The table's in-position bit alone is not enough: a controller may report the previous
        position as in position for a scan or two after a command.
        """
        target = self.setpoint
        delta = _wrap(target - old)
        tol = np.array([g.setpoint_tolerance(delta[k]) for k, g in enumerate(self.station.gimbals)])
        t_cmd = self.img.t
        seen = [False]
        # generous: the trapezoid time of the move as commanded (its rate, the whole way: an absolute
        # target on a continuous frame is not reached the short way round), twice, plus 30 s
        timeout = 30.0
        for k, g in enumerate(self.station.gimbals):
            timeout = max(timeout, 2 * g.move_time(target[k] - old[k], rate) + 30.0)

        def done(img: Image) -> bool:
            if not img.in_position:
                seen[0] = True
                return False
            if seen[0] or img.t - t_cmd >= 0.5:
                return True
            return at_setpoint((img.outer, img.middle, img.inner), target, tol)

        return _Motion(done, t_cmd + timeout, what, self, target, t_cmd)

    # ------------------------------------------------ sampling

    def window(self, d: float, stop=None):
        """Sample [t, t + d]: yields until the IMU has delivered a sample at or after the end; the
        Window, not journalled (`sample` journals its own). `stop` (a measure's after window with
        `stop_when_decided`, engine/model/statistics/sequential.py): the window ends at the first of its looks at
        which every measured axis is decided, against the before window (`self.before`)."""
        img = self.img
        if not img.imu_on:
            raise RunStop(FAULTED, "imu", f"step {self.step_index}: sampling with the IMU stopped (start imu first)")
        t0 = int(round(img.t * 1e6))
        ends = [t0 + int(round(tau * 1e6)) for tau in stop.looks_s[:-1]] if stop is not None else []
        ends.append(t0 + int(round(d * 1e6)))  # the last look: the whole dwell, as without a test
        w = Window(t0, ends[0], self._imu_rate)
        if self._batch is not None:  # this scan's samples were latched before the window opened
            w.add(self._batch)
        self.windows.append(w)
        k = 0
        while k < len(ends):
            # once another unit took the first's place (_imu_failed) the looks' increments and noise
            # models are not its own: no look is taken, the window runs on to its whole dwell
            k = len(ends) if self._promoted and k else k + 1
            w.extend(ends[k - 1])
            t_end = (w.t1_us - 0.5) / 1e6
            end = _WindowEnd(t_end, w.t1_us / 1e6 + WINDOW_LATENCY_S)
            yield end
            if end.timed_out or stop is None:
                break
            if self._promoted:
                continue
            before = self.before
            w.look, w.decided = k, verdicts(self.station.noise_models, stop, before.span, before.mean(), w.span,
                                            w.running_mean())
            if all(v is not None for v in w.decided.values()):
                break
        self.windows.remove(w)
        w.finish()
        if end.timed_out:
            raise RunStop(FAULTED, "imu", f"the IMU sent no sample after the window end ({w.t1_us / 1e6:.3f} s)")
        return w


# ---------------------------------------------------------------- quiet scans (Executor._skipper)

# A skip spans at most this long: within the IMU simulator's compute chunk (2 s: its samples stay
# the same bit for bit), and an abort from a signal handler is seen within it (a millisecond of wall).
MAX_SKIP_S = 1.0
QUIET_MARGIN_S = 1e-6  # skipped scans end this far before anything could fire: rounding never skips one

# What each signal's value rests on, as Executor._skipper's `until` names it: the table's status
# flags, its positions, the IMU's liveness and counters, each new sample, or the clock itself.
_KIND = {"table.fault": "flags", "table.in_position": "flags", "table.outer": "pos", "table.middle": "pos",
         "table.inner": "pos", "imu.alive": "imu", "imu.dropped": "imu", "imu.x": "sample", "imu.y": "sample",
         "imu.z": "sample", "imu.temp": "sample", "clock.t": "now"}


def _signal_kinds(node: ir.Expr) -> frozenset:
    """What a condition's value rests on: the kinds of the signals it reads (variables and
    parameters change only by statements, never between two scans of the same wait)."""
    return frozenset(_KIND.get(n, "now") for n in signals_of(node))


class _WindowEnd(Until):
    """A window's end: the IMU has delivered a sample at or after `t_end`."""

    __slots__ = ("t_end",)

    def __init__(self, t_end: float, timeout_at: float):
        super().__init__(lambda img: img.last_t >= t_end, timeout_at, "window")
        self.t_end = t_end


class _SignalUntil(Until):
    """`wait until`: an Until whose condition reads the signals of `kinds` only."""

    __slots__ = ("kinds",)

    def __init__(self, cond, timeout_at: float, what: str, kinds: frozenset):
        super().__init__(cond, timeout_at, what)
        self.kinds = kinds


def _quiet_until(wait: Transition, img: Image, until: dict) -> float:
    """The earliest time at which `wait`, tested on scan k's image and not fired, could fire, given
    that the inputs of each kind stay as on scan k until `until[kind]`; -inf when it cannot tell.
    A skipped scan must leave a transition as it was, so the ones with state (a TON, a move's
    `seen`) are answered only where that state cannot change while the inputs stay the same."""
    tp = type(wait)
    if tp is At:
        return wait.t_end
    if tp is _WindowEnd:  # a simulated IMU sends no sample from the future: last_t <= the scan's t
        return min(wait.t_end if img.imu_on else math.inf, wait.deadline - 1e-9)
    if tp is _SignalUntil:
        return min([wait.deadline - 1e-9, *(until[kind] for kind in wait.kinds)])
    if tp is Held and wait.cond is _in_position:
        t = min(until["flags"], wait.deadline - 1e-9)
        if img.in_position:
            if wait.ton.start is None:
                return -math.inf
            t = min(t, wait.ton.start + wait.ton.pt - 1e-9)
        return t
    if tp is _Motion:
        # not in position: done() only notes it (seen, already noted on scan k) until the flags change;
        # in position and not done: it may become so by the time since the command or the encoders
        t = min(until["flags"], wait.deadline - 1e-9)
        if img.in_position:
            t = min(t, wait.t_cmd + 0.5, until["pos"])
        return t
    return -math.inf


def deadband_weights(before: "Window", after: "Window", back: "Window") -> tuple[float, float]:
    """The before-after-back design's weights of before and back (engine/noise.back_weights)."""
    c = [0.5 * (w.span[0] + w.span[1]) for w in (before, after, back)]
    return back_weights(c[0], c[1], c[2])


class _Motion(Transition):
    __slots__ = ("done", "ex", "target", "t_cmd")

    def __init__(self, done, timeout_at, what, ex_, target, t_cmd=-math.inf):
        super().__init__(timeout_at, what)
        self.done = done
        self.ex = ex_
        self.target = target
        self.t_cmd = t_cmd  # done() may answer by the time since the command (0.5 s) while in position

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
            # the encoders read in whole counts: a frame within its accuracy reads up to half a count
            # further off
            if abs(err[k]) > acc + 0.5 * gimbals[k].resolution:
                raise RunStop(FAULTED, "table",
                              f"{self.what}: the {f} frame ended at {math.degrees(img.pose()[k]):.6f} deg, "
                              f"target {math.degrees(self.target[k]):.6f} deg: off by "
                              f"{math.degrees(abs(err[k])) * 3600:.4g} arcsec, outside its accuracy "
                              f"{math.degrees(acc) * 3600:.4g} arcsec")


_FORESEEN = (At, _WindowEnd, _SignalUntil, Held, _Motion)  # the transitions _quiet_until can answer for


def _in_position(img: Image) -> bool:
    return img.in_position


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _rate(args: dict):
    r = args.get("rate_deg_s")
    return None if r is None else math.radians(r)
