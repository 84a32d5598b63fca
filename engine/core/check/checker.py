"""`tiltlab check`: execute a procedure symbolically against a station, without hardware.

The checker walks the IR the way the runtime will, on a symbolic station state: the pose (what the
table was commanded to), whether the IMU runs, the variables, and an estimated clock. Expressions are
interpreted with engine/lang/expressions.py, the same interpreter the runtime uses; values that only the station
knows (imu.x, imu.temp, table.fault, …) are stand-ins whose use is tracked, so a decision that depends
on them is never taken for granted (an `if:` on a live signal checks both branches).

For every measurement (each repeat of each `measure`, loops unrolled) it computes the exact increment
of the move on every axis with tiltlab.engine.model.gimbal.increment on the station's geometry and judges
each measured axis against the bound (docs/checking.md):
  exceeds      |Δf| > bound                      error   E410
  degenerate   |Δf| < floor (1 % of the bound)   warning W451, with the numbers
  noise        k·σ ≥ 50 %·|Δf|, σ = N/√T         warning W452, with the dwell that would do
                 (engine/model/criteria.py: the reports' below-noise rule)
Station limits (travel, rates, the table's resolution) are errors; the duration is estimated from
trapezoidal motion profiles and the dwells. Every code is documented in docs/checking.md.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
from dataclasses import field
from pathlib import Path

import numpy as np

from tiltlab.engine.base import gcpause
from tiltlab.engine.base.frozen import record
from tiltlab.engine.core.check import (
    hints,
    noise_trust,
    quantised_check,
    rate_check,
    sequential_check,
    table_budget_check,
)
from tiltlab.engine.core.interpreter import (
    Interpreter,
    MeasureSpec,
    MovePlan,
    RotationPlan,
    armed_interlocks,
    drain,
    nothing,
    uses_imu,
)
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang import ir, signals
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc
from tiltlab.engine.lang.signals import AXES, FRAMES, SIGNALS
from tiltlab.engine.lang.spec import ALL_AXES
from tiltlab.engine.model import criteria, deadband, gimbal, limits, noise
from tiltlab.engine.model.station import at_setpoint, is_station_name, load_station
from tiltlab.engine.record.measurement import PlannedMeasurement

MAX_EXECUTED = 200_000  # statements executed after unrolling; beyond this a procedure is a mistake
DEFAULT_BOUND_G = 1e-6  # the resolution class of the paper, in g


# ---------------------------------------------------------------- results

@record
class Measurement:
    """One repeat of one `measure` as the check predicts it: the plan the run will journal
    (engine/record/measurement.py) and the check's judgement of it."""

    planned: PlannedMeasurement
    moved: tuple[str, ...]  # the frames the move names, in its order
    bound_g: float
    status: dict[str, str]  # measured axis -> ok | degenerate | exceeds
    column: int = 1
    file: str = ""
    repeats: int = 1
    text: str = ""
    linear_g: dict[str, float] = field(default_factory=dict)  # first-order increment, beside the exact one
    floor_g: float = 0.0  # below this a measured axis is degenerate
    sigma_g: float = 0.0  # σ of the before/after difference from the station's white noise
    dwell_s: float = 0.0
    settle_s: float = 0.0
    t_s: float = 0.0  # estimated start time in the run
    # the enclosing loops, outermost first: for-variable -> its value, "repeat" -> "i/n" of a repeat block
    loop: tuple[tuple[str, str], ...] = ()
    dead_s: float = 0.0  # dead time between the before and after windows (move and settle)
    back_dead_s: float = 0.0  # between the after and back windows (the excursion back and settle)
    sigma_axes_g: dict[str, float] = field(default_factory=dict)  # per measured axis, from its noise model
    # per measured axis, u(e) from the station's declared table errors and its dominant term (the budget,
    # engine/core/check/table_budget_check.py); empty without table.errors
    expected_sigma_g: dict[str, float] = field(default_factory=dict)
    budget_dominant: dict[str, str] = field(default_factory=dict)
    # `stop_when_decided`: the looks' stop probabilities and the after window's expected length
    # (engine/core/check/sequential_check.py); None without it
    sequential: dict | None = None

    @property
    def pose_rad(self) -> list[float]:
        """The pose before the move, per frame in FRAMES' order (the model's unit)."""
        return [math.radians(self.planned.pose_deg[f]) for f in FRAMES]

    @property
    def move_rad(self) -> dict[str, float]:
        """The step on each frame the move names."""
        return {f: math.radians(self.planned.move_deg[f]) for f in self.moved}

    def to_json(self) -> dict:
        p = self.planned
        return {
            "step": p.step, "line": p.line, "column": self.column, "repeat": p.repeat,
            "label": p.label, "text": self.text, "loop": [{"name": k, "value": v} for k, v in self.loop],
            "pose_deg": dict(p.pose_deg),
            "move_deg": {f: p.move_deg[f] for f in self.moved},
            "axes": list(p.axes),
            "increments_g": dict(p.expected_g),
            "linear_increments_g": dict(self.linear_g),
            "bound_g": self.bound_g, "floor_g": self.floor_g,
            "status": dict(self.status),
            "sigma_g": self.sigma_g, "sigma_axes_g": dict(self.sigma_axes_g), "dwell_s": self.dwell_s,
            "settle_s": self.settle_s, "dead_s": self.dead_s, "t_s": self.t_s,
            "history": dict(p.history), "design": p.design,
            "approach_deg": dict(p.approach_deg),
            "back_dead_s": self.back_dead_s,
            **({"expected_sigma_g": dict(self.expected_sigma_g), "budget_dominant": dict(self.budget_dominant)}
               if self.expected_sigma_g else {}),
            **({"sequential": dict(self.sequential)} if self.sequential else {}),
        }


@record
class CheckResult:
    ok: bool
    diagnostics: list[Diagnostic]
    measurements: list[Measurement]
    duration_s: float
    procedure: str = ""
    file: str = ""
    station: str = ""
    station_file: str = ""
    statements_executed: int = 0
    # after each top-level step (1-based index): the commanded pose (rad) and the estimated clock (s)
    step_poses: dict[int, dict[str, float]] = field(default_factory=dict)
    step_times: dict[int, float] = field(default_factory=dict)
    calibrations: list = field(default_factory=list)  # calibrate_check.CalibrationPlan, one per `calibrate:`
    # (step, {"command": ..., args}) in the order the run would send them, as journal.jsonl records them
    commands: list = field(default_factory=list)
    branched_steps: set = field(default_factory=set)  # steps with an `if` on a live value: both branches walked
    # the run's own test of σ and its station time (engine/core/check/noise_trust.py)
    in_run_sigma: noise_trust.InRunSigma = field(default_factory=noise_trust.InRunSigma)
    pose_targets: list = field(default_factory=list)  # engine/model/pose_target.py SolvedPose, per target parameter
    # measured rate segments (`rotate … for T as NAME`): step, line, name, frame, rate_dps, the whole
    # revolutions sampled and the window's seconds (engine/core/interpreter.py measured_rotation)
    rate_windows: list = field(default_factory=list)
    # an `imus:` station's units, name -> that unit's own CheckResult (engine/core/check/units_check.py);
    # empty for a station with one `imu:`
    units: dict = field(default_factory=dict)
    unit_serial: str | None = None  # in a unit's own result: its serial

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.severity == "error"]

    @property
    def warnings(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.severity == "warning"]

    @property
    def expected_duration_s(self) -> float:
        """The station time expected: the longest (`duration_s`, every after window its whole dwell)
        less what the sequential tests are expected to save (`stop_when_decided`)."""
        saved = sum(m.sequential["dwell_s"] - m.sequential["expected_after_s"] for m in self.measurements
                    if m.sequential)
        return self.duration_s - saved

    def to_json(self) -> dict:
        """docs/checking.md's JSON: ok, diagnostics, measurements, duration_s (and a few more fields)."""
        return {
            "ok": self.ok,
            "diagnostics": [d.to_json() for d in self.diagnostics],
            "measurements": [m.to_json() for m in self.measurements],
            "duration_s": self.duration_s,
            "expected_duration_s": self.expected_duration_s,
            "procedure": self.procedure, "file": self.file,
            "station": self.station, "station_file": self.station_file,
            "steps": [{"step": i, "pose_deg": {f: math.degrees(v) for f, v in pose.items()},
                       "t_s": self.step_times.get(i, 0.0)} for i, pose in sorted(self.step_poses.items())],
            "calibrations": [p.to_json() for p in self.calibrations],
            "in_run_sigma": self.in_run_sigma.to_json(),
            "pose_targets": [p.to_json() for p in self.pose_targets],
            "rate_windows": list(self.rate_windows),
            **({"units": {name: {"unit": r.unit_serial, "ok": r.ok,
                                 "measurements": [m.to_json() for m in r.measurements],
                                 "calibrations": [p.to_json() for p in r.calibrations]}
                          for name, r in self.units.items()}} if self.units else {}),
        }


