"""Where a resolution plan measures: the ladder of rungs around the asked resolution, and for each
axis group the move, the frame it scans and the pose of every rung (`tiltlab plan`, docs/planning.md).

The ladder is VALUE·1.25^j for j = −3, −1, +1, +3: the two inner rungs bracket VALUE within a factor
1.25 each way (8 and 12.5 µg around 10 µg, the shipped staircase's), the outer ones catch a truth
outside that bracket so it still gets one of its own.

The poses come from the model's inverse (engine/model/region.py `target_angles`, what
`tiltlab region --target` prints): for a candidate move (one frame, or two together, by the step) and
a frame scanned over a full turn with the others at 0, the angle at which the move's exact increment
on a lead axis equals the rung. An axis group is the set of asked axes that get a first-order
increment of the rung's size there (within TOLERANCE of it) at every rung: on the paper's chain the
inner and middle frames stepped together give x and y together near middle = 90°, and the middle
frame alone gives z near 0° (the paper's x-and-y-then-z structure). Each group takes the smallest
step (a multiple of 10 arcsec) whose top rung lies within 5° of the angle where the increment
vanishes; at that step groups are taken largest first, then by fewer moved frames. A rung below
VALUE is placed so that the smaller of the group's increments equals it, one above so that the larger
does: no axis' bracket is wider than the ladder's.
Every pose is checked to lie inside the effective range of the move (`effective_intervals`, the
bound 20 % above the top rung) and inside the frame's travel.

Pure functions; numpy through the model.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model import region

RATIO = 1.25  # a rung's factor to the next inner one: the bracket (VALUE/1.25, 1.25·VALUE]
EXPONENTS = (-3, -1, 1, 3)
TOLERANCE = 0.02  # the other axes of a group get the lead's increment within 2 %
MAX_OFFSET = math.radians(5.0)  # the top rung within 5° of the pose where the increment vanishes
BRANCH = math.radians(10.0)  # every rung's pose within 10° of the smallest one's: one branch
STEPS_ARCSEC = tuple(range(10, 610, 10))  # the steps tried, smallest first
BOUND_MARGIN = 1.2  # the check's bound, this far above the top rung (as triaxial-resolution.yaml)
ARCSEC = math.pi / (180.0 * 3600.0)


class PlanError(ValueError):
    """The station cannot give the asked axes first-order increments of the ladder's sizes."""


def ladder(value_g: float) -> list[float]:
    """The rungs (g), smallest first."""
    return [value_g * RATIO ** j for j in EXPONENTS]


@dataclass(frozen=True)
class RungPose:
    target_g: float  # the rung
    angle_rad: float  # the scanned frame's angle
    increments_g: dict  # the move's exact increment on every axis at the pose


@dataclass(frozen=True)
class AxisGroup:
    axes: tuple[str, ...]  # measured together
    move_rad: dict  # frame -> step
    frame: str  # the frame whose angle sets the rung
    rungs: tuple[RungPose, ...]
    zero_rad: float  # the angle where the increment vanishes (the centre of the effective range)
    bound_g: float

    @property
    def step_rad(self) -> float:
        return next(iter(self.move_rad.values()))

    def pose(self, rung: RungPose) -> dict:
        return {f: (rung.angle_rad if f == self.frame else 0.0) for f in model.FRAMES}


def _candidates(step: float):
    """(move, scanned frame): each frame alone, then pairs; the scanned frame any of the three."""
    moves = [{f: step} for f in model.FRAMES] + [{a: step, b: step} for a, b in itertools.combinations(model.FRAMES, 2)]
    for mv in moves:
        for frame in model.FRAMES:
            yield mv, frame


def _nearest(angles: list[float], to: float) -> float | None:
    if not angles:
        return None
    return min(angles, key=lambda a: abs(float(region.wrap(a - to))))


