"""tiltlab.testing: unit tests per step for procedures, written with pytest (docs/testing.md).

    from tiltlab.testing import load

    paper = load("procedures/paper-triaxial-8step.yaml")

    def test_step_4_turns_the_middle_frame_to_90_deg():
        step = paper.step(4)
        assert step.commands["table"] == [{"command": "move_to", "frame": "middle", "angle_deg": 90.0}]
        assert step.pose_deg["middle"] == 90.0

`load` reads a procedure and its station. `step(i)` and `run(first, last)` run one step or a range of
steps on the station's simulation (virtual time, whatever drivers the station names), from the pose,
variables and IMU state the procedure's earlier steps leave (as `tiltlab check` predicts them), or
from the ones given. Each step's result has the commands sent to each driver, the `expect`/`assert`
checks and their outcomes, the measurements with their expected and observed increments and σ, the
logs and the branches its `if`s took, and the checker's prediction for the same step: its commands,
pose, duration, measurements and diagnostics. Angles are degrees throughout; `assert_commands` and
`assert_pose` compare them with a tolerance, as exact equality fails for most angles.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from tiltlab.engine.app import session
from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.signals import FRAMES
from tiltlab.engine.record import events as ev
from tiltlab.testing.compare import assert_commands, assert_pose, commands_differ

__all__ = ["Branch", "Check", "DiagnosticError", "Measurement", "Prediction", "PredictedMeasurement", "Procedure",
           "Run", "StepResult", "assert_as_predicted", "assert_commands", "assert_pose", "load"]


@dataclass(frozen=True)
class Check:
    """One `expect` or `assert` as the run evaluated it."""

    text: str
    passed: bool
    hard: bool  # assert (True) or expect
    line: int
    message: str = ""


@dataclass(frozen=True)
class Branch:
    """An `if` the run decided: its line and the branch that ran."""

    line: int
    taken: str  # "then" | "else"


@dataclass(frozen=True)
class Measurement:
    """One repeat of a `measure`: where, what moved, what the model expects and what the IMU gave (g)."""

    repeat: int  # 1 … n over the step's measurements, a `repeat:` block's and a measure's own repeats alike
    axes: tuple[str, ...]
    pose_deg: dict[str, float]
    move_deg: dict[str, float]
    expected_g: dict[str, float]  # the model's exact increment, on x, y, z
    observed_g: dict[str, float]  # the windows' difference, on x, y, z
    predicted_g: dict[str, float]  # the checker's increment for the same repeat
    window_n: dict[str, int]
    sigma_g: dict[str, float] = field(default_factory=dict)  # per measured axis: the noise model's σ of the difference
    line: int = 0  # of the `measure`


@dataclass(frozen=True)
class PredictedMeasurement:
    """One repeat of a `measure` as `tiltlab check` predicts it, in degrees and g."""

    repeat: int  # numbered as Measurement.repeat
    line: int
    axes: tuple[str, ...]
    pose_deg: dict[str, float]  # before the move
    move_deg: dict[str, float]  # the frames moved
    increments_g: dict[str, float]  # exact, on x, y, z
    linear_g: dict[str, float]  # first-order, on x, y, z
    sigma_g: dict[str, float]  # per measured axis
    bound_g: float
    floor_g: float  # below it a measured axis is degenerate
    status: dict[str, str]  # measured axis -> ok | degenerate | exceeds
    dwell_s: float
    settle_s: float


@dataclass(frozen=True)
class Prediction:
    """What `tiltlab check` predicts for a step, from the same start."""

    pose_deg: dict[str, float]  # commanded, after the step
    duration_s: float
    measurements: tuple[PredictedMeasurement, ...]
    diagnostics: tuple  # tiltlab.engine.lang.diagnostics.Diagnostic, every one in the step's lines
    # the commands in the order sent, as StepResult.commands; None when an `if` on a live value made both
    # branches possible
    commands: dict[str, list[dict]] | None = None


@dataclass
class StepResult:
    index: int
    text: str
    status: str  # completed | faulted | aborted (stopped in this step) | not reached
    reason: str  # why the run stopped in this step, else ""
    commands: dict[str, list[dict]]  # driver ("table", "imu") -> commands in the order sent
    checks: list[Check]
    measurements: list[Measurement]
    pose_deg: dict[str, float]  # the commanded pose after the step
    measured_deg: dict[str, float]  # the encoders at the step's end
    duration_s: float  # station time of the step
    predicted: Prediction
    logs: list[str] = field(default_factory=list)  # each `log`'s evaluated text, in order
    branches: list[Branch] = field(default_factory=list)  # each `if` decided, in order

    @property
    def passed(self) -> bool:
        """The step completed and every check in it held."""
        return self.status == "completed" and all(c.passed for c in self.checks)


@dataclass
class Run:
    status: str  # completed | faulted | aborted
    reason: str
    steps: dict[int, StepResult] = field(default_factory=dict)

    def __getitem__(self, index: int) -> StepResult:
        """Step `index` (its number in the procedure, not a position in the range)."""
        if index not in self.steps:
            raise IndexError(f"step {index} is not in this run (steps {', '.join(map(str, self.steps))})")
        return self.steps[index]

    def __len__(self) -> int:
        return len(self.steps)

    def __iter__(self):
        """The StepResults, first step first."""
        return iter(self.steps[i] for i in sorted(self.steps))


class Procedure:
    """A procedure and its station, ready to be run a step at a time (see the module docstring)."""

    def __init__(self, proc: ir.Procedure, station, seed: int = 0):
        self.ir = proc
        self.station = station
        self.seed = seed
        self._before: dict[tuple, object] = {}

    @property
    def steps(self) -> list[str]:
        """The top-level steps' text, step 1 first."""
        return [s.text for s in self.ir.steps]

    def step(self, index: int, **kw) -> StepResult:
        """Run one step (keywords as `run`)."""
        return self.run(index, index, **kw)[index]

    def run(self, first: int = 1, last: int | None = None, *, pose: dict[str, float] | None = None,
            variables: dict | None = None, imu: bool | None = None, dwell: str | float | None = None,
            params: dict | None = None, seed: int | None = None) -> Run:
        """Run steps first..last (default: to the end) on the simulation.

        `pose` (deg, per frame; frames not named stay where the earlier steps leave them), `variables`
        (name -> value as a procedure writes it, e.g. "2 arcsec" or 3) and `imu` (started or not)
        default to what the steps before `first` leave, as the checker predicts it. `dwell` ("2 s", or
        seconds) replaces the dwell of every measure in the range, and `params` (name -> value as
        written, e.g. {"hold": "10 s"}) the procedure's parameters, to keep a test short.
        """
        n = len(self.ir.steps)
        last = n if last is None else last
        if not 1 <= first <= last <= n:
            raise ValueError(f"steps {first}..{last}: the procedure has steps 1..{n}")
        proc = self.ir if dwell is None else _with_dwell(self.ir, first, last, dwell)
        if params:
            unknown = set(params) - {p.name for p in proc.params}
            if unknown:
                raise ValueError(f"unknown parameter(s) {sorted(unknown)}")
            proc = dataclasses.replace(proc, params=tuple(
                dataclasses.replace(p, value=_value(params[p.name])) if p.name in params else p for p in proc.params))
        start_pose, start_vars, start_imu = self._state_before(first, proc, params)
        if pose is not None:
            unknown = set(pose) - set(FRAMES)
            if unknown:
                raise ValueError(f"unknown frame(s) {sorted(unknown)}; frames are {', '.join(FRAMES)}")
            start_pose = tuple(math.radians(pose[f]) if f in pose else start_pose[k] for k, f in enumerate(FRAMES))
        if variables:
            start_vars = dict(start_vars, **{k: _value(v) for k, v in variables.items()})
        imu_on = start_imu if imu is None else bool(imu)
        moved = first > 1 or pose is not None
        predicted = session.check_range(proc, self.station, first, last, pose=start_pose if moved else None,
                                        variables=start_vars, imu_on=imu_on)
        result, events = session.simulate(proc, self.station, first=first, last=last,
                                          pose=start_pose if moved else None, variables=start_vars,
                                          imu_on=imu_on, seed=self.seed if seed is None else seed)
        run = Run(result.status, result.reason)
        for s in self.ir.steps[first - 1:last]:
            run.steps[s.index] = _step_result(proc, s, result, events, predicted, first)
        return run

    def _state_before(self, first: int, proc: ir.Procedure, params: dict | None):
        """The commanded pose (rad), variables and IMU state after step first − 1, as checked with
        the same `params` as the range: `step(i, params=…)` and `run(1, i, params=…)` agree."""
        key = (first, tuple(sorted((k, str(v)) for k, v in (params or {}).items())))
        if key not in self._before:
            if first == 1:
                self._before[key] = ((0.0, 0.0, 0.0), {}, False)
            else:
                c = checker._Checker(proc, self.station, 0.01, 3.0, stop=first - 1)
                c.run()
                self._before[key] = (tuple(c.interp.pose), dict(c.interp.variables), c.interp.imu_on)
        return self._before[key]