# ---------------------------------------------------------------- station

def resolve_station(proc: ir.Procedure, override: str | None = None):
    """The station to check against: `override` (a path, as given on the command line), else the
    procedure's `station:`, relative to the procedure file."""
    if override is not None:
        return load_station(override)
    if not proc.station:
        raise DiagnosticError(Diagnostic.at(Loc(proc.file, 1, 1), "error", "E120",
                                            "the procedure names no station",
                                            "add `station: stations/paper.yaml` or pass --station FILE"))
    path = Path(proc.file).parent / proc.station
    if not is_station_name(proc.station):  # never open it: a diagnostic would quote its first line
        raise DiagnosticError(Diagnostic.at(_station_loc(proc), "error", "E120",
                                            f"station {proc.station!r} is not a station file: a station file is a "
                                            "YAML mapping in a file named *.yaml or *.yml",
                                            "name the station file, e.g. `station: stations/paper.yaml`",
                                            len(proc.station)))
    if not path.exists():  # a directory or a pipe is load_station's E004
        loc = _station_loc(proc)
        hint = None
        stations = Path(proc.file).parent / "stations"
        if stations.is_dir():
            hint = u.suggest(proc.station, [f"stations/{p.name}" for p in stations.glob("*.yaml")])
        raise DiagnosticError(Diagnostic.at(loc, "error", "E120",
                                            f"station file {proc.station!r} not found (looked for {path})",
                                            hint or "the path is relative to the procedure file", len(proc.station)))
    return load_station(path)


def _station_loc(proc: ir.Procedure) -> Loc:
    for i, line in enumerate(proc.source.splitlines(), 1):
        if line.startswith("station:"):
            col = line.find(proc.station or "", 8)
            return Loc(proc.file, i, col + 1 if col >= 0 else 10)
    return Loc(proc.file, 1, 1)


# ---------------------------------------------------------------- symbolic execution

class _Abort(Exception):
    """Stops the symbolic run (a loop too large to unroll)."""


class CheckCancelled(Exception):
    """A check whose `cancelled()` turned true: its caller wants no result (an editor's newer text)."""


class _Env(ex.Env):
    """expressions.Env that notes when a value the checker cannot know was used."""

    def __init__(self, checker: "_Checker"):
        super().__init__(params=checker.interp.params, signals=checker.signal, known_signals=tuple(SIGNALS))
        self.checker = checker
        self.variables = checker.interp.variables  # shared: `set` writes into the interpreter's variables

    def lookup(self, node: ir.Name):
        if node.kind == "var" and node.name in self.checker.interp.live_vars:
            self.checker.tainted = True
        return super().lookup(node)


class TrapezoidMotion:
    """The checker's timing of moves when nothing better is known of the table: each frame is in
    position when its rest-to-rest trapezoid ends (Gimbal.move_time). A simulated station's session
    passes drivers/sim/table.SimMotion instead, which adds the servo's ringing and in-position dwell."""

    def __init__(self, station):
        self.station = station
        self.busy = [0.0, 0.0, 0.0]  # when each frame is in position again
        self.spins: dict = {}  # frame -> its rate segment (rate_check.Spin)
        self.rests: dict = {}  # frame -> the angle its last rate segment came to rest at (rad)

    def command(self, t: float, plan: MovePlan) -> float:
        """Commands `plan` at `t`; returns when every frame is in position."""
        delta = plan.delta
        for k in {tg.frame for tg in plan.targets}:  # a command replaces what its frame was doing
            self.busy[k] = t + self.station.gimbals[k].move_time(delta[k], plan.rate)
        return max(self.busy)

    def rotate(self, t: float, k: int, spin) -> None:
        """Rate mode from `t` (engine/core/check/rate_check.Spin): the frame is never in position."""
        self.spins[k] = spin
        self.busy[k] = t

    def brake(self, t: float, k: int) -> float:
        """Brakes frame k at `t`; returns when it is at rest (its ramp down at max_accel)."""
        spin = self.spins.pop(k)
        self.rests[k] = spin.rest(t)
        self.busy[k] = t + abs(spin.at(t)[1]) / self.station.gimbals[k].max_accel
        return self.busy[k]

    def rest_angle(self, t: float, k: int) -> float:
        return self.rests[k]

    def copy(self) -> "TrapezoidMotion":
        other = TrapezoidMotion(self.station)
        other.busy = list(self.busy)
        other.spins, other.rests = dict(self.spins), dict(self.rests)
        return other


@record
class _Clock:
    """The symbolic station's clock: `t` is the scan on which the program runs (as in the runtime)."""

    t: float = 0.0
    moving_until: float = 0.0  # when the last `nowait` motion is estimated to end
    set_by: list = field(default_factory=lambda: [None, None, None])  # (step, text) that last moved each frame
    motion: object = None
    step_scan: float = 0.0  # the scan a step began on
    spins: dict = field(default_factory=dict)  # frame -> its rate segment (rate_check.Spin)

    def copy(self) -> "_Clock":
        return _Clock(self.t, self.moving_until, list(self.set_by), self.motion.copy(), self.step_scan,
                      dict(self.spins))


