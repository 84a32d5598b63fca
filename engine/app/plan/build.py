"""A resolution plan made: the ladder's poses (engine/model/plan/ladder.py), the moves timed by the checker,
the dwells and repeats chosen (engine/model/plan/dwell.py), the file written and checked, and its
operating characteristic (engine/model/plan/oc.py). docs/planning.md says what each step assumes."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from tiltlab.engine import __version__
from tiltlab.engine.app.check import check, station_errors
from tiltlab.engine.app.plan.procedure_text import MeasureText, PlanText, render
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.parser import load_procedure_text
from tiltlab.engine.model.plan import dwell as plan_dwell
from tiltlab.engine.model.plan import ladder as plan_ladder
from tiltlab.engine.model.criteria import FRACTION, K_SIGMA
from tiltlab.engine.model.plan.oc import axis_characteristic
from tiltlab.engine.model.plan.sequential_oc import SequentialAxis, rung_verdicts
from tiltlab.engine.model.station import load_station
from tiltlab.engine.model.statistics.sequential import z_bound

DESIGNS = ("before-after", "before-after-back")
TRIAL_DWELL_S = 60  # the dwell of the trial plans the checker times (the overheads do not depend on it)
OC_STEPS = tuple(range(-6, 7))  # the truths of the characteristic: VALUE·1.25^(j/2)


class PlanFailed(ValueError):
    """The question cannot be planned (no pose, no dwell, over the budget): the message says why."""


@dataclass(frozen=True)
class Request:
    station_path: str
    resolution_g: float
    axes: tuple
    confidence: float = 0.95
    budget_s: float | None = None
    design: str = "auto"
    out_path: str = "plan.yaml"
    command: str = ""  # the command line, for the file's header


@dataclass
class RungPlan:
    target_g: float
    pose_rad: dict
    increments_g: dict  # every axis
    dwell_s: int
    repeats: int
    sigma_g: dict  # measured axis -> σ of one repeat's estimate
    p_right: float
    stop_when_decided: float | None = None  # the sequential test's P, or None: fixed windows
    looks_sigma_g: dict | None = None  # measured axis -> σ at each look (sequential only)
    time_s: float = 0.0  # the rung's longest station time (s), as the plan predicts it
    expected_time_s: float = 0.0  # and its mean: below time_s for a sequential rung
    fixed_time_s: float | None = None  # sequential: the least time of fixed windows as likely right

    def oc_rung(self, axis: str, verdicts=None) -> tuple:
        """The rung as oc.axis_characteristic takes it; `verdicts`: its sequential rung_verdicts on axis."""
        return (self.increments_g[axis], self.sigma_g[axis], self.repeats, verdicts)


@dataclass
class GroupPlan:
    group: plan_ladder.AxisGroup
    rungs: list
    _verdicts: dict = field(default_factory=dict, repr=False)  # rung index -> sequential rung_verdicts

    def oc_rungs(self, axis: str) -> list:
        """The axis' rungs for oc.axis_characteristic, a sequential one with its integrated verdicts."""
        out = []
        for i, r in enumerate(self.rungs):
            fn = None
            if r.stop_when_decided is not None:
                if i not in self._verdicts:
                    axes = {a: SequentialAxis(r.increments_g[a], r.looks_sigma_g[a]) for a in self.group.axes}
                    self._verdicts[i] = rung_verdicts(axes, z_bound(r.stop_when_decided))
                fn = self._verdicts[i][axis]
            out.append(r.oc_rung(axis, fn))
        return out


@dataclass
class OCPoint:
    true_g: float
    p_bracket: float
    p_tight: float
    p_resolved: list  # per rung, smallest first


@dataclass
class Plan:
    request: Request
    station: object
    design: str
    groups: list  # GroupPlan
    text: str
    station_time_s: float  # the checker's longest: every window its whole dwell
    times_s: dict  # design -> expected station time, of those tried (the optimisation's prediction)
    expected_station_time_s: float = 0.0  # the checker's expected: sequential windows at their mean
    longest_times_s: dict = field(default_factory=dict)  # design -> the longest, as predicted
    oc: dict = field(default_factory=dict)  # axis -> [OCPoint]
    warnings: list = field(default_factory=list)

    def axis_rungs(self, axis: str) -> tuple[GroupPlan, list]:
        for g in self.groups:
            if axis in g.group.axes:
                return g, g.rungs
        raise KeyError(axis)

    def p_bracket(self, axis: str) -> float:
        return next(p.p_bracket for p in self.oc[axis] if math.isclose(p.true_g, self.request.resolution_g))

    def p_tight(self, axis: str) -> float:
        return next(p.p_tight for p in self.oc[axis] if math.isclose(p.true_g, self.request.resolution_g))


