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
checks and their outcomes, the measurements with their expected and observed increments, and the
checker's prediction for the same step: its pose, duration and measurements.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from tiltlab.engine.app import session
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.signals import FRAMES
from tiltlab.engine.record import events as ev

__all__ = ["Check", "Measurement", "Prediction", "Procedure", "Run", "StepResult", "assert_as_predicted", "load"]


@dataclass(frozen=True)
class Check:
    """One `expect` or `assert` as the run evaluated it."""

    text: str
    passed: bool
    hard: bool  # assert (True) or expect
    line: int
    message: str = ""


@dataclass(frozen=True)
class Measurement:
    """One repeat of a `measure`: where, what moved, what the model expects and what the IMU gave (g)."""

    repeat: int
    axes: tuple[str, ...]
    pose_deg: dict[str, float]
    move_deg: dict[str, float]
    expected_g: dict[str, float]  # the model's exact increment, on x, y, z
    observed_g: dict[str, float]  # the windows' difference, on x, y, z
    predicted_g: dict[str, float]  # the checker's increment for the same repeat
    window_n: dict[str, int]


@dataclass(frozen=True)
class Prediction:
    """What `tiltlab check` predicts for a step, from the same start."""

    pose_deg: dict[str, float]  # commanded, after the step
    duration_s: float
    measurements: tuple  # tiltlab.engine.core.check.checker.Measurement, one per repeat
    diagnostics: tuple  # the check's diagnostics at this step's lines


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
        return self.steps[index]


class Procedure:
    """A procedure and its station, ready to be run a step at a time (see the module docstring)."""

    def __init__(self, proc: ir.Procedure, station, seed: int = 0):
        self.ir = proc
        self.station = station
        self.seed = seed
        self._before: dict[int, object] = {}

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
        start_pose, start_vars, start_imu = self._state_before(first)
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
            run.steps[s.index] = _step_result(s, result, events, predicted, first)
        return run

    def _state_before(self, first: int):
        """The commanded pose (rad), variables and IMU state after step first − 1, as checked."""
        if first not in self._before:
            if first == 1:
                self._before[first] = ((0.0, 0.0, 0.0), {}, False)
            else:
                from tiltlab.engine.core.check import checker

                c = checker._Checker(self.ir, self.station, 0.01, 3.0, stop=first - 1)
                c.run()
                self._before[first] = (tuple(c.interp.pose), dict(c.interp.variables), c.interp.imu_on)
        return self._before[first]


def assert_as_predicted(step: StepResult, *, duration_rel: float = 0.01) -> None:
    """The step completed and did what `tiltlab check` predicted: the commanded pose to 1e-9 deg,
    the duration within `duration_rel`, every measurement's increment to 1e-12 g."""
    assert step.status == "completed", f"step {step.index} {step.status}: {step.reason}"
    for f in FRAMES:
        assert abs(step.pose_deg[f] - step.predicted.pose_deg[f]) <= 1e-9, (f, step.pose_deg, step.predicted.pose_deg)
    assert abs(step.duration_s - step.predicted.duration_s) <= duration_rel * max(step.predicted.duration_s, 1e-9), \
        (step.duration_s, step.predicted.duration_s)
    for m in step.measurements:
        for a in m.expected_g:
            assert abs(m.expected_g[a] - m.predicted_g[a]) <= 1e-12, (m.repeat, a, m.expected_g, m.predicted_g)


def load(procedure: str | Path, station: str | Path | None = None, *, seed: int = 0) -> Procedure:
    """A procedure file and its station (its `station:`, or `station`), for step tests; a
    DiagnosticError (file:line:col) for a bad file."""
    proc, st = session.load(str(procedure), str(station) if station is not None else None)
    return Procedure(proc, st, seed)


# ---------------------------------------------------------------- helpers

def _value(v):
    """A variable as a procedure writes it: "2 arcsec" -> Quantity, 3 -> a number, True -> true."""
    if isinstance(v, (bool, u.Quantity)):
        return v
    if isinstance(v, (int, float)):
        return u.Quantity(float(v), u.DIMENSIONLESS)
    if isinstance(v, str):
        return u.parse_quantity(v)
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


def _step_result(step: ir.Step, result, events: list[dict], predicted, first: int) -> StepResult:
    mine = [e for e in events if e.get("step") == step.index]
    commands: dict[str, list[dict]] = {"table": [], "imu": []}
    for e in mine:
        if e["event"] == ev.COMMAND and e["command"] != "enable":
            commands["imu" if e["command"].startswith("imu") else "table"].append({"command": e["command"], **e["args"]})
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
    preds = tuple(m for m in predicted.measurements if m.planned.step == step.index)
    lines = {step.loc.line} | {m.planned.line for m in preds}
    prediction = Prediction(
        pose_deg=_deg(predicted.step_poses[step.index]) if step.index in predicted.step_poses else {},
        duration_s=predicted.step_times.get(step.index, prior) - prior, measurements=preds,
        diagnostics=tuple(d for d in predicted.diagnostics if d.line in lines))
    measured = ev.of(mine, ev.MEASUREMENT)
    measurements = [Measurement(e["repeat"], tuple(e["axes"]), e["pose_deg"], e["move_deg"], e["expected_g"],
                                e["observed_g"], dict(p.planned.expected_g) if p is not None else {}, e["window_n"])
                    for e, p in zip(measured, list(preds) + [None] * (len(measured) - len(preds)))]
    return StepResult(
        index=step.index, text=step.text, status=status, reason=reason, commands=commands, checks=checks,
        measurements=measurements, pose_deg=end["pose_deg"] if end else {}, measured_deg=end["measured_deg"] if end else {},
        duration_s=(end["t"] - start["t"]) if end and start else 0.0, predicted=prediction)