class _Checker:
    """The symbolic back end of engine/core/interpreter.py: a station of poses, an estimated clock in
    scans, the model's increments and the station's limits. Every finding is a diagnostic."""

    symbolic = True

    def __init__(self, proc: ir.Procedure, station, floor_fraction: float, k_sigma: float, motion=None,
                 start: int = 1, stop: int | None = None, pose=None, variables=None, imu_on: bool = False,
                 cancelled=None, poses_station=None):
        self.proc = proc
        self.station = station
        self.geom = station.geometry
        self.period = station.scan_period
        self.floor_fraction = floor_fraction
        self.k_sigma = k_sigma
        self.diags: dict[tuple, list] = {}  # (severity, code, line, column) -> [Diagnostic, count]
        self.measurements: list[Measurement] = []
        # a procedure comes back to the same poses with the same steps (repeats, loops, a staircase's
        # rungs): the model's exact and first-order increments once per pose and move (bench_check.py)
        self.interp = Interpreter(proc, self, station, pose=pose or (0.0, 0.0, 0.0), imu_on=imu_on,
                                  variables=dict(variables or {}), increment=_per_pose(gimbal.increment),
                                  poses_station=poses_station)
        self.linear_increment = _per_pose(gimbal.linear_increment)
        self.start, self.stop = start, stop
        self.params = self.interp.params
        self.clock = _Clock(motion=motion if motion is not None else TrapezoidMotion(station))
        self.executed = 0
        self.cancelled = cancelled
        self.tainted = False
        bound = self.params.get("bound")
        self.bound_g = u.in_g(bound) if isinstance(bound, u.Quantity) and bound.dim == u.ACCELERATION else DEFAULT_BOUND_G
        self.env = _Env(self)
        self.sizes: dict[int, int] = {}
        self.step_poses: dict[int, dict[str, float]] = {}
        self.step_times: dict[int, float] = {}
        self.exceeds_told = 0
        self.hints_given = 0
        self.paper_frames = _paper_like(self.geom)
        self.lines = proc.source.splitlines()
        self.current: ir.Stmt | None = None  # the statement being walked (the last one begun)
        self.over_limit: tuple[Loc, float] | None = None  # where the estimate first passed max_duration
        self.failed_interlocks: set[int] = set()
        self.window_starts: dict[int, tuple] = {}  # measurement id -> (start of its before window, set_by)
        self.set_by_at_pose: list = [None, None, None]  # for the measurement being judged
        self.sigma_cache: dict = {}  # (noise model, dead time, design, back dead time) -> {dwell: σ}
        self.sigma_grids: dict = {}  # that key -> σ at criteria.dwell_grid()'s lengths
        self.dwell_cache: dict = {}  # (that key, increment) -> the shortest deciding dwell
        self.sigmas: dict = {}  # (noise model, dwell, dead time, design, back dead time) -> σ
        self.commands: list = []  # (step, command dict), for tiltlab.testing's comparison with the run
        self.branched_steps: set = set()

    @property
    def step(self) -> ir.Step | None:
        return self.interp.step

    # diagnostics
    def add(self, loc: Loc | None, severity: str, code: str, message: str, hint: str | None = None,
            length: int = 1) -> None:
        loc = loc or Loc(self.proc.file, 1, 1)
        key = (severity, code, loc.line, loc.column)
        if key in self.diags:
            self.diags[key][1] += 1
            return
        self.diags[key] = [Diagnostic.at(loc, severity, code, message, hint, length), 1]

    def again(self, loc: Loc, severity: str, code: str) -> bool:
        """True (and counted) when this place already has this diagnostic: loops repeat findings, and
        the text of the first is enough (its message is costly for E410)."""
        key = (severity, code, loc.line, loc.column)
        if key in self.diags:
            self.diags[key][1] += 1
            return True
        return False

    def add_error(self, e: DiagnosticError) -> None:
        for d in e.diagnostics:
            key = (d.severity, d.code, d.line, d.column)
            if key in self.diags:
                self.diags[key][1] += 1
            else:
                self.diags[key] = [d, 1]

    # signals on the symbolic state: what the procedure commanded, and stand-ins for what only the
    # station knows (their use is tracked: a decision on them is never taken for granted)
    LIVE = ("fault", "ax", "ay", "az", "temp", "dropped")

    def signal(self, name: str):
        attr = SIGNALS[name].attr  # KeyError: unknown signal (the Env's E303)
        if attr in self.LIVE:
            self.tainted = True
        return signals.value(name, self.standin(attr))

    def standin(self, attr: str):
        pose, c = self.interp.pose, self.clock
        if attr in FRAMES:
            return pose[FRAMES.index(attr)]
        if attr == "in_position":  # on the estimated clock, so `wait until` can find the moment
            return c.t >= c.moving_until and not self.interp.rotating
        if attr == "t":
            return c.t
        if attr == "alive":
            return self.interp.imu_on
        if attr in ("ax", "ay", "az"):  # a perfect triad at the commanded pose, in g
            return float(gimbal.reading(self.geom, np.asarray(pose))["xyz".index(attr[1])])
        return {"fault": False, "temp": 25.0, "dropped": 0}[attr]

    # ------------------------------------------------ the back end's evaluation and policy

    def evaluate(self, node: ir.Expr):
        """Value of an expression and whether it depends on something only the run knows."""
        self.tainted = False
        value = ex.evaluate(node, self.env)
        return value, self.tainted

    def statement(self, s: ir.Stmt) -> None:
        self.note_time()  # the clock so far is the statements' before this one
        self.current = s
        self.executed += 1
        if self.cancelled is not None and self.cancelled():
            raise CheckCancelled
        if self.executed > MAX_EXECUTED:
            self.add(s.loc, "error", "E404", f"the procedure executes more than {MAX_EXECUTED} statements when its loops are unrolled")
            raise _Abort

    def recover(self, s: ir.Stmt, error: DiagnosticError) -> bool:
        self.add_error(error)
        return True

    def loop(self, s: ir.Stmt, iterations: int, body: tuple) -> None:
        if isinstance(s, ir.Measure):
            if self.executed + iterations > MAX_EXECUTED:
                times = str(iterations) if iterations < 10**12 else "more than 10^12"
                self.add(s.loc, "error", "E404", f"this measure repeats {times} times; the limit for a procedure is "
                         f"{MAX_EXECUTED} statements", "repeat fewer times")
                raise _Abort
            self.executed += iterations - 1
            return
        need = iterations * max(1, self.static_size(body))
        if self.executed + need > MAX_EXECUTED:
            self.add(s.loc, "error", "E404",
                     f"this loop would execute {_count(need)} statements ({_count(iterations)} × "
                     f"{_count(self.static_size(body))}); the limit for a procedure is {MAX_EXECUTED:,}",
                     "split the procedure, or repeat fewer times")
            raise _Abort

    def note_time(self) -> None:
        """Remember the statement after which the estimated clock first passed max_duration."""
        if self.over_limit is None and self.current is not None and \
                limits.too_long(self.clock.t, self.station.max_duration):
            self.over_limit = (self.current.loc, self.clock.t)

    def spec_axes(self) -> None:
        """W464: an axis the `spec:` limits that no measure judges can only be UNDECIDED in the reports
        (reports/analysis/spec_verdict.py)."""
        spec = self.proc.spec_resolution_g
        if not spec or self.start != 1 or self.stop is not None:  # (a range of steps judges only some axes)
            return
        judged = {a for m in self.measurements for a in m.planned.axes}
        loc = next((Loc(self.proc.file, i, 1) for i, line in enumerate(self.proc.source.splitlines(), 1)
                    if line.startswith("spec:")), Loc(self.proc.file, 1, 1))
        if not judged:
            self.add(loc, "warning", "W464", "spec: no measure judges any axis, so every verdict would be UNDECIDED",
                     "add a measure, or leave out spec:")
            return
        missed = [a for a, _ in spec if a != ALL_AXES and a not in judged]
        if missed:
            self.add(loc, "warning", "W464", f"spec.resolution limits {', '.join(missed)}, which no measure judges "
                     f"(they judge {', '.join(a for a in AXES if a in judged)}): its verdict would be UNDECIDED",
                     "limit the axes the measures judge, or add a measure of it", 5)

    def time_limit(self) -> None:
        """E411: the estimated station time is above the station's max_duration (engine/model/limits.py)."""
        self.note_time()
        if self.over_limit is None:
            return
        loc, t_here = self.over_limit
        self.add(loc, "error", "E411",
                 limits.too_long_message("the procedure", self.clock.t, self.station.max_duration)
                 + f"; the estimate passes it here ({limits.duration_text(t_here)})",
                 f"shorten the waits and dwells, or raise `max_duration` in the station file ({self.station.file})")

    def fork(self) -> _Clock:
        return self.clock.copy()

    def restore(self, state: _Clock) -> None:
        self.clock = state.copy()

    def branch(self, s: ir.If, taken: str) -> None:
        pass  # a condition known before the run: nothing to warn of

    def join(self, s: ir.If, else_state: _Clock, poses_differ: bool) -> None:
        self.branched_steps.add(self.step.index if self.step else 0)
        if poses_differ:
            self.add(s.loc, "warning", "W457", "the pose after this `if` depends on a live signal; "
                     "the check continues from the pose of its `then` branch")
        self.clock.t = max(self.clock.t, else_state.t)  # the estimate takes the longer branch

    # ------------------------------------------------ the clock, in scans as the runtime counts them

    def scan(self) -> int:
        """The index of the scan the program is on: scan k is at k·period, as in the runtime."""
        return round(self.clock.t / self.period)

    def first_scan(self, ok, estimate: float, k_min: int) -> float:
        """The time of the first scan k >= k_min for which ok(k·period) holds (ok is monotone)."""
        p = self.period
        if not abs(estimate / p) < 2.0 ** 52:  # beyond a float's integers (or infinite): no grid left
            return max(estimate, k_min * p)
        k = max(k_min, math.ceil(estimate / p))
        while k > k_min and ok((k - 1) * p):
            k -= 1
        while not ok(k * p):
            k += 1
        return k * p

    def after(self, t: float, tol: float = 1e-9) -> None:
        """A transition yielded on this scan fires on the first later scan at or after `t`, less
        `tol` (the runtime's timers allow 1e-9 s; the table's in-position bit none)."""
        end = t - tol
        self.clock.t = self.first_scan(lambda x: x >= end, end, self.scan() + 1)

    def next_scan(self) -> None:
        self.clock.t = (self.scan() + 1) * self.period

    # ------------------------------------------------ primitives

    def step_start(self, step: ir.Step):
        self.clock.step_scan = self.clock.t
        for i in armed_interlocks(self.proc.interlocks, self.interp.imu_on):
            if i in self.failed_interlocks:
                continue
            node = self.proc.interlocks[i]
            try:
                ok, live = self.interp.condition(node, "interlock")
            except DiagnosticError:
                continue
            if not ok and not live:
                self.failed_interlocks.add(i)
                self.add(start_loc(node), "error", "E409",
                         f"interlock is false when step {step.index} (`{step.text}`) begins: the run would trip there",
                         "interlocks must hold in every step (those on imu.* signals while the IMU runs)")
        return nothing()

    def step_end(self, step: ir.Step):
        if self.clock.t == self.clock.step_scan:  # an SFC step is active for at least one scan
            self.next_scan()
        self.record_step(step)
        return nothing()

    def record_step(self, step: ir.Step) -> None:
        self.step_poses[step.index] = {f: self.interp.pose[k] for k, f in enumerate(FRAMES)}
        self.step_times[step.index] = self.clock.t

    def limits(self, plan: MovePlan) -> None:
        """The station's limits on a move: E401 travel, E402 resolution, E403 rate; W453 live targets."""
        if plan.rate is not None:
            gimbals = [self.station.gimbals[t.frame] for t in plan.targets]
            slowest = min(g.max_rate for g in gimbals)
            if plan.rate <= 0:
                raise ex.EvalError(plan.rate_node.loc, "E403", f"rate {math.degrees(plan.rate):g} deg/s is not positive")
            if not all(g.rate_allowed(plan.rate) for g in gimbals):
                raise ex.EvalError(plan.rate_node.loc, "E403",
                                   f"rate {math.degrees(plan.rate):g} deg/s is above the station's max_rate "
                                   f"{math.degrees(slowest):g} deg/s", "leave out `at …` to move at the station's limit")
        pose = list(plan.old)
        for t in plan.targets:
            frame = FRAMES[t.frame]
            if t.live:
                self.add(t.node.loc, "warning", "W453",
                         f"the {frame} target depends on a live signal; the check assumes the stand-in value "
                         f"{math.degrees(t.value):g} deg")
            g = self.station.gimbals[t.frame]
            if t.relative and t.value != 0 and abs(t.value) < g.resolution * (1 - 1e-9):
                raise ex.EvalError(t.node.loc, "E402",
                                   f"a step of {_arcsec(t.value)} on {frame} is below the table's resolution "
                                   f"({_arcsec(g.resolution)})", "the table cannot make this step; use a larger one")
            pose[t.frame] = pose[t.frame] + t.value if t.relative else t.value
            if not g.within_travel(pose[t.frame]):
                raise ex.EvalError(t.node.loc, "E401",
                                   f"{frame} would go to {math.degrees(pose[t.frame]):.6g} deg, beyond its travel "
                                   f"[{math.degrees(g.travel[0]):g}, {math.degrees(g.travel[1]):g}] deg",
                                   f"station {self.station.name} ({self.station.file})")

    def move(self, plan: MovePlan, wait: bool):
        self._command_of(plan)
        c = self.clock
        delta = plan.delta
        for k in range(3):
            if delta[k] != 0.0:
                c.set_by[k] = (self.step.index if self.step else 0, _step_text(self.step))
        # when the whole table is in position again: a command replaces what its frames were doing
        t_cmd = c.t
        c.moving_until = c.motion.command(t_cmd, plan)
        self.next_scan()  # the commands go out on this scan
        if wait:
            self.after(c.moving_until, 0.0)
            if c.t == (round(t_cmd / self.period) + 2) * self.period and hasattr(c.motion, "position"):
                # in position when first looked at: the runtime waits until the encoders read the
                # setpoint (or 0.5 s), as a controller may still report the last move's position
                tol = [g.setpoint_tolerance((n - o + math.pi) % (2 * math.pi) - math.pi)
                       for g, n, o in zip(self.station.gimbals, plan.new, plan.old)]
                while c.t - t_cmd < 0.5 and not at_setpoint(c.motion.position(c.t), plan.new, tol):
                    self.next_scan()
        return nothing()

    def rotation_limits(self, plan: RotationPlan) -> None:
        rate_check.limits(self, plan)  # E403 rate, E414 travel

    def rotate(self, plan: RotationPlan):
        return rate_check.rotate(self, plan)
        yield  # pragma: no cover - makes this a generator

    def stop_rotation(self, plan: RotationPlan):
        return rate_check.stop(self, plan)
        yield  # pragma: no cover - makes this a generator

    def imu_power(self, s: ir.Stmt, on: bool):
        if on and self.interp.imu_on:
            self.add(s.loc, "warning", "W455", "the IMU is already started")
        if not on and not self.interp.imu_on:
            self.add(s.loc, "warning", "W455", "the IMU is not running here")
        self.commands.append((self.step.index if self.step else 0, {"command": "imu_start" if on else "imu_stop"}))
        self.next_scan()
        return nothing()

    def no_imu(self, s: ir.Stmt, what: str) -> None:
        raise ex.EvalError(s.loc, "E413", f"{what} while the IMU is not running", "add `start imu` before it")

    def wait(self, seconds: float):
        self.after(self.clock.t + seconds)
        return nothing()

    def settle(self, seconds: float):  # until in position, then the dwell (a TON)
        c = self.clock
        start = self.first_scan(lambda x: x >= c.moving_until, c.moving_until, self.scan() + 1)
        c.t = self.first_scan(lambda x: x - start >= seconds - 1e-9, start + seconds, round(start / self.period))
        return nothing()

    def sample(self, s: ir.Stmt, seconds: float, phase: str, measurement=None, stop=None):
        # a sequential after window (`stop`) takes its whole dwell here: the longest station time
        if phase == "sample" or (phase == "before" and measurement[1] == 1):
            self.still_moving(s.loc, "sample" if phase == "sample" else "measure")
        if measurement is not None and phase == "before":  # the measurement's start, and who set its pose
            self.window_starts[measurement[0]] = (self.clock.t, list(self.clock.set_by))
        return self.window(seconds)

    def window(self, seconds: float):
        """The window's time on the clock (the checker samples nothing)."""
        # complete on the scan that has latched the first sample at or after the window's end, in
        # whole microseconds as the runtime has it (the IMU samples at k/rate on the station's clock)
        end = (round(self.clock.t * 1e6) + round(seconds * 1e6) - 0.5) / 1e6
        rate = self.station.imu_rate
        if not (rate > 0 and abs(end * rate) < 2.0 ** 52):
            self.after(end, 0.0)
            return nothing()
        k = math.ceil(end * rate)
        while (k - 1) / rate >= end:
            k -= 1
        while k / rate < end:
            k += 1
        self.clock.t = self.first_scan(lambda x: math.floor(x * rate + 1e-9) >= k, k / rate, self.scan() + 1)
        return nothing()

    def record(self, event: str, fields: dict, durable: bool = False) -> None:
        pass  # the check keeps no record of the run

    def _command_of(self, plan: MovePlan) -> None:
        """The commands a move sends, as the runtime writes them (engine/core/run/executor.py)."""
        rate = {"rate_deg_s": math.degrees(plan.rate)} if plan.rate is not None else {}
        step = self.step.index if self.step else 0
        for t in plan.targets:
            frame = FRAMES[t.frame]
            if t.relative:
                self.commands.append((step, {"command": "move_by", "frame": frame, "delta_deg": math.degrees(t.value), **rate}))
            else:
                self.commands.append((step, {"command": "move_to", "frame": frame, "angle_deg": math.degrees(t.value), **rate}))

    def check(self, s: ir.Check, passed: bool, live: bool):
        if not self.interp.imu_on and uses_imu(s.condition):
            # the IMU gives no samples: the run's check sees no reading, and an expect fails without a word
            self.add(start_loc(s.condition), "warning", "W461",
                     f"{'assert' if s.hard else 'expect'} on an IMU signal while the IMU is not running",
                     "add `start imu` before it")
        if not passed and not live:
            why = f": {s.message}" if s.message else ""
            if s.hard:
                self.add(start_loc(s.condition), "error", "E407", f"assert is false at this point of the procedure{why}",
                         "the run would abort here")
            else:
                self.add(start_loc(s.condition), "warning", "W456", f"expect is false at this point of the procedure{why}")
        return nothing()

    def log(self, s: ir.Log, message: str):
        return nothing()

    def wait_until(self, s: ir.WaitUntil, timeout: float | None):
        c = self.clock
        ok, live = self.interp.condition(s.condition, "wait until")
        if ok:
            return nothing()
        if live:
            if timeout is None:
                self.add(s.loc, "warning", "W454", "`wait until` on a live signal without a timeout may wait forever",
                         "add `timeout T`")
            else:
                self.after(c.t + timeout)  # the estimate assumes the worst case
            return nothing()
        # known false now: only time can change it
        horizon = timeout if timeout is not None else 1e9
        t0 = c.t

        def holds(x: float) -> bool:  # the condition on the scan at x, as the runtime latches it
            c.t = x
            try:
                return self.interp.condition(s.condition, "wait until")[0]
            finally:
                c.t = t0
        if not holds(t0 + horizon):
            if timeout is None:
                self.add(start_loc(s.condition), "error", "E405", "`wait until` is false here and nothing the procedure does "
                         "can make it true: the run would wait forever", "check the condition, and give a timeout")
            else:
                self.add(start_loc(s.condition), "error", "E406", f"`wait until` is false here and stays false for the whole "
                         f"timeout of {timeout:g} s: the run would fault", "check the condition or the timeout")
            return nothing()
        lo, hi = 0.0, horizon
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if holds(t0 + mid) else (mid, hi)
        c.t = self.first_scan(holds, t0 + hi, self.scan() + 1)
        return nothing()

    # the walk
    def run(self) -> None:
        for node in self.proc.interlocks:
            try:
                self.interp.condition(node, "interlock")
            except DiagnosticError as e:
                self.add_error(e)
        try:
            drain(self.interp.program(self.start, self.stop))
        except _Abort:
            if self.step is not None:
                self.record_step(self.step)

    def static_size(self, stmts) -> int:
        total = 0
        for s in stmts:
            total += self._size(s)
        return total

    def _size(self, s) -> int:
        key = id(s)
        if key in self.sizes:
            return self.sizes[key]
        if isinstance(s, ir.Repeat):
            # a literal count is known now, so nested loops are judged by their product at the outermost;
            # any other count is known only when the loop is reached
            count = s.count.value if isinstance(s.count, ir.Num) and s.count.dim == u.DIMENSIONLESS else None
            times = int(count) if count is not None and math.isfinite(count) and count == int(count) and count >= 0 else 1
            n = 1 + times * self.static_size(s.body)
        elif isinstance(s, ir.For):
            n = 1 + self.static_size(s.body)
        elif isinstance(s, ir.If):
            n = 1 + max(self.static_size(s.then), self.static_size(s.otherwise))
        else:
            n = 1
        self.sizes[key] = n
        return n

    def still_moving(self, loc: Loc, what: str) -> None:
        c = self.clock
        if c.t < c.moving_until:
            self.add(loc, "warning", "W459",
                     f"{what} while the table may still be moving: a `nowait` move is estimated to end "
                     f"{c.moving_until - c.t:.3g} s later", "add `settle T` or `wait until table.in_position` before it")

    # measurements
    def measured(self, spec: MeasureSpec, before, after, back=None):
        s = spec.stmt
        t_s, self.set_by_at_pose = self.window_starts.pop(spec.id)
        floor = self.floor_fraction * self.bound_g
        nested = self.step is not None and self.step.stmt is not s
        text = (_measure_text(self.lines, s) if nested else None) or _step_text(self.step)
        pose = np.asarray(spec.pose, dtype=float)
        delta = spec.move.delta
        lin = self.linear_increment(self.geom, pose, np.asarray(delta, dtype=float))
        inc = spec.expected_g
        status = {}
        for a in s.axes:
            v = abs(inc[AXES.index(a)])
            status[a] = "exceeds" if v > self.bound_g else ("degenerate" if v < floor else "ok")
        # the noise model's dead times: the move at the frames' limits and the settle (engine/model/noise.py)
        dt = max((g.move_time(d, spec.move.rate) for g, d in zip(self.station.gimbals, delta) if d), default=0.0)
        dead = dt + spec.settle
        back_dead = (deadband.back_time(self.station, delta, spec.back) + spec.settle) if spec.back else 0.0
        sig = {a: self.sigma_of(a, spec.dwell, dead, spec.design, back_dead) for a in s.axes}
        m = Measurement(
            planned=spec.planned(self.step.index if self.step else 0),
            moved=tuple(dict.fromkeys(t.frame for t in s.move.targets)), column=s.loc.column, file=s.loc.file,
            bound_g=self.bound_g, status=status, repeats=s.repeat, text=text,
            loop=tuple(self.interp.loops), linear_g={a: float(lin[k]) for k, a in enumerate(AXES)}, floor_g=floor,
            sigma_g=max(sig.values(), default=0.0), dwell_s=spec.dwell, settle_s=spec.settle, t_s=t_s,
            dead_s=dead, back_dead_s=back_dead, sigma_axes_g=sig,
            sequential=sequential_check.predict(self.station, spec, dead) if spec.sequential is not None else None,
        )
        table_budget_check.predict(self, m)
        bare = [a for a in s.axes if self.station.noise_models[a].empty]
        if spec.sequential is not None and bare:
            self.add(s.loc, "warning", "W467", f"stop_when_decided: the station's noise model gives no σ on "
                     f"{', '.join(bare)}, so the sequential test decides on the first look's point estimate and "
                     "its error rates do not hold", "declare imu.noise (docs/stations.md), or leave the option out")
        self.measurements.append(m)
        self.judge(s, m, floor)
        return nothing()

    def sigma_of(self, axis: str, dwell: float, dead: float, design: str, back_dead: float) -> float:
        """σ of the measurement's estimate on one axis from the station's noise model (engine/model/noise.py);
        remembered: a file's measures mostly share their dwell, dead time and design."""
        model = self.station.noise_models[axis]
        if model.empty:
            return 0.0
        key = (model, dwell, dead, design, back_dead)
        found = self.sigmas.get(key)
        if found is None:
            if design == "before-after-back":
                found = noise.sigma(model, noise.before_after_back(dwell, dead, back_dead))
            else:
                found = noise.difference_sigma(model, dwell, dead)
            self.sigmas[key] = found
        return found

    def calibration(self, spec):  # engine/core/check/calibrate_check.py: identifiability, predicted σ (E470, W471)
        from tiltlab.engine.core.check import calibrate_check  # start-up: loads the fit

        calibrate_check.planned(self, spec)
        return nothing()

    def calibration_window(self, spec, k: int):
        from tiltlab.engine.core.check import calibrate_check  # start-up: loads the fit

        return calibrate_check.window(self, spec, k)

    def judge(self, s: ir.Measure, m: Measurement, floor: float) -> None:
        p = m.planned
        where = f"step {p.step}" + (f", repeat {p.repeat}/{m.repeats}" if m.repeats > 1 else "")
        if m.loop:  # which iteration (a loop repeats the finding; the first is the one told)
            where += " (" + ", ".join(f"{k} {v}" if k == "repeat" else f"{k} = {v}" for k, v in m.loop) + ")"
        pose = _pose_text(p.pose_deg)
        over = [a for a in p.axes if m.status[a] == "exceeds"]
        if over and not self.again(s.loc, "error", "E410"):
            parts = ", ".join(f"|Δ{a}| = {abs(p.expected_g[a]):.3e} g" for a in over)
            self.exceeds_told += 1
            # the effective range costs a root search; a file with hundreds of these needs it only a few times
            why = self.exceeds_why(m, over) if self.exceeds_told <= 20 else ""

            self.add(s.loc, "error", "E410",
                     f"{where}: {parts} exceeds the bound {m.bound_g:.3g} g at pose {pose}{why}",
                     self.pose_hint(m, "move to a pose inside the effective range (tiltlab region), "
                                       "or measure other axes"))
        degenerate = [a for a in p.axes if m.status[a] == "degenerate"]
        if degenerate and not self.again(s.loc, "warning", "W451"):
            parts = ", ".join(f"{a} {p.expected_g[a]:+.2e} g" for a in degenerate)
            second = all(abs(m.linear_g[a]) < 0.5 * abs(p.expected_g[a]) for a in degenerate)
            kind = "second-order increments (the first-order term vanishes at this pose)" if second else "increments"
            hint = self.pose_hint(m, hints.degenerate_hint(second, floor, m.bound_g))
            noise = ""
            if m.sigma_g > 0:
                need = max(self.dwell_needed(m, a) for a in degenerate)
                noise = (f"; against noise σ = {m.sigma_g:.2e} g it would take a dwell of {_duration_text(need)}"
                         if math.isfinite(need) else
                         f"; against noise σ = {m.sigma_g:.2e} g no dwell would decide it (the station's drift "
                         "grows with the dwell)")
            self.add(s.loc, "warning", "W451",
                     f"{where}: measured axes get {kind}: {parts}, below the floor "
                     f"{floor:.2e} g ({self.floor_fraction:.0%} of the bound {m.bound_g:.3g} g) at pose {pose}{noise}",
                     hint)
        if m.sigma_g > 0:
            # the reports' below-noise rule (engine/model/criteria.py), so that a dwell passed here is one they can judge
            weak = [a for a in p.axes if m.status[a] == "ok"
                    and not criteria.decidable(p.expected_g[a], m.sigma_axes_g.get(a, m.sigma_g), self.k_sigma,
                                               criteria.FRACTION)]
            if weak and not self.again(s.loc, "warning", "W452"):
                need = max(self.dwell_needed(m, a) for a in weak)
                parts = ", ".join(f"{a} {p.expected_g[a]:+.2e} g" for a in weak)
                share = criteria.margin(criteria.FRACTION)
                model = self.station.noise_models[weak[0]]
                estimate = ("before/after/back estimate" if p.design == "before-after-back"
                            else "before/after difference")
                fix = (f"a dwell longer than {_duration_text(need, up=True)} would suffice" if math.isfinite(need)
                       else "no dwell suffices against this noise model (the drift grows with the dwell): use a "
                            "larger step, or `design: before-after-back`, which cancels a linear drift")
                if math.isfinite(need) and model.white_only:
                    # the closed form N/√T sees no drift: promise only what the model can (W462)
                    fix = (f"against the declared white noise alone a dwell longer than {_duration_text(need, up=True)} "
                           "would suffice; a drift the model does not declare grows with the dwell and could make "
                           "every dwell too short: first-step repeats (`approach: true`, `repeat: 5`) let the report "
                           "test that")
                self.add(s.loc, "warning", "W452",
                         f"{where}: increments {parts} are too small for the {criteria.FRACTION:.0%} criterion "
                         f"against the noise: {self.k_sigma:g}σ = {self.k_sigma * m.sigma_g:.2e} g of the {estimate} "
                         f"is not below {share:.0%} of |Δf| (σ from the station's noise model: {model.describe()}; "
                         f"T = {m.dwell_s:g} s, dead time {m.dead_s:.3g} s); the report would call "
                         f"{'them' if len(weak) > 1 else 'it'} below-noise", fix)
        table_budget_check.warn(self, s, m, where)
        self.history_warning(s, m, where)
        self.paper_range(s, m)

    def dwell_needed(self, m: Measurement, axis: str) -> float:
        """The shortest dwell at which the axis' increment is decidable under the noise model."""
        model = self.station.noise_models[axis]
        design, expected = m.planned.design, m.planned.expected_g[axis]
        if model.white_only and design == "before-after":  # σ = N/√T: the closed form
            return criteria.dwell_for(expected, model.density, self.k_sigma, criteria.FRACTION)
        # by the model, not the axis: σ depends on nothing else, and a station's axes mostly share one
        key = (model, round(m.dead_s, 3), design, round(m.back_dead_s, 3))
        # a file repeats its increments (a measure per rung, unrolled loops): each searched once
        found = self.dwell_cache.get((key, expected))
        if found is not None:
            return found
        grid = self.sigma_grids.get(key)
        if grid is None:  # σ over the whole grid of lengths, once per key (sigma_of's numbers, at once)
            grid = self.sigma_grids[key] = noise.sigma_grid(model, design, criteria.dwell_grid(), m.dead_s,
                                                            m.back_dead_s).tolist()
        cache = self.sigma_cache.setdefault(key, {})

        def sigma_at(t: float) -> float:  # between two lengths of the grid
            if t not in cache:
                cache[t] = self.sigma_of(axis, t, m.dead_s, design, m.back_dead_s)
            return cache[t]
        found = criteria.dwell_for_sigma(expected, sigma_at, self.k_sigma, criteria.FRACTION, on_grid=grid)
        self.dwell_cache[(key, expected)] = found
        return found

    def history_warning(self, s: ir.Measure, m: Measurement, where: str) -> None:
        """W460: a repeat whose step is not a first step after a slew does not test the resolution the
        50 % criterion names (engine/model/deadband.py): a continuation passes steps below it, a reversal fails
        steps up to twice it."""
        bad = {a: k for a, k in m.planned.history.items() if k != "first-step" and m.status.get(a) == "ok"}
        if not bad or self.again(s.loc, "warning", "W460"):
            return
        kinds = set(bad.values())
        what = []
        if "continuation" in kinds:
            what.append("a continuation (the play is already taken up in the step's direction, so the output "
                        "follows the step in full and a step smaller than the resolution passes)")
        if "reversal" in kinds:
            what.append("a reversal (the play is taken up against the step, so the output moves only after "
                        "the input has crossed the whole dead band: a step up to twice the resolution fails)")
        since = (f" since the last slew (step {self.interp.slew_step})" if self.interp.slew_step
                 else " (no slew before it)")
        axes = ", ".join(f"{a} {k}" for a, k in bad.items())
        self.add(s.loc, "warning", "W460",
                 f"{where}: the step is not a first step on the dead band{since}: {axes}; it is "
                 + " and ".join(what) + ", so this repeat does not test the resolution it claims",
                 "add `approach: true` to the measure: an excursion before each repeat re-centres the play, "
                 "and every repeat is a first step (docs/dsl.md)")

    def pose_hint(self, m: Measurement, default: str) -> str:
        """For one measured axis: the nearest angle of each moved frame at which this move gives half
        the bound (the model's inverse), so the fix is a number, not a search."""
        if len(m.planned.axes) != 1 or self.hints_given >= 20:
            return default
        self.hints_given += 1
        axis = m.planned.axes[0]
        pose, moved = m.pose_rad, m.move_rad
        move = [moved.get(f, 0.0) for f in FRAMES]
        sign = 1.0 if m.planned.expected_g[axis] >= 0 else -1.0
        target = 0.5 * m.bound_g * sign
        found = []
        for f in moved:
            k = FRAMES.index(f)
            try:
                roots = gimbal.angle_for_increment(self.geom, pose, move, axis, target, f)
            except Exception:  # advisory: the verdict above stands without it
                continue
            if len(roots):
                here = pose[k]
                best = min(roots, key=lambda r: abs((r - here + math.pi) % (2 * math.pi) - math.pi))
                best = here + (best - here + math.pi) % (2 * math.pi) - math.pi
                found.append(f"{f} to {math.degrees(best):.6f} deg")
        if not found:
            return default
        # the dwell with the pose: at half the bound the noise may need more than this measure's dwell (W452)
        return hints.pose_and_dwell(found, target, axis, *self.dwell_for_target(m, axis, target))

    def dwell_for_target(self, m: Measurement, axis: str, target: float):
        """(the `dwell:` a pose giving `target` on `axis` needs under the station's noise model, the least
        dwell the rule needs, the `design:` it needs or None), all None when this measure's dwell already
        decides it; where no dwell of the measure's design does, before-after-back is tried."""
        def decides(t: float) -> bool:
            return criteria.decidable(target, self.sigma_of(axis, t, m.dead_s, m.planned.design, m.back_dead_s),
                                      self.k_sigma, criteria.FRACTION)

        if decides(m.dwell_s):
            return None, None, None
        at_target = dataclasses.replace(m, planned=dataclasses.replace(
            m.planned, expected_g={**m.planned.expected_g, axis: target}))
        need = self.dwell_needed(at_target, axis)
        if math.isfinite(need):
            return hints.choose_dwell(need, decides), need, None
        if m.planned.design == "before-after":  # a drift no dwell averages out: the design that cancels it
            moved = m.move_rad
            delta = [moved.get(f, 0.0) for f in FRAMES]
            back = deadband.excursion(self.station, delta, None, m.pose_rad)
            back_dead = deadband.back_time(self.station, delta, back) + m.settle_s
            bab = dataclasses.replace(at_target, back_dead_s=back_dead,
                                      planned=dataclasses.replace(at_target.planned, design="before-after-back"))
            need = self.dwell_needed(bab, axis)
            if math.isfinite(need):
                def decides_bab(t: float) -> bool:
                    return criteria.decidable(target, self.sigma_of(axis, t, m.dead_s, bab.planned.design, back_dead),
                                              self.k_sigma, criteria.FRACTION)
                return hints.choose_dwell(need, decides_bab), need, bab.planned.design
        return hints.NO_DWELL, None, None

    def exceeds_why(self, m: Measurement, over: list[str]) -> str:
        """Why: the move is first order on the axis at this pose; and where the effective range is."""
        try:
            from tiltlab.engine.model import region  # start-up: only to explain an E410
        except Exception:  # advisory text only: the verdict never depends on it
            return ""
        pose, moved, axes = m.pose_rad, m.move_rad, m.planned.axes
        move = [moved.get(f, 0.0) for f in FRAMES]
        bits = []
        for f in moved:
            try:
                iv = region.effective_intervals(self.geom, pose, move, list(axes), m.bound_g, f)
            except Exception:  # the solver is advisory here; the verdict above stands on its own
                continue
            if iv:
                ranges = ", ".join(f"[{math.degrees(lo):.4f}, {math.degrees(hi):.4f}]" for lo, hi in iv[:4])
                bits.append(f"{f} ∈ {ranges} deg")
            else:
                bits.append(f"no {f} angle")
        linear = ", ".join(f"{a} {m.linear_g[a]:+.3e} g" for a in over)
        text = f" (first order in the step: {linear})"
        if bits:
            text += (f"; with the other frames held, the effective range of this move for axes {','.join(axes)} is "
                     + "; ".join(bits))
        return text

    def paper_range(self, s: ir.Measure, m: Measurement) -> None:
        """On a chain built like the paper's, compare the pose with its printed eq. (17)/(18)."""
        p, moved = m.planned, m.move_rad
        if self.paper_frames is None or not hints.paper_ranges_apply(m.bound_g, moved):
            return  # the printed ranges are for the paper's 1 µg and 2″; elsewhere the exact check judges
        alpha_k, beta_k = self.paper_frames
        if set(moved) - {FRAMES[alpha_k], FRAMES[beta_k]}:
            return
        axes = tuple(sorted(p.axes))
        pose = m.pose_rad
        alpha, beta = pose[alpha_k], pose[beta_k]
        if axes == ("x", "y"):
            eq, inside = "(17)", (_mod_pi_in(alpha, 1.4706, 1.6710) and _mod_pi_in(beta, -0.002, 0.002)
                                  and _mod_pi_in(alpha + beta, 1.4706, 1.6710))
            printed = "1.4706 ≤ α ≤ 1.6710, −0.002 ≤ β ≤ 0.002, α+β ∈ [1.4706, 1.6710] (all + π)"
        elif axes == ("z",):
            eq, inside = "(18)", _mod_pi_in(alpha + beta, -0.102, 0.102)
            printed = "−0.102 ≤ α+β ≤ 0.102 (+ π)"
        else:
            return
        if inside:
            return
        origin = []
        for k in (alpha_k, beta_k):
            who = self.set_by_at_pose[k]
            if who and who[0]:
                origin.append(f"{FRAMES[k]} set by step {who[0]} (`{who[1]}`)")
        origin_text = f"; {', '.join(origin)}" if origin else ""
        chain = "eq. (1)'s chain (middle = α about x, inner = β about y)"
        incs = ", ".join(f"{a} {p.expected_g[a]:+.2e} g" for a in p.axes)
        # the pose is what to change; the naming only matters when this chain is not eq. (1)'s itself
        moves = ",".join(f"{f}={p.move_deg[f] * 3600:.6g}arcsec" for f in m.moved)
        axes_opt = " ".join(f"--axis {a}" for a in p.axes)
        at = ",".join(f"{f}={v:.6g}deg" for f, v in p.pose_deg.items())
        # half the bound, or half of the most the move can give (g·Σ|Δθ|) when that is less: a target it can reach
        reach = self.station.local_g * sum(abs(v) for v in moved.values())
        target = f"{0.5 * min(m.bound_g, reach) * 1e6:.3g}ug"
        hint = (f"choose the pose: tiltlab region --station {self.station.file} --move \"{moves}\" {axes_opt} "
                f"--at \"{at}\" --target {target} gives the angles where this move yields {target}")
        if not gimbal.is_paper_chain(self.geom):
            hint = ("this chain is the paper's with middle and inner named the other way round: on eq. (1)'s "
                    "naming (procedures/stations/paper.yaml) the paper's ranges apply as printed; or " + hint)
        self.add(s.loc, "warning", "W458",
                 f"step {p.step}: the pose α = {alpha:.4f} rad ({FRAMES[alpha_k]}, about x), β = {beta:.4f} rad "
                 f"({FRAMES[beta_k]}, about y) leaves the paper's eq. {eq} ({printed}){origin_text}. The paper's "
                 f"ranges assume {chain}; on this station the exact increments are {incs}", hint)

    def noise_trust(self, today, max_age_days: float | None) -> None:
        """W462 at the first measure (engine/core/check/noise_trust.py): a model that cannot vouch for a
        drift, in a procedure that does not test σ itself; W463 at the first before-after measure on an
        axis whose model declares no drift; W466 at the first measure a declared LSB leaves undecidable
        (engine/core/check/quantised_check.py)."""
        if not self.measurements:
            return
        axes = {a for m in self.measurements for a in m.planned.axes}
        found = noise_trust.warning({a: self.station.noise_models[a] for a in axes}, self.measurements, today,
                                    max_age_days)
        if found is not None:
            first = self.measurements[0]
            self.add(Loc(first.file, first.planned.line, first.column), "warning", "W462", *found)
        design = noise_trust.design_warning({a: self.station.noise_models[a] for a in axes}, self.measurements)
        if design is not None:
            m, message, hint = design
            self.add(Loc(m.file, m.planned.line, m.column), "warning", "W463", message, hint)
        lsb = quantised_check.warning(self.station, self.measurements)
        if lsb is not None:
            m, message, hint = lsb
            self.add(Loc(m.file, m.planned.line, m.column), "warning", "W466", message, hint)

    def result(self, strict: bool) -> tuple[list[Diagnostic], bool]:
        out = []
        for d, count in self.diags.values():
            if count > 1:
                d = Diagnostic(d.severity, d.code, f"{d.message} (and {count - 1} more time{'s' if count > 2 else ''} here)",
                               d.file, d.line, d.column, d.hint, d.source_line, d.length)
            if strict and d.severity == "warning":
                d = Diagnostic("error", d.code, d.message + " [--strict]", d.file, d.line, d.column, d.hint,
                               d.source_line, d.length)
            out.append(d)
        out.sort(key=lambda d: (d.file != self.proc.file, d.line, d.column))
        return out, not any(d.severity == "error" for d in out)