# ------------------------------------------------------------------ the file


def _ug(v: float) -> str:
    return f"{v * 1e6:.4g} µg"


def _label(axes, target_g: float) -> str:
    return f"{' '.join(axes)} {target_g * 1e6:.4g} ug"


def _arcsec(rad: float) -> float:
    return rad / plan_ladder.ARCSEC


def _station_ref(station_path: str, out_path: str) -> str:
    """The station file as the procedure's `station:` names it: relative to the procedure's folder."""
    out_dir = Path(out_path).resolve().parent
    return Path(os.path.relpath(Path(station_path).resolve(), out_dir)).as_posix()


def _plan_text(req: Request, station, design: str, groups: list, header: list) -> str:
    step = groups[0].group.step_rad
    top = max(r.target_g for g in groups for r in g.rungs)
    bound = plan_ladder.BOUND_MARGIN * top
    gtexts = []
    for gp in groups:
        g = gp.group
        moved = tuple(f for f in ("inner", "middle", "outer") if f in g.move_rad)
        # each group takes the smallest step that serves it (plan_ladder): the first one's is $step
        own = math.isclose(g.step_rad, step, rel_tol=1e-12)
        step_text = "$step" if own else f"{round(_arcsec(g.step_rad), 6):g} arcsec"
        lo, hi = math.degrees(g.rungs[0].angle_rad), math.degrees(g.rungs[-1].angle_rad)
        notes = [f"{', '.join(g.axes)}: {' and '.join(moved)} stepped by {step_text}, {g.frame} from {lo:.4f}° to {hi:.4f}°, "
                 f"where the exact increment of the step on {'each of ' if len(g.axes) > 1 else ''}"
                 f"{', '.join(g.axes)} is the rung (tiltlab region --target);",
                 f"the increment vanishes at {g.frame} = {math.degrees(g.zero_rad):.4f}°, the centre of the effective "
                 f"range; every pose lies inside the range for a {_ug(g.bound_g)} bound."]
        measures = []
        for r in gp.rungs:
            incs = ", ".join(f"{a} {r.increments_g[a] * 1e6:+.4f}" for a in g.axes)
            side = "fail (below)" if r.target_g < req.resolution_g else "be resolved (at or above)"
            note = (f"σ {', '.join(f'{a} {_ug(s)}' for a, s in r.sigma_g.items())} per repeat; at a true "
                    f"{_ug(req.resolution_g)} this rung must {side}: P {r.p_right:.4f}")
            stop_note = ""
            if r.stop_when_decided is not None:
                fixed = ("no fixed windows are" if not math.isfinite(r.fixed_time_s or math.inf)
                         else f"fixed windows need {r.fixed_time_s:.0f} s to be")
                stop_note = (f"the after window ends at the first of 4 looks that decides (z {z_bound(r.stop_when_decided):.2f}): "
                             f"{r.expected_time_s:.0f} s expected, {r.time_s:.0f} s at most, here; {fixed} as likely right")
            measures.append(MeasureText(
                pose={f: r.pose_rad[f] for f in ("outer", "middle", "inner")},
                pose_note=f"{', '.join(g.axes)} {r.target_g * 1e6:.4g} ug (µg: {incs})", moved=moved, axes=g.axes,
                repeats=r.repeats, dwell_s=r.dwell_s, design=design, label=_label(g.axes, r.target_g),
                dwell_note=note, step=step_text, stop_when_decided=r.stop_when_decided, stop_note=stop_note))
        gtexts.append((notes, measures))
    name = f"plan-{req.resolution_g * 1e6:.4g}ug-{''.join(a for g in groups for a in g.group.axes)}".replace(".", "_")
    title = (f"Is the resolution better than {req.resolution_g * 1e6:.4g} ug, and what is it: "
             f"{', then '.join(' and '.join(g.group.axes) for g in groups)} (tiltlab plan)")
    return render(PlanText(
        name=name, title=title, station=_station_ref(req.station_path, req.out_path),
        step_arcsec=round(_arcsec(step), 6), bound_g=bound, header=header,
        step_note=(f"the smallest multiple of 10 arcsec whose top rung ({_ug(top)}) lies within "
                   f"{math.degrees(plan_ladder.MAX_OFFSET):g}° of the pose where the increment vanishes: a small "
                   "step needs poses far from the centre, a large one adds second-order terms"),
        bound_note=(f"{plan_ladder.BOUND_MARGIN - 1:.0%} above the top rung; its 1 % floor stays below the smallest rung"),
        groups=gtexts))