def assert_as_predicted(step: StepResult, *, duration_rel: float = 0.01, tol_deg: float = 1e-9) -> None:
    """The step completed and did what `tiltlab check` predicted: the same commands (angles to
    `tol_deg`), the commanded pose to `tol_deg`, the duration within `duration_rel`, as many
    measurements, every increment to 1e-12 g. An AssertionError says which field, expected, got."""
    where = f"step {step.index}"
    if step.status != "completed":
        raise AssertionError(f"{where} {step.status}" + (f": {step.reason}" if step.reason else ""))
    if step.predicted.commands is not None:
        for driver in ("table", "imu"):
            why = commands_differ(step.commands.get(driver, []), step.predicted.commands.get(driver, []), tol_deg)
            if why:
                raise AssertionError(f"{where}: {driver} {why.replace('expected', 'predicted')}")
    for f in FRAMES:
        got, want = step.pose_deg.get(f), step.predicted.pose_deg.get(f)
        if got is None or want is None or abs(got - want) > tol_deg:
            raise AssertionError(f"{where}: pose_deg[{f!r}] predicted {want!r} deg, the run left {got!r} deg")
    want_s = step.predicted.duration_s
    if abs(step.duration_s - want_s) > duration_rel * max(want_s, 1e-9):
        raise AssertionError(f"{where}: duration_s predicted {want_s:.6g} s (within {duration_rel:.0%}), "
                             f"the run took {step.duration_s:.6g} s")
    n_pred, n_run = len(step.predicted.measurements), len(step.measurements)
    if n_pred != n_run:
        raise AssertionError(f"{where}: {n_pred} measurements predicted, the run made {n_run}")
    for m in step.measurements:
        for a in m.expected_g:
            got, want = m.expected_g[a], m.predicted_g.get(a)
            if want is None or abs(got - want) > 1e-12:
                raise AssertionError(f"{where}: measurement {m.repeat} expected_g[{a!r}] predicted {want!r} g, "
                                     f"the run used {got!r} g")