def check(proc: ir.Procedure, station, *, strict: bool = False, floor_fraction: float = 0.01,
          k_sigma: float = 3.0, motion=None, station_errors: DiagnosticError | None = None,
          start: int = 1, stop: int | None = None, pose=None, variables: dict | None = None,
          imu_on: bool = False, cancelled=None, today: dt.date | None = None,
          noise_max_age_days: float | None = noise_trust.MAX_AGE_DAYS, poses_station=None) -> CheckResult:
    """Execute `proc` symbolically on `station`; every finding is a Diagnostic in the result.

    `motion` times the moves (default: TrapezoidMotion; a simulated station's session passes the
    simulator's own model); `station_errors` are the drivers' findings on the station file, which
    the caller (engine/app/session.py) gathers, so that the checker needs no driver. `start`/`stop`
    check a range of steps from a given `pose` (rad), `variables` and IMU state (tiltlab.testing).
    `cancelled()`, asked before every statement, stops the check with CheckCancelled when true.
    `noise_max_age_days` (None: no limit) and `today` (default: the UTC date) judge the noise model's
    age (W462). `poses_station`: the station a `calibrate:`'s directions are solved on when `station` is
    a unit's view other than the first (engine/core/check/units_check.py); default `station`.
    """
    with gcpause.paused():  # engine/base/gcpause.py: thousands of records that all live to the end
        c = _Checker(proc, station, floor_fraction, k_sigma, motion, start, stop, pose, variables, imu_on,
                     cancelled, poses_station)
        if station_errors is not None:
            c.add_error(station_errors)
        c.run()
        c.time_limit()
        c.noise_trust(today or dt.datetime.now(dt.timezone.utc).date(), noise_max_age_days)
        c.spec_axes()
        diags, ok = c.result(strict)
    return CheckResult(ok=ok, diagnostics=diags, measurements=c.measurements, duration_s=c.clock.t,
                       procedure=proc.name, file=proc.file, station=station.name, station_file=station.file,
                       statements_executed=c.executed, step_poses=c.step_poses, step_times=c.step_times,
                       calibrations=getattr(c, "calibrations", []), commands=c.commands,
                       branched_steps=c.branched_steps, in_run_sigma=noise_trust.in_run_sigma(c.measurements),
                       pose_targets=c.interp.poses_solved,
                       rate_windows=list(c.interp.rate_windows))


