"""The one interpreter of the procedure IR: what each statement means, written once.

`tiltlab check` and `tiltlab run` execute a procedure with this module. The interpreter owns the
meaning of a procedure: the commanded pose, the variables, whether the IMU was started, the
defaults (a measure's dwell and settle), how `repeat`, `for`, `if`, `set`, `wait`, `settle`,
`sample`, `measure`, `move`/`home`, `assert`/`expect` and `log` evaluate their expressions, which
values are errors (an `if` on a number, a `repeat` of 2.5 times, a negative duration), the order in
which a measure approaches, samples, moves, settles, samples again and goes back (its `approach`,
`design` and `return` options), the dead band's history along the commanded path
(engine/model/deadband.py), and which interlocks are armed (those on imu.* signals only while the IMU
runs). A back end supplies what a station does:

- engine/core/check/checker.py (`_Checker`), a symbolic station: poses, an estimated clock, the model's
  increments, the station's limits; each finding is a diagnostic and the walk goes on;
- engine/core/run/executor.py (`Executor`), the scan loop: each primitive is a generator that queues driver
  commands and yields `sfc.Transition`s until the station has done it; an error ends the run.

Every statement is a generator (`yield from`), so that the runtime's back end can wait between
scans; the checker's primitives never yield. The back-end primitives are listed in `Backend`.

Adding a statement: its IR node (engine/lang/ir.py), its parsing (engine/lang/statement_parser.py
or, for a block, engine/lang/parser.py), one branch in `Interpreter._stmt` below that evaluates its
expressions with `quantity`/`duration`/`condition` and calls back-end primitives; a new primitive is
a method on `Backend` with one implementation in each back end. Adding a measure option: a field on
`ir.Measure` (parsed in engine/lang/parser.py), read in `Interpreter.measure`, where the sequence of
one repeat is spelt out; pass what a back end must know through `MeasureSpec` (the checker judges it
in `_Checker.measured`, the runtime journals it in `Executor.measured`); what
both record of it is `MeasureSpec.planned` (engine/record/measurement.py), predicted and journalled alike.
tests/core/test_equivalence.py then proves the two back ends agree: add the option to its generator.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Generator, Protocol

import numpy as np

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.model import deadband, gimbal
from tiltlab.engine.model.statistics import sequential
from tiltlab.engine.model.pose_target import solve_params
from tiltlab.engine.record.measurement import PlannedMeasurement

DEFAULT_DWELL_S = 60.0  # a measure's sampling window when neither it nor params.dwell give one
DEFAULT_BOUND_G = 1e-6  # a measure's bound when params.bound gives none: the resolution class of the paper

Gen = Generator[object, None, object]


# ---------------------------------------------------------------- records handed to the back ends

@frozen
class Target:
    frame: int  # index into FRAMES
    value: float  # rad: the absolute angle (`to`) or the step (`by`)
    relative: bool
    node: ir.Expr  # where it is written (for diagnostics)
    live: bool = False  # depends on a live signal (the checker's stand-in value)


@frozen
class MovePlan:
    """A move, evaluated: the targets, an optional rate (rad/s), the pose before and after (rad)."""

    targets: tuple[Target, ...]
    rate: float | None
    rate_node: ir.Expr | None
    old: tuple[float, float, float]
    new: tuple[float, float, float]
    what: str = "move"  # move | home | measure move | measure return

    @property
    def delta(self) -> tuple[float, float, float]:
        """The commanded change per frame; a relative step is exactly the step written."""
        d = [n - o for n, o in zip(self.new, self.old)]
        for t in self.targets:
            if t.relative:
                d[t.frame] = t.value
        return (d[0], d[1], d[2])


@frozen
class RotationPlan:
    """A rate segment's start (`rotate`) or end (`stop`), evaluated. The ramp is the frame's own
    acceleration limit (max_accel) from the rate before to the new one; the segment's time at its
    rate is `duration_s` (None: until `stop FRAME`). A `stop` is a plan of rate 0, no duration."""

    frame: int  # index into FRAMES
    rate: float  # rad/s, signed: the direction
    from_rate: float  # rad/s: the frame's rate before (0 unless it was already rotating)
    ramp_s: float  # |rate - from_rate| / max_accel
    duration_s: float | None
    angle: float  # rad: the frame's angle when its rate segment began (the interpreter's setpoint)
    stmt: "ir.Rotate | ir.StopFrame"

    @property
    def what(self) -> str:
        return f"rotate {FRAMES[self.frame]}" if isinstance(self.stmt, ir.Rotate) else f"stop {FRAMES[self.frame]}"

    @property
    def sampled_as(self) -> dict:
        """`{"sampled_as": NAME}` for the `rotate` command of a measured segment (`… as NAME`), else {}:
        the journal's mark of which window is whose (reports/analysis/gyro.py)."""
        name = getattr(self.stmt, "name", None) if isinstance(self.stmt, ir.Rotate) else None
        return {"sampled_as": name} if name else {}