def load(procedure: str | Path, station: str | Path | None = None, *, seed: int = 0) -> Procedure:
    """A procedure file and its station (its `station:`, or `station`), for step tests; a
    DiagnosticError (file:line:col) for a bad file."""
    proc, st = session.load(str(procedure), str(station) if station is not None else None)
    return Procedure(proc, st, seed)


# ---------------------------------------------------------------- helpers

def _value(v):
    """A variable as a procedure writes it: "2 arcsec" -> Quantity, 3 -> a number, True -> true; a
    text that is not a number with a unit ("fast") is a text, as `set mode = "fast"` gives."""
    if isinstance(v, (bool, u.Quantity)):
        return v
    if isinstance(v, (int, float)):
        return u.Quantity(float(v), u.DIMENSIONLESS)
    if isinstance(v, str):
        try:
            return u.parse_quantity(v)
        except u.UnitError:
            return v
    if isinstance(v, list):
        return [_value(x) for x in v]
    raise TypeError(f"a variable is a quantity text, a number, a boolean or a list, not {type(v).__name__}")


def _with_dwell(proc: ir.Procedure, first: int, last: int, dwell) -> ir.Procedure:
    seconds = u.parse_quantity(dwell, u.TIME).value if isinstance(dwell, str) else float(dwell)

    def walk(s):
        if isinstance(s, ir.Measure):
            return dataclasses.replace(s, dwell=ir.Num(seconds, u.TIME, s.loc, "s"))
        if isinstance(s, (ir.Repeat, ir.For)):
            return dataclasses.replace(s, body=tuple(walk(b) for b in s.body))
        if isinstance(s, ir.If):
            return dataclasses.replace(s, then=tuple(walk(b) for b in s.then),
                                       otherwise=tuple(walk(b) for b in s.otherwise))
        return s
    steps = tuple(dataclasses.replace(st, stmt=walk(st.stmt)) if first <= st.index <= last else st
                  for st in proc.steps)
    return dataclasses.replace(proc, steps=steps)


