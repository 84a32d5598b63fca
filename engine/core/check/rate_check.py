"""The dry run's rate mode (`rotate FRAME at RATE [for DURATION]`, `stop FRAME`, docs/dsl.md).

A rotating frame's angle is known in closed form: from where the segment began it ramps at its
max_accel from the rate before to the new one, then turns at that rate; braked at time t it comes to
rest |v|·v/(2·max_accel) further on. The check uses it for the travel (E414: a rate segment on a
frame with limited travel must come to rest within it); the times, and the angle the frame comes to
rest at, are the motion model's (the simulator's own physics for a simulated station), on the scans
the runtime's primitives wait for (engine/core/run/executor.py, `Executor.rotate`).
"""

from __future__ import annotations

import math

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.core.interpreter import RotationPlan
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang.signals import FRAMES

# the runtime waits this long after a brake for a frame already in position when first looked at (a
# controller may report the last state for a scan or two), as after a move
FIRST_LOOK_S = 0.5


@frozen
class Spin:
    """A frame in rate mode since `t0_s`: at `p0_rad`, going from `v0_rad_s` to `v1_rad_s` at `a_rad_s2`."""

    t0_s: float
    p0_rad: float
    v0_rad_s: float
    v1_rad_s: float
    a_rad_s2: float

    def at(self, t: float) -> tuple[float, float]:
        """(angle, rate) at time t."""
        dt = max(t - self.t0_s, 0.0)
        dv = self.v1_rad_s - self.v0_rad_s
        ramp = abs(dv) / self.a_rad_s2
        acc = math.copysign(self.a_rad_s2, dv) if dv else 0.0
        if dt <= ramp:
            return self.p0_rad + self.v0_rad_s * dt + 0.5 * acc * dt * dt, self.v0_rad_s + acc * dt
        p_ramp = self.p0_rad + self.v0_rad_s * ramp + 0.5 * acc * ramp * ramp
        return p_ramp + self.v1_rad_s * (dt - ramp), self.v1_rad_s

    def rest(self, t: float) -> float:
        """Where the frame comes to rest when braked at its max_accel from time t."""
        p, v = self.at(t)
        return p + v * abs(v) / (2.0 * self.a_rad_s2)


def limits(ck, plan: RotationPlan) -> None:
    """E403: a rate above the frame's max_rate; E414: a timed segment that would end beyond travel."""
    g = ck.station.gimbals[plan.frame]
    s = plan.stmt
    if not g.rate_allowed(abs(plan.rate)):
        raise ex.EvalError(s.rate.loc, "E403", f"rate {math.degrees(plan.rate):g} deg/s is above the {g.name} "
                           f"frame's max_rate {math.degrees(g.max_rate):g} deg/s")
    if plan.duration_s is not None:
        spin = _spin(ck, plan)
        travel_check(ck, plan, spin.rest(spin.t0_s + plan.ramp_s + plan.duration_s), s.loc)


def travel_check(ck, plan: RotationPlan, rest: float, loc) -> None:
    g = ck.station.gimbals[plan.frame]
    if g.within_travel(rest):
        return
    raise ex.EvalError(loc, "E414", f"the rate segment of the {g.name} frame would come to rest at "
                       f"{math.degrees(rest):.6g} deg, beyond its travel [{math.degrees(g.travel[0]):g}, "
                       f"{math.degrees(g.travel[1]):g}] deg (from {math.degrees(plan.angle):.6g} deg, ramps at "
                       f"max_accel {math.degrees(g.max_accel):g} deg/s^2)",
                       "a lower rate or a shorter duration; a rate table turns without limit on a frame with "
                       "`travel: continuous`")


def _spin(ck, plan: RotationPlan) -> Spin:
    c = ck.clock
    old = c.spins.get(plan.frame)
    here = old.at(c.t)[0] if old is not None else plan.angle
    return Spin(c.t, here, plan.from_rate, plan.rate, ck.station.gimbals[plan.frame].max_accel)


def rotate(ck, plan: RotationPlan):
    """The rate commanded on this scan, the ramp waited; with a duration, its end braked (returns the
    rest angle)."""
    c = ck.clock
    k = plan.frame
    t_cmd = c.t
    spin = _spin(ck, plan)
    c.spins[k] = spin
    ck.commands.append((ck.step.index if ck.step else 0,
                        {"command": "rotate", "frame": FRAMES[k], "rate_deg_s": math.degrees(plan.rate),
                         **plan.sampled_as}))
    c.motion.rotate(t_cmd, k, spin)
    c.set_by[k] = (ck.step.index if ck.step else 0, ck.step.text if ck.step else "")
    ck.next_scan()  # the command goes out on this scan
    ck.after(t_cmd + plan.ramp_s + (plan.duration_s or 0.0))
    if plan.duration_s is None:
        return None
    return brake(ck, plan)


def stop(ck, plan: RotationPlan):
    """`stop FRAME`: E414 if the segment comes to rest beyond travel; the brake; the rest angle."""
    spin = ck.clock.spins.get(plan.frame)
    if spin is None:  # its `rotate` was refused (E403, told there): nothing turns, nothing to brake
        return plan.angle
    try:
        travel_check(ck, plan, spin.rest(ck.clock.t), plan.stmt.loc)
    except ex.EvalError as e:
        ck.add_error(e)  # noted; the walk goes on from where the frame stops
    return brake(ck, plan)


def brake(ck, plan: RotationPlan):
    c = ck.clock
    k = plan.frame
    t_cmd = c.t
    c.spins.pop(k, None)
    ck.commands.append((ck.step.index if ck.step else 0, {"command": "brake", "frame": FRAMES[k]}))
    t_rest = c.motion.brake(t_cmd, k)
    ck.next_scan()
    first_look = (round(t_cmd / ck.period) + 2) * ck.period
    ck.after(t_rest, 0.0)
    if c.t == first_look and t_rest <= first_look:  # in position at the first look: the runtime gives it 0.5 s
        c.t = ck.first_scan(lambda x: x - t_cmd >= FIRST_LOOK_S, t_cmd + FIRST_LOOK_S, ck.scan())
    return c.motion.rest_angle(c.t, k)