@frozen
class MeasureSpec:
    """One repeat of a measure, as the interpreter decided it."""

    stmt: ir.Measure
    id: int  # 1-based over the run (continued across a resume)
    repeat: int  # 1-based
    dwell: float  # s
    settle: float  # s
    pose: tuple[float, float, float]  # rad, before the move
    move: MovePlan
    expected_g: tuple[float, float, float]  # the model's exact increment on x, y, z
    history: dict  # measured axis -> first-step | continuation | reversal (engine/model/deadband.py)
    approach: tuple = ()  # rad per frame: the excursion made before the before window (`approach`)
    back: tuple = ()  # rad per frame: the excursion of the before-after-back design's return
    spread: float | None = None  # rad: the measure's `spread`, when it has one
    sequential: "sequential.SequentialPlan | None" = None  # `stop_when_decided`: the after window's test
    design: str = "before-after"  # the measure's `design:`, or the station's default for it (`design_of`)

    def planned(self, step: int) -> PlannedMeasurement:
        """The record both back ends give on: the checker's prediction, the runtime's journal event."""
        s = self.stmt
        delta = self.move.delta
        return PlannedMeasurement(
            id=self.id, step=step, line=s.loc.line, label=s.label, repeat=self.repeat, axes=tuple(s.axes),
            pose_deg={f: math.degrees(float(self.pose[k])) for k, f in enumerate(FRAMES)},
            move_deg={f: math.degrees(float(delta[k])) for k, f in enumerate(FRAMES)},
            expected_g={a: float(self.expected_g[k]) for k, a in enumerate(AXES)},
            design=self.design, history=dict(self.history),
            approach_deg={FRAMES[k]: math.degrees(v) for k, v in enumerate(self.approach) if v},
            spread_deg=math.degrees(self.spread) if self.spread is not None else None)


class Backend(Protocol):
    """What a station does for the interpreter. Primitives returning `Gen` are generators."""

    symbolic: bool  # True: explore both branches of an `if` on a live value (the checker)

    def evaluate(self, node: ir.Expr) -> tuple[ex.Value, bool]: ...  # value, and whether it is live
    def statement(self, s: ir.Stmt) -> None: ...  # counted before each statement (the checker's budget)
    def recover(self, s: ir.Stmt, error: DiagnosticError) -> bool: ...  # True: noted, go on
    def loop(self, s: ir.Stmt, iterations: int, body: tuple) -> None: ...  # before a loop runs
    def step_start(self, step: ir.Step) -> Gen: ...
    def step_end(self, step: ir.Step) -> Gen: ...
    def limits(self, plan: MovePlan) -> None: ...  # raises before anything is commanded
    def move(self, plan: MovePlan, wait: bool) -> Gen: ...
    def rotation_limits(self, plan: RotationPlan) -> None: ...  # raises before the rate is commanded
    # `rotate`: the rate commanded, the ramp waited; with a duration, the time at the rate, the brake and
    # the rest: returns the angle the frame came to rest at (rad); without, returns None
    def rotate(self, plan: RotationPlan) -> Gen: ...
    def stop_rotation(self, plan: RotationPlan) -> Gen: ...  # `stop`: the brake and the rest; the rest angle
    def imu_power(self, s: ir.Stmt, on: bool) -> Gen: ...
    def no_imu(self, s: ir.Stmt, what: str) -> None: ...  # raises: sampling with the IMU stopped
    def wait(self, seconds: float) -> Gen: ...
    def wait_until(self, s: ir.WaitUntil, timeout: float | None) -> Gen: ...
    def settle(self, seconds: float) -> Gen: ...
    # `stop`: a measure's after window with a sequential test (engine/model/statistics/sequential.py): the runtime
    # ends it at the first look that decides; the checker takes the whole window (the longest)
    def sample(self, s: ir.Stmt, seconds: float, phase: str, measurement: tuple[int, int] | None = None,
               stop: "sequential.SequentialPlan | None" = None) -> Gen: ...
    def measured(self, spec: MeasureSpec, before, after, back=None) -> Gen: ...
    def calibration(self, spec) -> Gen: ...  # a `calibrate:`'s plan (engine/core/calibrate.CalibrationSpec)
    def calibration_window(self, spec, k: int) -> Gen: ...  # the dwell at position k
    def window(self, seconds: float) -> Gen: ...  # a sampling window, unjournalled: the runtime's Window (checker: None)
    def record(self, event: str, fields: dict, durable: bool = False) -> None: ...  # an event of the run's record
    def check(self, s: ir.Check, passed: bool, live: bool) -> Gen: ...
    def log(self, s: ir.Log, message: str) -> Gen: ...
    def fork(self) -> object: ...  # a copy of the back end's own state, for an `if` explored both ways
    def restore(self, state: object) -> None: ...
    def join(self, s: ir.If, else_state: object, poses_differ: bool) -> None: ...  # on the `then` state
    def branch(self, s: ir.If, taken: str) -> None: ...  # an `if` decided: "then" or "else"


def nothing() -> Gen:
    """A primitive that takes no time: what the checker's back end returns for most statements."""
    return
    yield  # pragma: no cover - makes this a generator


def drain(gen: Gen):
    """Run a generator whose primitives never yield (the checker's); returns its value."""
    try:
        while True:
            next(gen)
            raise AssertionError("a symbolic primitive yielded")  # pragma: no cover
    except StopIteration as stop:
        return stop.value