# ---------------------------------------------------------------- helpers

def start_loc(node: ir.Expr) -> Loc:
    """Where an expression begins in the file (a Binary's own loc is its operator)."""
    while isinstance(node, ir.Binary):
        node = node.left
    return node.loc


def _duration_text(t: float, up: bool = False) -> str:
    """3 significant figures; `up` rounds up, so a dwell the text names is never shorter than `t`."""
    if not math.isfinite(t):
        return "forever (the increment is zero)"
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60), ("s", 1.0)):
        if t >= size or unit == "s":
            v = t / size
            if up and v > 0:
                step = 10.0 ** (math.floor(math.log10(v)) - 2)
                v = math.ceil(v / step - 1e-9) * step
            return f"{v:.0f} {unit}" if v >= 1000 else f"{v:.3g} {unit}"
    return f"{t:.3g} s"  # pragma: no cover


def _count(n: int) -> str:
    """A count as a whole number with separators (1,000,000,000), not 1e+09."""
    return f"{n:,}" if n < 10**18 else "more than 10^18"


def _arcsec(rad: float) -> str:
    return f"{math.degrees(abs(rad)) * 3600:.4g} arcsec"


def _pose_text(pose_deg: dict[str, float]) -> str:
    return "(" + ", ".join(f"{f} {v:.6g}°" for f, v in pose_deg.items()) + ")"