def _check_text(req: Request, station, text: str):
    proc = load_procedure_text(req.out_path, text)
    return check(proc, station)


# ------------------------------------------------------------------ timing and choice


def _trial_groups(groups, dwell: int, repeats: int) -> list:
    return [GroupPlan(g, [RungPlan(r.target_g, g.pose(r), r.increments_g, dwell, repeats, {}, 0.0) for r in g.rungs])
            for g in groups]


def _timing(req: Request, station, groups, design: str):
    """Per rung (in file order): {repeats: overhead s}, dead and back-dead times; and the time before the
    first measure. Each trial plan has every rung at TRIAL_DWELL_S and n repeats."""
    w = plan_dwell.WINDOWS[design]
    n_rungs = sum(len(g.rungs) for g in groups)
    overhead = [dict() for _ in range(n_rungs)]
    dead = [0.0] * n_rungs
    back = [0.0] * n_rungs
    fixed = 0.0
    for n in range(1, plan_dwell.MAX_REPEATS + 1):
        res = _check_text(req, station, _plan_text(req, station, design, _trial_groups(groups, TRIAL_DWELL_S, n), []))
        if not res.ok:
            raise DiagnosticError(res.errors)
        ms = res.measurements
        if len(ms) != n_rungs * n:
            raise PlanFailed(f"the trial plan has {len(ms)} measurements, not {n_rungs * n}")
        starts = [ms[j * n].t_s for j in range(n_rungs)] + [res.duration_s]
        for j in range(n_rungs):
            overhead[j][n] = starts[j + 1] - starts[j] - n * w * TRIAL_DWELL_S
            if n == 1:
                dead[j], back[j] = ms[j].dead_s, ms[j].back_dead_s
        if n == 1:
            fixed = starts[0]
    return overhead, dead, back, fixed


def _choose(req: Request, station, groups, design: str) -> tuple[list, float, float]:
    """The GroupPlans of a design with their dwells, repeats and (before-after) sequential tests, and the
    predicted station times: expected (a sequential window at its mean length) and longest."""
    overhead, dead, back, fixed = _timing(req, station, groups, design)
    out, j, total, longest = [], 0, fixed, fixed
    for g in groups:
        questions = []
        for r in g.rungs:
            questions.append(plan_dwell.RungQuestion(
                {a: r.increments_g[a] for a in g.axes}, {a: station.noise_models[a] for a in g.axes},
                dead[j], back[j], overhead[j]))
            j += 1
        try:
            chosen = plan_dwell.choose(questions, design, req.resolution_g, req.confidence,
                                       sequential=design == "before-after")
        except plan_dwell.Unreachable as e:
            raise PlanFailed(f"{design}, axes {', '.join(g.axes)}: {e}") from None
        total += sum(c.expected_time_s for c in chosen)
        longest += sum(c.time_s for c in chosen)
        out.append(GroupPlan(g, [RungPlan(r.target_g, g.pose(r), r.increments_g, c.dwell_s, c.repeats, c.sigma_g,
                                          c.p_right, c.stop_when_decided, c.looks_sigma_g, c.time_s,
                                          c.expected_time_s, c.fixed_time_s) for r, c in zip(g.rungs, chosen)]))
    return out, total, longest


# ------------------------------------------------------------------ the characteristic


def characteristic(groups: list, axis: str, truths, k: float = K_SIGMA, fraction: float = FRACTION) -> list[OCPoint]:
    """Per true resolution: P(bracket contains it), P(the bracket is the narrowest), P(resolved) per rung,
    the reports' test of σ counted and a sequential rung's verdicts integrated (engine/model/plan/oc.py
    `axis_characteristic`, engine/model/plan/sequential_oc.py)."""
    gp = next(g for g in groups if axis in g.group.axes)
    rungs = gp.oc_rungs(axis)
    out = []
    for r_true in truths:
        a = axis_characteristic(rungs, r_true, k, fraction)
        out.append(OCPoint(r_true, a.p_bracket, a.p_tight, [g["resolved"] for g in a.groups]))
    return out