def _deg(pose) -> dict[str, float]:
    return {f: math.degrees(pose[f]) for f in FRAMES}


def _predicted_measurement(number: int, m) -> PredictedMeasurement:
    p = m.planned  # engine/record/measurement.py: the record the run journals
    return PredictedMeasurement(
        repeat=number, line=p.line, axes=tuple(p.axes), pose_deg=dict(p.pose_deg),
        move_deg=dict(p.move_deg), increments_g=dict(p.expected_g),
        linear_g=dict(m.linear_g), sigma_g=_sigmas(m), bound_g=m.bound_g, floor_g=m.floor_g,
        status=dict(m.status), dwell_s=m.dwell_s, settle_s=m.settle_s)


def _sigmas(m) -> dict[str, float]:
    """σ per measured axis: its own noise model's, else the station's white noise."""
    return {a: m.sigma_axes_g.get(a, m.sigma_g) for a in m.planned.axes}


def _step_lines(proc: ir.Procedure, step: ir.Step) -> range:
    """The source lines of a top-level step, up to the next one: its nested statements' too."""
    later = [s.loc.line for s in proc.steps if s.loc.line > step.loc.line]
    return range(step.loc.line, min(later) if later else 1 << 30)


def _split_commands(records) -> dict[str, list[dict]]:
    commands: dict[str, list[dict]] = {"table": [], "imu": []}
    for c in records:
        commands["imu" if c["command"].startswith("imu") else "table"].append(c)
    return commands


def _step_result(proc: ir.Procedure, step: ir.Step, result, events: list[dict], predicted, first: int) -> StepResult:
    mine = [e for e in events if e.get("step") == step.index]
    commands = _split_commands({"command": e["command"], **e["args"]} for e in ev.of(mine, ev.COMMAND)
                               if e["command"] != "enable")
    start = next(iter(ev.of(mine, ev.STEP_START)), None)
    end = next(iter(ev.of(mine, ev.STEP_END)), None)
    if end is not None:
        status, reason = "completed", ""
    elif start is not None:
        status, reason = result.status, result.reason
    else:
        status, reason = "not reached", ""
    checks = [Check(e["text"], e["passed"], e["hard"], e["line"], e.get("message", "")) for e in ev.of(mine, ev.CHECK)]
    prior = predicted.step_times.get(step.index - 1, 0.0) if step.index > first else 0.0
    preds = tuple(_predicted_measurement(k, m) for k, m in
                  enumerate((m for m in predicted.measurements if m.planned.step == step.index), start=1))
    lines = _step_lines(proc, step)
    prediction = Prediction(
        pose_deg=_deg(predicted.step_poses[step.index]) if step.index in predicted.step_poses else {},
        duration_s=predicted.step_times.get(step.index, prior) - prior, measurements=preds,
        diagnostics=tuple(d for d in predicted.diagnostics
                          if d.line in lines and (not d.file or not proc.file or d.file == proc.file)),
        commands=None if step.index in predicted.branched_steps else
        _split_commands(c for k, c in predicted.commands if k == step.index))
    measured = ev.of(mine, ev.MEASUREMENT)
    measurements = [Measurement(k, tuple(e["axes"]), e["pose_deg"], e["move_deg"], e["expected_g"],
                                e["observed_g"], dict(p.increments_g) if p is not None else {}, e["window_n"],
                                sigma_g=dict(p.sigma_g) if p is not None else {}, line=e["line"])
                    for k, (e, p) in enumerate(zip(measured, list(preds) + [None] * (len(measured) - len(preds))),
                                               start=1)]
    return StepResult(
        index=step.index, text=step.text, status=status, reason=reason, commands=commands, checks=checks,
        measurements=measurements, pose_deg=end["pose_deg"] if end else {}, measured_deg=end["measured_deg"] if end else {},
        duration_s=(end["t"] - start["t"]) if end and start else 0.0, predicted=prediction,
        logs=[e["message"] for e in ev.of(mine, ev.LOG) if e.get("line")],
        branches=[Branch(e["line"], e["taken"]) for e in ev.of(mine, ev.BRANCH)])