def _step_text(step: ir.Step | None) -> str:
    return step.text if step is not None else ""


def _measure_text(lines: list[str], s: ir.Measure) -> str | None:
    """`measure: …` as written, for a measure inside a block (the step's text is the block's header).
    From the source line of the move: the IR keeps no text of nested statements."""
    loc = s.move.loc
    if not (1 <= loc.line <= len(lines)):
        return None
    line = lines[loc.line - 1]
    start = loc.column - 1
    quote = line[start - 1] if 0 < start <= len(line) and line[start - 1] in "'\"" else None
    if quote:  # a quoted value ends at its closing quote
        end = line.find(quote, start)
        rest = line[start:end if end >= 0 else len(line)]
    else:  # a plain value ends at a comment, or at the next key of a flow mapping
        rest = line[start:]
        hash_at = next((i for i, ch in enumerate(rest) if ch == "#" and (i == 0 or rest[i - 1] in " \t")), -1)
        if hash_at >= 0:
            rest = rest[:hash_at]
        cuts = [k for k in (rest.find(f", {key}:") for key in ("axes", "repeat", "dwell", "settle", "return",
                                                               "label", "name")) if k >= 0]
        if cuts:
            rest = rest[:min(cuts)]
        rest = rest.strip().rstrip("}")
    rest = rest.strip()
    return f"measure: {rest}" if rest else None