def truths(value_g: float) -> list[float]:
    return [value_g * plan_ladder.RATIO ** (j / 2) for j in OC_STEPS]


def oc_table(plan: Plan, axis: str, points=None) -> list[str]:
    """The characteristic of one axis as text lines (the terminal and the file's header)."""
    gp, rungs = plan.axis_rungs(axis)
    heads = "".join(f"{abs(r.increments_g[axis]) * 1e6:>9.4g}" for r in rungs)
    lines = [f"{axis} axis: true r (µg)   p_bracket   p_tight   P(resolved) at rung (µg):{heads}"]
    for p in points or plan.oc[axis]:
        mark = "  <- asked" if math.isclose(p.true_g, plan.request.resolution_g) else ""
        lines.append(f"        {p.true_g * 1e6:>10.4g}   {p.p_bracket:>9.4f}   {p.p_tight:>7.4f}   {'':26}"
                     + "".join(f"{v:>9.4f}" for v in p.p_resolved) + mark)
    return lines


# ------------------------------------------------------------------ the whole plan


def _station(req: Request):
    station = load_station(req.station_path)
    errors = station_errors(station)
    if errors is not None:
        raise errors
    missing = [a for a in req.axes if station.noise_models.get(a) is None or station.noise_models[a].empty]
    if missing:
        raise PlanFailed(f"{station.file}: imu.noise gives no noise model for {', '.join(missing)}: a plan's "
                         "dwells and error rates come from it (docs/planning.md)")
    return station


def _header(req: Request, station, design: str, times: dict, time_s: float, plan: Plan) -> list[str]:
    rungs = plan_ladder.ladder(req.resolution_g)
    exps = ", ".join(f"{j:+d}" for j in plan_ladder.EXPONENTS)
    h = [f"Written by `{req.command or 'tiltlab plan'}` (tiltlab {__version__}); an ordinary procedure: edit it and",
         "`tiltlab check` it. docs/planning.md explains every number.",
         "",
         f"The question, per axis: is the resolution better than {_ug(req.resolution_g)}, and what is it?",
         f"The ladder: {', '.join(_ug(r) for r in rungs)} ({_ug(req.resolution_g)} · 1.25^({exps})): the two inner rungs",
         f"bracket {_ug(req.resolution_g)} within a factor 1.25 each way, the outer ones give a truth outside a bracket of its own.",
         "Every repeat is a first step (`approach: true` re-centres the dead band), so a rung of |e| gives",
         "max(0, |e| - r/2) on a triad of resolution r, and the 50 % criterion falls at |e| = r.",
         ]
    if len(times) > 1:
        other = ", ".join(f"{d} {t:.0f} s" for d, t in times.items() if d != design)
        h.append(f"The design: {design}, the shorter of the two at the asked confidence (expected station time: "
                 f"{design} {times[design]:.0f} s, {other}).")
    else:
        h.append(f"The design: {design}, as asked.")
    for a in req.axes:
        h.append(f"Noise model of {a} (the station's imu.noise, all its terms): {station.noise_models[a].describe()}.")
    h.append(f"The dwells and repeats: the least station time at which every rung gives the verdict a triad of exactly")
    h.append(f"{_ug(req.resolution_g)} implies with probability at least {req.confidence:g} per axis; then the bracket is the narrowest one.")
    if any(r.stop_when_decided is not None for g in plan.groups for r in g.rungs):
        h.append("A measure with stop_when_decided (a sequential test of its after window) is used where its expected")
        h.append("station time is below that of fixed windows right as often; its comment gives both.")
    h.append(f"Station time: {time_s:.0f} s at most, {plan.expected_station_time_s:.0f} s expected (tiltlab check's estimates)"
             + (f", within the budget of {req.budget_s:.0f} s." if req.budget_s is not None else "."))
    h.append("")
    h.append(f"The operating characteristic: resolved if d - {K_SIGMA:g}σ >= {FRACTION:g}|e|, unresolved if d + {K_SIGMA:g}σ < "
             f"{FRACTION:g}|e| (each repeat);")
    if any(r.stop_when_decided is not None for g in plan.groups for r in g.rungs):
        h.append("(a measure with stop_when_decided: z in place of 3, at the look its after window ended);")
    h.append("a rung is resolved when every repeat is, failed when any is unresolved; p_bracket: the reports' bracket")
    h.append("contains the true r; p_tight: it is the ladder's narrowest one around r.")
    for a in req.axes:
        h += oc_table(plan, a)
    return h