# ---------------------------------------------------------------- shared rules

def param_default(params: dict, name: str, dim) -> float | None:
    """`params.<name>` as a value of `dim`, or None: the defaults a statement falls back on."""
    v = params.get(name)
    if isinstance(v, u.Quantity) and v.dim == dim:
        return v.value
    return None


def signals_of(node) -> list[str]:
    """The live signals an expression reads, in order."""
    if isinstance(node, ir.Name):
        return [node.name] if node.kind == "signal" else []
    if isinstance(node, ir.Unary):
        return signals_of(node.operand)
    if isinstance(node, ir.Binary):
        return signals_of(node.left) + signals_of(node.right)
    if isinstance(node, (ir.Call, ir.ListExpr)):
        return [n for a in (node.args if isinstance(node, ir.Call) else node.items) for n in signals_of(a)]
    return []


def uses_imu(node: ir.Expr) -> bool:
    """An interlock on imu.* signals is armed only while the IMU runs (from `start imu` to `stop imu`)."""
    return any(n.startswith("imu.") for n in signals_of(node))


def armed_interlocks(interlocks, imu_on: bool) -> list[int]:
    """Indices of the interlocks that must hold when the IMU is (not) running."""
    return [i for i, node in enumerate(interlocks) if imu_on or not uses_imu(node)]


_DISPLAY = {u.ANGLE: "deg", u.ACCELERATION: "ug", u.TIME: "s", u.TEMPERATURE: "degC"}


def format_value(v) -> str:
    """A value as `log` writes it."""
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