def _group_at(geom, mv: dict, frame: str, lead: str, asked: list[str], rungs: list[float], value_g: float):
    """The AxisGroup of this candidate with `lead` setting the pose, or None."""
    zero = model.pose_vector({})
    v = model.pose_vector(mv)
    first = region.target_angles(geom, zero, v, lead, rungs[0], frame)
    if not first:
        return None
    # the branch nearest the scanned frame's 0 (least slew from home)
    a0 = min(first, key=lambda a: (round(abs(a), 9), -a))
    served = None
    poses = []
    for target in rungs:
        # the lead's root, then re-placed on whichever served axis is the smaller (below VALUE) or the
        # larger (above): no axis' increment falls inside the bracket the ladder promises
        a = _nearest(region.target_angles(geom, zero, v, lead, target, frame), a0)
        if a is None or abs(float(region.wrap(a - a0))) > BRANCH:
            return None
        inc = model.increment(geom, model.pose_vector({frame: a}), v)
        here = {ax for ax in asked if abs(abs(inc[model.axis_index(ax)]) - target) <= TOLERANCE * target}
        served = here if served is None else served & here
        if lead not in served:
            return None
        pick = min if target < value_g else max
        other = pick(served, key=lambda ax: abs(inc[model.axis_index(ax)]))
        if other != lead:
            sign = math.copysign(1.0, inc[model.axis_index(other)])
            b = _nearest(region.target_angles(geom, zero, v, other, sign * target, frame), a)
            if b is None or abs(float(region.wrap(b - a))) > BRANCH:
                return None
            a = b
            inc = model.increment(geom, model.pose_vector({frame: a}), v)
        poses.append((target, a, inc))
    zeros = region.target_angles(geom, zero, v, lead, 0.0, frame)
    centre = _nearest(zeros, a0)
    if centre is None:
        return None
    axes = tuple(ax for ax in model.AXES if ax in served)
    bound = BOUND_MARGIN * rungs[-1]
    return AxisGroup(axes, dict(mv), frame,
                     tuple(RungPose(t, float(region.wrap(a)), dict(zip(model.AXES, map(float, inc))))
                           for t, a, inc in poses), float(centre), bound)


def _inside(station, group: AxisGroup) -> bool:
    """Every pose inside the move's effective range for the group's axes, and inside the travel."""
    v = model.pose_vector(group.move_rad)
    intervals = region.effective_intervals(station.geometry, model.pose_vector({}), v, list(group.axes),
                                           group.bound_g, group.frame)
    g = station.gimbal(group.frame)
    return all(region.contains(intervals, r.angle_rad, 1e-9) and g.within_travel(r.angle_rad) for r in group.rungs)


def plan_groups(station, asked: list[str], value_g: float) -> list[AxisGroup]:
    """The axis groups that together measure every asked axis on the ladder around `value_g`."""
    rungs = ladder(value_g)
    geom = station.geometry
    left = [a for a in model.AXES if a in asked]
    out: list[AxisGroup] = []
    while left:
        best = None
        for arcsec in STEPS_ARCSEC:  # the smallest step whose top rung lies within MAX_OFFSET
            step = arcsec * ARCSEC
            found = []
            for mv, frame in _candidates(step):
                for lead in left:
                    g = _group_at(geom, mv, frame, lead, left, rungs, value_g)
                    if g is None or abs(float(region.wrap(g.rungs[-1].angle_rad - g.zero_rad))) > MAX_OFFSET:
                        continue
                    if _inside(station, g):
                        found.append(g)
            if found:
                best = min(found, key=lambda g: (-len(g.axes), len(g.move_rad), model.FRAMES.index(g.frame),
                                                 abs(g.rungs[0].angle_rad)))
                break
        if best is None:
            raise PlanError(f"no move of one or two frames by up to {STEPS_ARCSEC[-1]} arcsec gives "
                            f"{', '.join(left)} first-order increments of {rungs[0] * 1e6:.3g} to "
                            f"{rungs[-1] * 1e6:.3g} µg within {math.degrees(MAX_OFFSET):g}° of a zero "
                            "of the increment on this station")
        out.append(best)
        left = [a for a in left if a not in best.axes]
    return out