def make_plan(req: Request) -> Plan:
    """The plan of `req`: DiagnosticError for a bad station file, PlanFailed when it cannot be planned."""
    if not (0.0 < req.confidence < 1.0):
        raise PlanFailed("the confidence must lie between 0 and 1")
    if not (req.resolution_g > 0 and math.isfinite(req.resolution_g)):
        raise PlanFailed("the resolution must be positive")
    station = _station(req)
    try:
        ladder_groups = plan_ladder.plan_groups(station, list(req.axes), req.resolution_g)
    except plan_ladder.PlanError as e:
        raise PlanFailed(str(e)) from None
    designs = DESIGNS if req.design == "auto" else (req.design,)
    tried, errors = {}, []
    for d in designs:
        try:
            tried[d] = _choose(req, station, ladder_groups, d)
        except PlanFailed as e:
            errors.append(str(e))
    if not tried:
        raise PlanFailed("; ".join(errors))
    # the predicted times pick the design; the checker's estimate of the written file is the one reported
    design = min(tried, key=lambda d: tried[d][1])
    groups = tried[design][0]
    plan = Plan(req, station, design, groups, "", 0.0, {d: t for d, (_, t, _) in tried.items()},
                longest_times_s={d: t for d, (_, _, t) in tried.items()})
    axes = [a for a in ("x", "y", "z") if a in req.axes]
    plan.request = Request(req.station_path, req.resolution_g, tuple(axes), req.confidence, req.budget_s,
                           req.design, req.out_path, req.command)
    plan.oc = {a: characteristic(groups, a, truths(req.resolution_g)) for a in axes}
    draft = _plan_text(plan.request, station, design, groups, [])
    res = _check_text(plan.request, station, draft)
    if not res.ok:
        raise DiagnosticError(res.errors)
    plan.station_time_s = res.duration_s
    plan.expected_station_time_s = res.expected_duration_s
    plan.text = _plan_text(plan.request, station, design, groups,
                           _header(plan.request, station, design, plan.times_s, res.duration_s, plan))
    final = _check_text(plan.request, station, plan.text)
    if not final.ok:
        raise DiagnosticError(final.errors)
    plan.warnings = list(final.warnings)
    if req.budget_s is not None and plan.station_time_s > req.budget_s:
        raise PlanFailed(f"the least station time that reaches {req.confidence:g} per axis is {plan.station_time_s:.0f} s, "
                         f"over the budget of {req.budget_s:.0f} s (a lower --confidence or a coarser --resolution needs less)")
    return plan


def plan_json(plan: Plan) -> dict:
    """The issue's keys: procedure, station_time_s (the longest), expected_station_time_s, axes.<axis>:
    p_bracket, rungs_g, poses_deg, dwell_s, repeats, stop_when_decided (one per rung, smallest first; null:
    fixed windows) and oc [{true_g, p_bracket, p_resolved}]."""
    axes = {}
    for a in plan.request.axes:
        gp, rungs = plan.axis_rungs(a)
        axes[a] = {
            "p_bracket": plan.p_bracket(a),
            "rungs_g": [abs(r.increments_g[a]) for r in rungs],
            "poses_deg": [{f: math.degrees(v) for f, v in r.pose_rad.items()} for r in rungs],
            "dwell_s": [r.dwell_s for r in rungs],
            "repeats": [r.repeats for r in rungs],
            "stop_when_decided": [r.stop_when_decided for r in rungs],
            "oc": [{"true_g": p.true_g, "p_bracket": p.p_bracket, "p_resolved": list(p.p_resolved)} for p in plan.oc[a]],
        }
    return {"procedure": plan.request.out_path, "station_time_s": plan.station_time_s,
            "expected_station_time_s": plan.expected_station_time_s, "axes": axes}