def _mod_pi_in(q: float, lo: float, hi: float) -> bool:
    return ((q - lo) % math.pi) <= (hi - lo) + 1e-12


def _paper_like(geom) -> tuple[int, int] | None:
    """(α frame, β frame) when the chain is the paper's up to the naming of middle and inner: outer
    about +z, the other two about +x and +y, the IMU unrotated. None otherwise."""
    if tuple(geom.signs) != (1, 1, 1) or geom.axes[0] != 2 or sorted(geom.axes[1:]) != [0, 1]:
        return None
    if not np.allclose(geom.mounting, np.eye(3)) or not np.allclose(geom.f_n[:2], 0.0):
        return None
    alpha_k = 1 if geom.axes[1] == 0 else 2
    return alpha_k, 3 - alpha_k


def _per_pose(fn):
    """fn(geom, pose, move) of engine/model/gimbal.py remembered per (geometry, pose, move), the same float
    bits: the very array it gave the first time, made read-only so that no caller can change it."""
    seen: dict = {}

    def remembered(geom, pose, move):
        pose, move = np.asarray(pose, dtype=float), np.asarray(move, dtype=float)
        key = (id(geom), pose.shape, pose.tobytes(), move.shape, move.tobytes())
        out = seen.get(key)
        if out is None:
            out = fn(geom, pose, move)
            out.flags.writeable = False
            seen[key] = out
        return out
    return remembered