def value_text(v) -> str:
    """A loop value as diagnostics name the iteration."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v)
    return str(v)


# ---------------------------------------------------------------- the interpreter

class Interpreter:
    """Executes a procedure's steps on a back end (see the module docstring)."""

    def __init__(self, proc: ir.Procedure, backend: Backend, station, *,
                 pose=(0.0, 0.0, 0.0), variables: dict | None = None, imu_on: bool = False,
                 next_measurement: int = 1,  # numbered from 1, as steps and repeats
                 increment=gimbal.increment,  # the model's exact increment (the checker's remembers it per pose)
                 poses_station=None):
        self._increment = increment
        self.proc = proc
        self.be = backend
        self.station = station
        # where a `calibrate:`'s directions and the pose targets become poses: the run's station (its
        # first unit) also when `station` is another unit's view, whose check must see the poses the one
        # table will visit
        self.poses_station = poses_station if poses_station is not None else station
        self.geometry = station.geometry
        self.settle_default = station.settle_time
        # a pose target becomes its angle on that station's chain (engine/model/pose_target.py)
        self.params, self.poses_solved = solve_params({p.name: p.value for p in proc.params},
                                                      self.poses_station.geometry)
        bound = param_default(self.params, "bound", u.ACCELERATION)
        # the dead band's state along the commanded path (engine/model/deadband.py); a station without a
        # resolution uses half the bound
        self.play = deadband.PlayHistory(0.5 * (station.imu_resolution or
                                                (bound / u.STANDARD_GRAVITY if bound else DEFAULT_BOUND_G)))
        self.slew_step: int | None = None  # the top-level step of the last slew
        self.pose = [float(a) for a in pose]  # rad: the commanded setpoint
        self.variables: dict = {} if variables is None else variables
        self.live_vars: set[str] = set()  # variables whose value came from a live signal
        self.imu_on = imu_on  # the procedure started the IMU (and did not stop it)
        self.next_measurement = next_measurement
        self.step: ir.Step | None = None
        self.loops: list[tuple[str, str]] = []  # enclosing loop iterations, outermost first
        # rate mode: frame index -> (rate in rad/s, the `rotate` that started it) while a rate segment
        # without `for` runs; and the frames whose angle a rate segment left where the run finds it
        # (known to the run only: an absolute move or `home` places them again), -> that statement
        self.rotating: dict[int, tuple[float, ir.Rotate]] = {}
        self.unplaced: dict[int, ir.Stmt] = {}
        # measured rate segments (`rotate … for T as NAME`) as walked: step, line, name, frame,
        # rate_dps, revolutions, window_s (the dry run's list of them, CheckResult.rate_windows)
        self.rate_windows: list[dict] = []

    # ------------------------------------------------ expressions, typed

    def eval(self, node: ir.Expr) -> tuple[ex.Value, bool]:
        return self.be.evaluate(node)

    def quantity(self, node: ir.Expr, dim, what: str) -> tuple[float, bool]:
        value, live = self.eval(node)
        if isinstance(value, bool) or not isinstance(value, u.Quantity):
            raise ex.EvalError(node.loc, "E304", f"{what}: expected {u.dim_name(dim)}, got {ex.type_name(value)}")
        if value.dim != dim:
            if value.dim == u.DIMENSIONLESS:
                raise ex.EvalError(node.loc, "E110", f"{what}: missing unit; expected {u.dim_name(dim)}",
                                   f"write e.g. {u.EXAMPLE_UNIT.get(dim, '')}")
            raise ex.EvalError(node.loc, "E111", f"{what}: expected {u.dim_name(dim)}, got {u.dim_name(value.dim)}",
                               f"write e.g. {u.EXAMPLE_UNIT.get(dim, '')}")
        if not math.isfinite(value.value):
            raise ex.EvalError(node.loc, "E306", f"{what}: the value is not finite")
        return value.value, live

    def condition(self, node: ir.Expr, what: str) -> tuple[bool, bool]:
        value, live = self.eval(node)
        if not isinstance(value, bool):
            raise ex.EvalError(node.loc, "E304", f"{what}: expected a condition (true/false), got {ex.type_name(value)}",
                               "compare it, e.g. `table.inner > 1 deg`")
        return value, live

    def duration(self, node: ir.Expr, what: str) -> float:
        d, _ = self.quantity(node, u.TIME, what)
        if d < 0:
            raise ex.EvalError(node.loc, "E119", f"{what}: a duration cannot be negative ({d:g} s)")
        return d

    def time_or_param(self, node: ir.Expr | None, name: str, default: float) -> float:
        """A measure option: written on the statement, else `params.<name>`, else the default."""
        if node is not None:
            return self.duration(node, name)
        p = param_default(self.params, name, u.TIME)
        return default if p is None else p

    def dwell_and_settle(self, s: ir.Measure | ir.Calibrate) -> tuple[float, float]:
        """(dwell, settle) in s of a measure or a calibration: each written on the statement, else
        `params.dwell`/`params.settle`, else DEFAULT_DWELL_S and the station's settle time."""
        dwell = self.time_or_param(s.dwell, "dwell", DEFAULT_DWELL_S)
        settle = self.time_or_param(s.settle, "settle", self.settle_default)
        if dwell <= 0:
            raise ex.EvalError(s.dwell.loc if s.dwell is not None else s.loc, "E119", "dwell must be positive")
        return dwell, settle

    # ------------------------------------------------ steps and blocks

    def program(self, start: int = 1, stop: int | None = None) -> Gen:
        """The top-level steps from `start` to `stop` (1-based, both included; None: to the end)."""
        for step in self.proc.steps:
            if step.index < start or (stop is not None and step.index > stop):
                continue
            self.step = step
            yield from self.be.step_start(step)
            yield from self.stmt(step.stmt)
            yield from self.be.step_end(step)
        self.step = None
        last = self.proc.steps[-1].index if self.proc.steps else 0
        if self.rotating and (stop is None or stop >= last):
            self.left_rotating()

    def left_rotating(self) -> None:
        """E417 at the end of the procedure: a rate segment that no `stop` ended."""
        k, (_, s) = next(iter(self.rotating.items()))
        e = ex.EvalError(s.loc, "E417", f"the procedure ends with the {FRAMES[k]} frame still rotating "
                         f"(`rotate` at line {s.loc.line} has no `for` and no `stop {FRAMES[k]}` follows)",
                         f"add `stop {FRAMES[k]}`, or give the segment a duration: `… for 10 s`")
        if not self.be.recover(s, e):
            raise e

    def block(self, stmts) -> Gen:
        for s in stmts:
            yield from self.stmt(s)

    def iteration(self, name: str, value: str, body) -> Gen:
        """One pass of a loop's body, named (`repeat 2/3`, `a = 1 deg`) for the diagnostics inside it."""
        self.loops.append((name, value))
        try:
            yield from self.block(body)
        finally:
            self.loops.pop()

    def stmt(self, s: ir.Stmt) -> Gen:
        self.be.statement(s)
        try:
            yield from self._stmt(s)
        except DiagnosticError as e:
            if not self.be.recover(s, e):
                raise
        except RecursionError:
            e = ex.EvalError(s.loc, "E116", "expression nested too deeply to evaluate")
            if not self.be.recover(s, e):
                raise e from None

    def _stmt(self, s: ir.Stmt) -> Gen:
        be = self.be
        if isinstance(s, ir.Move):
            self.not_rotating(s, "move")
            plan = self.plan_move(s, "move")
            yield from self.go(plan, s.wait, track=self.placed(s, plan.targets))
        elif isinstance(s, ir.Home):
            self.not_rotating(s, "home")
            targets = tuple(Target(k, 0.0, False, ir.Num(0.0, u.ANGLE, s.loc)) for k in range(3))
            yield from self.go(self._plan(targets, None, None, "home"), True, track=self.placed(s, targets))
        elif isinstance(s, ir.Rotate):
            yield from self.rotate(s)
        elif isinstance(s, ir.StopFrame):
            yield from self.stop_frame(s)
        elif isinstance(s, ir.StartImu):
            yield from be.imu_power(s, True)
            self.imu_on = True
        elif isinstance(s, ir.StopImu):
            yield from be.imu_power(s, False)
            self.imu_on = False
        elif isinstance(s, ir.Wait):
            yield from be.wait(self.duration(s.duration, "wait"))
        elif isinstance(s, ir.WaitUntil):
            timeout = self.duration(s.timeout, "timeout") if s.timeout is not None else None
            yield from be.wait_until(s, timeout)
        elif isinstance(s, ir.Settle):
            self.not_rotating(s, "settle")
            yield from be.settle(self.duration(s.duration, "settle"))
        elif isinstance(s, ir.Sample):
            d = self.duration(s.duration, "sample")
            self.need_imu(s, "sample")
            yield from be.sample(s, d, s.name or "sample")
        elif isinstance(s, ir.Measure):
            yield from self.measure(s)
        elif isinstance(s, ir.SetVar):
            value, live = self.eval(s.value)
            self.variables[s.name] = value
            (self.live_vars.add if live else self.live_vars.discard)(s.name)
        elif isinstance(s, ir.Log):
            msg = "".join(p if isinstance(p, str) else format_value(self.eval(p)[0]) for p in s.parts)
            yield from be.log(s, msg)
        elif isinstance(s, ir.Check):
            ok, live = self.condition(s.condition, "assert" if s.hard else "expect")
            yield from be.check(s, ok, live)
        elif isinstance(s, ir.Repeat):
            n = self.repeat_count(s)
            be.loop(s, n, s.body)
            for i in range(n):
                yield from self.iteration("repeat", f"{i + 1}/{n}", s.body)
        elif isinstance(s, ir.For):
            values, live = self.eval(s.values)
            if not isinstance(values, list):
                raise ex.EvalError(s.values.loc, "E304",
                                   f"for: expected a list such as [1 deg, 2 deg], got {ex.type_name(values)}")
            if live:
                raise ex.EvalError(s.values.loc, "E408", "for: the list depends on a live signal")
            be.loop(s, len(values), s.body)
            for v in values:
                self.variables[s.var] = v
                self.live_vars.discard(s.var)
                yield from self.iteration(s.var, value_text(v), s.body)
        elif isinstance(s, ir.If):
            ok, live = self.condition(s.condition, "if")
            if live and be.symbolic:
                yield from self.both_branches(s)
            else:
                self.be.branch(s, "then" if ok else "else")
                yield from self.block(s.then if ok else s.otherwise)
        elif isinstance(s, ir.Calibrate):  # engine/core/calibrate.py: positions, moves, settles, dwells
            self.not_rotating(s, "calibrate")
            self.need_placed(s, range(3), "calibrate")
            from tiltlab.engine.core.calibrate import (
                calibrate,  # start-up: loads the calibration fit, for calibrate: steps only
            )

            yield from calibrate(self, s)
        else:  # pragma: no cover - the parser makes no other nodes
            raise TypeError(f"unknown statement {s!r}")

    def repeat_count(self, s: ir.Repeat) -> int:
        value, live = self.eval(s.count)
        if isinstance(value, bool) or not isinstance(value, u.Quantity) or value.dim != u.DIMENSIONLESS:
            raise ex.EvalError(s.count.loc, "E114", f"repeat: expected a whole number, got {ex.type_name(value)}")
        n = value.value
        if not math.isfinite(n):
            raise ex.EvalError(s.count.loc, "E405", "repeat: the count is not finite: an endless loop")
        if live:
            raise ex.EvalError(s.count.loc, "E408", "repeat: the count depends on a live signal",
                               "a repeat count must be known before the run")
        if n != int(n) or n < 0:
            raise ex.EvalError(s.count.loc, "E114", f"repeat: {n:g} is not a whole number of times")
        return int(n)

    def both_branches(self, s: ir.If) -> Gen:
        """An `if` on a live value, symbolically: each branch from the same state; the walk goes on
        from the `then` branch's pose and variables, and the back end joins the two (its clock)."""
        before = self._snapshot()
        yield from self.block(s.then)
        after_then = self._snapshot()
        self._restore(before)
        yield from self.block(s.otherwise)
        else_pose, else_state = list(self.pose), self.be.fork()
        else_rotating, else_unplaced = dict(self.rotating), dict(self.unplaced)
        self._restore(after_then)
        self.be.join(s, else_state, any(abs(a - b) > 1e-12 for a, b in zip(self.pose, else_pose)))
        # a frame either branch left where a rate segment stopped it stays unplaced after the `if`
        self.unplaced = {**else_unplaced, **self.unplaced}
        if set(else_rotating) != set(self.rotating):
            k = next(iter(set(else_rotating) ^ set(self.rotating)))
            self.rotating = {**else_rotating, **self.rotating}
            raise ex.EvalError(s.loc, "E417", f"the {FRAMES[k]} frame turns after this `if` in one branch only: "
                               "whether a rate segment runs on would depend on a live signal",
                               f"start and stop the segment within each branch, or outside the `if`")

    def _snapshot(self):
        return (list(self.pose), dict(self.variables), set(self.live_vars), self.imu_on, dict(self.rotating),
                dict(self.unplaced), self.be.fork())

    def _restore(self, snap) -> None:
        pose, variables, live, self.imu_on, rotating, unplaced, state = snap
        self.rotating, self.unplaced = dict(rotating), dict(unplaced)
        self.pose = list(pose)
        self.variables.clear()  # the same dict: the back ends' expression environments hold it
        self.variables.update(variables)
        self.live_vars = set(live)
        self.be.restore(state)

    def need_imu(self, s: ir.Stmt, what: str) -> None:
        """`sample` and `measure` need the IMU started: the back end says how that is an error (the
        checker's E413 at the statement; the runtime's IMU fault, as a window cannot fill)."""
        if not self.imu_on:
            self.be.no_imu(s, what)

    # ------------------------------------------------ rate mode

    def rotate(self, s: ir.Rotate) -> Gen:
        """`rotate FRAME at RATE [for DURATION]`: the ramp at the frame's max_accel, then the rate; with
        `for`, DURATION at the rate, the brake and the rest, and the frame's angle is where it stopped."""
        k = FRAMES.index(s.frame)
        rate, _ = self.quantity(s.rate, u.ANGULAR_RATE, f"rotate {s.frame} at")
        if rate == 0.0:
            raise ex.EvalError(s.rate.loc, "E403", f"rotate {s.frame} at 0 deg/s: a rate segment needs a non-zero rate",
                               f"`stop {s.frame}` brings a rotating frame to rest")
        duration = self.duration(s.duration, f"rotate {s.frame} for") if s.duration is not None else None
        before = self.rotating.get(k, (0.0, s))[0]
        g = self.station.gimbals[k]
        angle = self.pose[k]
        plan = RotationPlan(k, rate, before, abs(rate - before) / g.max_accel, duration, angle, s)
        if duration is None:  # turning from here on, even if refused below: its `stop` is no second error
            self.rotating[k] = (rate, s)
        self.be.rotation_limits(plan)
        self.slew()  # a rate segment takes up the dead band's play as a slew does
        if duration is None:
            yield from self.be.rotate(plan)
            return
        self.rotating.pop(k, None)
        if s.name is not None:
            rest = yield from self.measured_rotation(s, plan)
        else:
            rest = yield from self.be.rotate(plan)
        self.rested(k, rest, s)

    def measured_rotation(self, s: ir.Rotate, plan: RotationPlan) -> Gen:
        """`rotate FRAME at RATE for T as NAME`: the same segment as without `as` (ramp, T at the rate,
        brake), with the IMU sampled as NAME over the whole revolutions that fit in T after a guard of
        two scans (the ramp's end is seen on the scan after it): averaged over whole turns, what the
        frame's turning modulates (the earth's rate across its axis, a g-sensitivity) averages out."""
        if self.station.gyro is None:
            raise ex.EvalError(s.loc, "E418", f"rotate {s.frame} … as {s.name}: a measured rate segment samples the "
                               "gyros, and the station's unit has none", "declare the gyro triad: imu.gyro "
                               "(docs/gyro.md), or leave out `as NAME`")
        guard = 2.0 * self.station.scan_period
        turn = 2.0 * math.pi / abs(plan.rate)
        revolutions = math.floor((plan.duration_s - guard) / turn + 1e-9)
        if revolutions < 1:
            raise ex.EvalError(s.loc, "E419", f"rotate {s.frame} … as {s.name}: {plan.duration_s:g} s at "
                               f"{math.degrees(abs(plan.rate)):g} deg/s is {max(0.0, plan.duration_s - guard) / turn:.2f} "
                               "of a revolution; a measured rate segment averages over whole ones",
                               f"at least {turn + guard:.4g} s at this rate")
        self.need_imu(s, f"rotate {s.frame} … as {s.name}")
        window = revolutions * turn
        self.rate_windows.append({"step": self.step.index if self.step else 0, "line": s.loc.line, "name": s.name,
                                  "frame": s.frame, "rate_dps": math.degrees(plan.rate), "revolutions": revolutions,
                                  "window_s": window})
        k = plan.frame
        yield from self.be.rotate(replace(plan, duration_s=None))  # to the rate: the ramp
        yield from self.be.wait(guard)
        yield from self.be.sample(s, window, s.name)
        left = plan.duration_s - guard - window
        if left > 0:
            yield from self.be.wait(left)
        g = self.station.gimbals[k]
        stop = RotationPlan(k, 0.0, plan.rate, abs(plan.rate) / g.max_accel, None, plan.angle, s)
        return (yield from self.be.stop_rotation(stop))

    def stop_frame(self, s: ir.StopFrame) -> Gen:
        """`stop FRAME`: its rate to zero at max_accel; the statement ends with the frame at rest."""
        k = FRAMES.index(s.frame)
        if k not in self.rotating:
            raise ex.EvalError(s.loc, "E417", f"stop {s.frame}: the {s.frame} frame is not rotating here",
                               f"`stop {s.frame}` ends a `rotate {s.frame} at RATE` without `for`; "
                               "`stop imu` stops the IMU")
        rate, _ = self.rotating.pop(k)
        g = self.station.gimbals[k]
        plan = RotationPlan(k, 0.0, rate, abs(rate) / g.max_accel, None, self.pose[k], s)
        rest = yield from self.be.stop_rotation(plan)
        self.rested(k, rest, s)

    def rested(self, k: int, angle, s: ir.Stmt) -> None:
        """A rate segment is over: the frame's setpoint is where it came to rest (the back end's
        angle: the run's encoders, the check's prediction), known to the run only."""
        self.pose[k] = float(angle)
        self.unplaced[k] = s

    def not_rotating(self, s: ir.Stmt, what: str) -> None:
        """E415: no motion but rate mode while a frame rotates (a move, home, settle, measure or
        calibrate needs every frame in position; the model's increments need every frame's angle)."""
        if not self.rotating:
            return
        k, (_, r) = next(iter(self.rotating.items()))
        f = FRAMES[k]
        raise ex.EvalError(s.loc, "E415", f"{what} while the {f} frame rotates (`rotate {f}` at line {r.loc.line} "
                           "has no `for`)", f"stop it first: `stop {f}`")

    def need_placed(self, s: ir.Stmt, frames, what: str) -> None:
        """E416: a frame a rate segment left where it stopped has no angle the check can know; a step
        from it (`by`), a measure or a calibration needs one: an absolute move first."""
        for k in frames:
            if k in self.unplaced:
                f = FRAMES[k]
                line = self.unplaced[k].loc.line
                raise ex.EvalError(s.loc, "E416", f"{what}: the {f} frame's angle after the rate segment ending at "
                                   f"line {line} is known to the run only",
                                   f"place it first with an absolute move: `move {f} to 0 deg` (or `home`)")

    def placed(self, s: ir.Stmt, targets) -> bool:
        """A move's absolute targets place their frames again; a step (`by`) needs a placed frame (E416).
        False when a frame was unplaced: the move from where the run found it is a slew for the dead
        band's history (so that the check and the run, which know that angle differently, agree)."""
        self.need_placed(s, [t.frame for t in targets if t.relative], "move … by")
        was = any(t.frame in self.unplaced for t in targets)
        for t in targets:
            self.unplaced.pop(t.frame, None)
        if was:
            self.slew()
        return not was

    # ------------------------------------------------ motion

    def plan_move(self, mv: ir.Move, what: str) -> MovePlan:
        rate = None
        if mv.rate is not None:
            rate, _ = self.quantity(mv.rate, u.ANGULAR_RATE, "at")
        targets = []
        for t in mv.targets:
            value, live = self.quantity(t.value, u.ANGLE, f"{t.frame} {'by' if t.relative else 'to'}")
            targets.append(Target(FRAMES.index(t.frame), value, t.relative, t.value, live))
        return self._plan(tuple(targets), rate, mv.rate, what)

    def _plan(self, targets: tuple[Target, ...], rate, rate_node, what: str) -> MovePlan:
        new = list(self.pose)
        for t in targets:
            new[t.frame] = new[t.frame] + t.value if t.relative else t.value
        return MovePlan(targets, rate, rate_node, tuple(self.pose), tuple(new), what)

    def move_to(self, pose, loc, what: str) -> Gen:
        """An absolute move to `pose` (rad) of the frames whose setpoint differs from it; none if all agree."""
        targets = tuple(Target(f, float(pose[f]), False, ir.Num(float(pose[f]), u.ANGLE, loc))
                        for f in range(3) if float(pose[f]) != self.pose[f])
        if targets:
            yield from self.go(self._plan(targets, None, None, what), True)

    def go(self, plan: MovePlan, wait: bool, track: bool = True) -> Gen:
        """The back end checks its limits, the setpoint becomes the plan's new pose, the back end moves.
        `track`: the move feeds the dead band's history (a measure's own moves feed it themselves)."""
        self.be.limits(plan)
        if track:
            self.track(plan.delta, plan.rate)
        self.pose = list(plan.new)
        yield from self.be.move(plan, wait)

    def track(self, delta, rate: float | None = None) -> None:
        """The dead band's history along a move from the current pose (before the pose changes)."""
        if not any(delta):
            return
        if deadband.is_slew(self.station, delta, rate):
            self.slew()
        else:
            self.play.move(self._increment(self.geometry, np.asarray(self.pose, dtype=float),
                                           np.asarray(delta, dtype=float)))

    def slew(self) -> None:
        self.play.slew()
        self.slew_step = self.step.index if self.step else 0

    def excursion(self, s: ir.Measure, pose, sizes, offset, settle: float, what: str) -> Gen:
        """From pose + offset out by `sizes` and back to `pose`, each leg at the frames' limits (a
        slew), then settle: the dead band's play is re-centred at the input of `pose`."""
        out = [p + o + e for p, o, e in zip(pose, offset, sizes)]
        for target in (out, list(pose)):
            targets = tuple(Target(k, target[k] - self.pose[k], True, s.move.loc)
                            for k in range(3) if target[k] != self.pose[k])
            yield from self.go(MovePlan(targets, None, None, tuple(self.pose), tuple(target), what), True, track=False)
        self.pose = list(pose)
        self.slew()
        yield from self.be.settle(settle)

    # ------------------------------------------------ measure

    def measure(self, s: ir.Measure) -> Gen:
        """Per repeat: (approach), sample before, move, settle, sample after, (back: an excursion back
        to the start pose and a third window), (return); `repeat` times."""
        self.need_imu(s, "measure")
        self.not_rotating(s, "measure")
        self.need_placed(s, range(3), "measure")
        dwell, settle = self.dwell_and_settle(s)
        size = self.approach_size(s)
        spread = self.spread_size(s)
        design = self.design_of(s)
        back = design == "before-after-back"
        self.be.loop(s, s.repeat, ())
        first, step = tuple(self.pose), None
        for r in range(1, s.repeat + 1):
            mid = self.next_measurement
            self.next_measurement += 1
            if spread is not None and r > 1:
                # repeat r starts (r − 1)/n of the spread past the first's pose, along the step
                frac = spread * (r - 1) / s.repeat / max(abs(d) for d in step)
                yield from self.move_to([p + frac * d for p, d in zip(first, step)], s.loc, "measure spread")
                if s.approach is None:
                    yield from self.be.settle(settle)
            plan = self.plan_move(s.move, "measure move")
            if spread is not None and step is None:
                step = plan.delta
                if not any(step):
                    raise ex.EvalError(s.spread.loc, "E119", "spread: the measure's step moves no frame to spread along")
            pose, delta = plan.old, plan.delta
            expected = tuple(float(v) for v in self._increment(self.geometry, np.asarray(pose),
                                                                 np.asarray(delta)))
            sizes = ()
            if s.approach is not None and not (back and r > 1):
                # (the last repeat's back window followed an excursion at this very pose)
                sizes = tuple(deadband.excursion(self.station, delta, size, pose))
                yield from self.excursion(s, pose, sizes, (0.0, 0.0, 0.0), settle, "measure approach")
            history = {a: self.play.kind(i, expected[i]) for i, a in enumerate(AXES) if a in s.axes}
            back_sizes = tuple(deadband.excursion(self.station, delta, size, pose)) if back else ()
            spec = MeasureSpec(s, mid, r, dwell, settle, pose, plan, expected, history, sizes, back_sizes, spread,
                               self.sequential_plan(s, dwell, expected), design)
            before = yield from self.be.sample(s, dwell, "before", (mid, r))
            self.be.limits(plan)
            self.play.move(expected)
            yield from self.go(plan, True, track=False)
            yield from self.be.settle(settle)
            after = yield from self.be.sample(s, dwell, "after", (mid, r), spec.sequential)
            third = None
            if back:
                yield from self.excursion(s, pose, back_sizes, delta, settle, "measure back")
                third = yield from self.be.sample(s, dwell, "back", (mid, r))
            yield from self.be.measured(spec, before, after, third)
            if s.return_after and not back:
                ret = tuple(Target(k, -d, True, s.move.loc) for k, d in enumerate(delta) if d != 0.0)
                yield from self.go(MovePlan(ret, None, None, tuple(self.pose), pose, "measure return"), True)
                yield from self.be.settle(settle)

    def design_of(self, s: ir.Measure) -> str:
        """The measure's design: the one it names, else the station's default for its axes.

        The default is the design that is right without a drift model (docs/decisions.md): where the
        noise model of a measured axis declares a white term and no drift, before-after-back, whose
        weights cancel a linear drift and whose shorter windows leave a slower one less time; else the
        paper's before-after. The options that only before-after has (`return`, `spread`,
        `stop_when_decided`) keep it. On a station with several units one table motion serves them
        all, so a white-only model of any unit decides it."""
        if s.design is not None:
            return s.design
        if s.return_after or s.spread is not None or s.stop_confidence is not None:
            return "before-after"
        for models in self.station.unit_noise_models or (self.station.noise_models,):
            if any(models[a].white_only and not models[a].empty for a in s.axes if a in models):
                return "before-after-back"
        return "before-after"

    def sequential_plan(self, s: ir.Measure, dwell: float, expected) -> sequential.SequentialPlan | None:
        """`stop_when_decided: P`: the after window's looks and the test's z (engine/model/statistics/sequential.py);
        the runtime's back end ends the window at the first look that decides every measured axis, the
        checker's takes the whole dwell as the longest and predicts the expected length."""
        if s.stop_confidence is None:
            return None
        return sequential.plan(s.stop_confidence, dwell, {a: expected[AXES.index(a)] for a in s.axes})

    def spread_size(self, s: ir.Measure) -> float | None:
        """The `spread: ANGLE` (rad); None without one."""
        if s.spread is None:
            return None
        size, _ = self.quantity(s.spread, u.ANGLE, "spread")
        if size <= 0:
            raise ex.EvalError(s.spread.loc, "E119", "spread: the starting points must spread over a positive angle")
        return size

    def approach_size(self, s: ir.Measure) -> float | None:
        """The `approach: ANGLE` size (rad); None for `approach: true` (the station's) or no approach."""
        if s.approach is None or s.approach is True:
            return None
        size, _ = self.quantity(s.approach, u.ANGLE, "approach")
        if size <= 0:
            raise ex.EvalError(s.approach.loc, "E119", "approach: the excursion must be a positive angle")
        return size


__all__ = ["AXES", "FRAMES", "DEFAULT_BOUND_G", "DEFAULT_DWELL_S", "Backend", "Interpreter", "MeasureSpec", "MovePlan", "RotationPlan",
           "Target",
           "armed_interlocks", "drain", "format_value", "nothing", "param_default", "signals_of", "uses_imu",
           "value_text"]
