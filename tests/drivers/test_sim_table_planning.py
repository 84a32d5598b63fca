"""The simulated table's planning visits only the ringing terms still alive, with no scalar query between
commands (the dry run's motion model, drivers/sim/table.py SimMotion), and plans exactly as when it
walks every term since the start (the slow path it replaces)."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as hs

from test_sim_table import station

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.table import SimMotion, SimTurntable, _Frame
from tiltlab.drivers.sim.settings import TableSimParams
from tiltlab.engine.core.interpreter import MovePlan, Target

DEG = math.pi / 180
ARCSEC = DEG / 3600


def _plan(f: _Frame, p: TableSimParams, t0: float, target: float, slow: bool) -> None:
    if slow:
        f.live_from = 0  # the reference walks every term since the start of the history
    f.plan(t0, target, f.g.max_rate, f.g.max_accel, p.overshoot, p.max_overshoot, p.tolerance, p.dwell)


def _move(value: float) -> MovePlan:
    """A move of the middle frame to `value` rad, as the interpreter hands it to the motion model."""
    return MovePlan(targets=(Target(frame=1, value=value, relative=False, node=None),), rate=None, rate_node=None,
                    old=(0.0, 0.0, 0.0), new=(0.0, value, 0.0))


def _state(f: _Frame):
    return (f.seg_t, f.seg_p, f.seg_v, f.seg_a, f.osc_t, f.osc_a, f.osc_end, f.mv_t, f.mv_release,
            f.target, f.t_arrive, f.t_inpos)


def test_a_dry_run_of_many_moves_plans_over_the_live_terms_only():
    motion = SimMotion(station())
    t = 0.0
    for i in range(400):
        # far apart: every earlier move has arrived and stopped ringing when the next one is commanded
        t = motion.command(t, _move((i % 2) * 3 * ARCSEC)) + 60.0
    f = motion.table._frames[1]
    assert len(f.osc_t) >= 399
    assert len(f.osc_t) - f.live_from <= 1


moves = hs.lists(hs.tuples(hs.floats(0.0, 8.0), hs.floats(-2.0, 2.0)), min_size=1, max_size=40)


@settings(max_examples=150, deadline=None)
@given(moves=moves, sim=hs.sampled_from(["", "settle_tau: 0.02 s", "overshoot: 2 %, max_overshoot: 60 arcsec",
                                         "dwell: 0 s, tolerance: 0.01 arcsec"]))
def test_planning_over_the_live_terms_equals_planning_over_all(moves, sim):
    st = station(sim)
    p = TableSimParams.from_station(st)
    g = st.gimbals[1]
    fast, slow = _Frame(g, p, 0.0), _Frame(g, p, 0.0)
    t = 0.0
    for gap, deg in moves:
        t += gap  # gaps short and long: commands mid-motion, mid-ringing and at rest
        _plan(fast, p, t, deg * DEG, slow=False)
        _plan(slow, p, t, deg * DEG, slow=True)
        assert _state(fast) == _state(slow)
        # the pose the IMU simulator sees, before and after the last command's ringing has died out
        ts = np.linspace(max(t - 1.0, 0.0), t + 30.0, 97)
        pf, vf = fast.eval_many(ts, want_rate=True)
        ps, vs = slow.eval_many(ts, want_rate=True)
        assert np.array_equal(pf, ps) and np.array_equal(vf, vs)
        assert np.array_equal(fast.release_many(ts), slow.release_many(ts))
        # no term rings after quiet_after, on either
        for f in (fast, slow):
            assert all(e <= f.quiet_after or o > t for o, e in zip(f.osc_t, f.osc_end))


@settings(max_examples=60, deadline=None)
@given(moves=moves)
def test_the_dry_runs_motion_times_moves_as_the_run_does(moves):
    """SimMotion (commands only) and a SimTurntable polled between commands, as the scan loop polls it,
    plan the same trajectory and answer the same in-position times."""
    st = station()
    dry = SimMotion(st)
    clock = VirtualClock(0.0)
    table = SimTurntable(st, clock)
    table.enable()
    t = 0.0
    for gap, deg in moves:
        for _ in range(5):
            clock.sleep_until(clock.now() + gap / 5)
            table.status()
        t = clock.now()
        t_dry = dry.command(t, _move(deg * DEG))
        table.move_to("middle", deg * DEG)
        assert t_dry == max(f.t_inpos for f in table._frames)
        assert _state(dry.table._frames[1]) == _state(table._frames[1])


def test_a_copy_of_the_dry_runs_motion_holds_the_present_not_the_history():
    """The checker copies the motion model at every `if` (both branches start from one state): a copy
    that carried every move since the start made a file of many `if`s quadratic."""
    motion = SimMotion(station())
    t = 0.0
    for i in range(300):
        t = motion.command(t, _move((i % 2) * 3 * ARCSEC)) + 60.0
    c = motion.copy()
    f = c.table._frames[1]
    assert len(f.seg_t) <= 8 and len(f.osc_t) <= 2 and len(f.mv_t) <= 2


@settings(max_examples=80, deadline=None)
@given(before=moves, after=moves)
def test_a_copy_plans_what_the_original_plans(before, after):
    """Commands on a copy of the dry run's motion model, and the same on a deep copy of it (the slow
    path the copy replaces), plan the same trajectory from then on and answer the same times and
    encoders; the original is left as it was."""
    import copy

    motion = SimMotion(station())
    t = 0.0
    for gap, deg in before:
        t = motion.command(t + gap, _move(deg * DEG))
    reference, c = copy.deepcopy(motion), motion.copy()
    untouched = _state(motion.table._frames[1])
    for gap, deg in after:
        t += gap
        assert c.command(t, _move(deg * DEG)) == reference.command(t, _move(deg * DEG))
        assert c.position(t + gap / 2) == reference.position(t + gap / 2)
        t += gap / 2
    for fc, fr in zip(c.table._frames, reference.table._frames):
        assert (fc.target, fc.t_arrive, fc.t_inpos) == (fr.target, fr.t_arrive, fr.t_inpos)
        ts = np.linspace(t, t + 30.0, 61)
        assert all(np.array_equal(a, b) for a, b in zip(fc.eval_many(ts, True), fr.eval_many(ts, True)))
    assert _state(motion.table._frames[1]) == untouched
