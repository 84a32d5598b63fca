"""The simulated turntable: trapezoidal motion, ringing, encoder quantisation, limits and faults."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.table import SimTurntable, trapezoid
from tiltlab.engine.core.devices import Turntable
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import load_station, parse_station

PAPER = Path(__file__).resolve().parents[2] / "procedures" / "stations" / "paper.yaml"
DEG = math.pi / 180
ARCSEC = DEG / 3600


def station(table_sim: str = "", middle_travel: str = "continuous"):
    text = f"""\
tiltlab: 1
station: test
table:
  sim: {{{table_sim}}}
  frames:
    outer:  {{axis: z, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec}}
    middle: {{axis: x, travel: {middle_travel}, max_rate: 10 deg/s, max_accel: 5 deg/s^2, resolution: 0.1 arcsec}}
    inner:  {{axis: y, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 1 arcsec}}
imu:
  rate: 200 Hz
"""
    return parse_station(text, "test.yaml")


def ready(st=None, t0=0.0):
    clock = VirtualClock(t0)
    table = SimTurntable(st or station(), clock)
    table.connect()
    table.enable()
    return table, clock


def run(clock, table, seconds, dt=0.01):
    out = []
    for _ in range(int(round(seconds / dt))):
        clock.advance(dt)
        out.append(table.status())
    return out


def test_it_is_a_turntable():
    table, _ = ready(load_station(PAPER))
    assert isinstance(table, Turntable)


def test_a_long_move_cruises_at_max_rate_and_arrives_on_time():
    table, clock = ready()
    table.move_to("middle", 90 * DEG)
    # 90 deg at 10 deg/s with 5 deg/s^2: 2 s up, 7 s cruise, 2 s down.
    assert table._frames[1].t_arrive == pytest.approx(11.0, abs=1e-12)
    t = np.linspace(0, 11.0, 11001)
    rate = table.rate_at(t)[:, 1]
    assert rate.max() <= 10 * DEG * (1 + 1e-12)
    assert rate.max() == pytest.approx(10 * DEG, rel=1e-12)
    accel = np.diff(rate) / np.diff(t)
    assert np.abs(accel).max() <= 5 * DEG * (1 + 1e-6)
    pose = table.true_pose_at(t)[:, 1]
    assert np.all(np.diff(pose) >= -1e-15)  # no reversal on the way
    statuses = run(clock, table, 12.0)
    assert statuses[-1].positions["middle"] == pytest.approx(90 * DEG, abs=0.05 * ARCSEC)
    assert not statuses[-1].moving


def test_a_small_step_is_triangular():
    table, _ = ready()
    table.move_by("outer", 2 * ARCSEC)
    a = 20 * DEG
    assert table._frames[0].t_arrive == pytest.approx(2 * math.sqrt(2 * ARCSEC / a), rel=1e-12)
    peak = table.rate_at(np.array([math.sqrt(2 * ARCSEC / a)]))[0, 0]
    assert peak == pytest.approx(math.sqrt(a * 2 * ARCSEC), rel=1e-9)  # ~0.1 deg/s: below breakaway


def test_move_from_motion_blends_without_a_jump():
    table, clock = ready()
    table.move_to("outer", 90 * DEG)
    clock.advance(2.0)
    p_before, v_before = table.true_pose()[0], table.rate()[0]
    table.move_to("outer", -10 * DEG)  # reverse while cruising
    assert table.true_pose()[0] == pytest.approx(p_before, abs=1e-15)
    assert table.rate()[0] == pytest.approx(v_before, abs=1e-15)
    t = np.linspace(2.0, 12.0, 20001)
    accel = np.diff(table.rate_at(t)[:, 0]) / np.diff(t)
    assert np.abs(accel).max() <= 20 * DEG * (1 + 1e-6)
    run(clock, table, 15.0)
    assert table.status().positions["outer"] == pytest.approx(-10 * DEG, abs=0.05 * ARCSEC)


def test_encoder_reads_the_true_position_quantised_to_the_resolution():
    table, clock = ready()
    table.move_to("inner", 3.3 * DEG)
    table.move_to("middle", 0.123 * DEG)
    for _ in range(150):
        clock.advance(0.01)
        st, true = table.status(), table.true_pose()
        for k, (frame, res) in enumerate((("middle", 0.1 * ARCSEC), ("inner", 1.0 * ARCSEC))):
            counts = st.positions[frame] / res
            assert counts == pytest.approx(round(counts), abs=1e-6)
            assert abs(st.positions[frame] - true[k + 1]) <= res / 2 * (1 + 1e-9)


def test_ringing_overshoots_then_decays_into_the_window():
    table, clock = ready(station("settle_tau: 0.3 s, settle_freq: 2 Hz, overshoot: 1 %, max_overshoot: 4 arcsec, "
                                 "tolerance: 0.5 arcsec, dwell: 0.2 s"))
    table.move_to("outer", 30 * DEG)
    f = table._frames[0]
    t_arr = f.t_arrive
    t = t_arr + np.linspace(0, 3.0, 3001)
    err = table.true_pose_at(t)[:, 0] - 30 * DEG
    amp = 4 * ARCSEC  # 1 % of 30 deg is capped at 4 arcsec
    assert err.max() > 0.3 * amp  # overshoots in the direction of travel
    envelope = amp * np.exp(-(t - t_arr) / 0.3)
    assert np.all(np.abs(err) <= envelope + 1e-15)
    # In position once the envelope is inside 0.5 arcsec (0.3 s * ln 8) and a 0.2 s dwell has passed.
    t_in = t_arr + 0.3 * math.log(8) + 0.2
    assert f.t_inpos == pytest.approx(t_in, abs=1e-12)
    clock.sleep_until(t_in - 0.01)
    assert not table.status().in_position["outer"]
    clock.sleep_until(t_in + 0.001)
    st = table.status()
    assert st.in_position["outer"] and not st.moving
    # The ringing is cut to exactly zero once negligible: the table is then bit-for-bit at rest.
    clock.sleep_until(t_arr + 20)
    assert table.true_pose()[0] == 30 * DEG and table.at_rest()


def test_target_beyond_travel_faults_with_the_reason_and_stops_everything():
    table, clock = ready(station(middle_travel="[-90 deg, 90 deg]"))
    table.move_to("outer", 45 * DEG)
    clock.advance(1.0)
    table.move_to("middle", 100 * DEG)
    st = table.status()
    assert st.fault
    assert "travel" in st.fault_reason and "middle" in st.fault_reason and "100" in st.fault_reason
    run(clock, table, 3.0)
    assert table.true_pose()[1] == 0.0  # the bad move never started
    assert table.at_rest() and table.true_pose()[0] < 45 * DEG  # outer braked short of its target
    table.move_to("outer", 45 * DEG)  # ignored while faulted
    assert table.at_rest()
    table.clear_fault()
    table.move_to("middle", 60 * DEG)
    run(clock, table, 20.0)
    assert not table.status().fault
    assert table.status().positions["middle"] == pytest.approx(60 * DEG, abs=0.05 * ARCSEC)


def test_stop_decelerates_at_max_accel_to_rest():
    table, clock = ready()
    table.move_to("outer", 180 * DEG)
    clock.advance(3.0)  # cruising at 20 deg/s since t = 1 s
    p0, v0 = table.true_pose()[0], table.rate()[0]
    assert v0 == pytest.approx(20 * DEG)
    table.stop()
    t = 3.0 + np.linspace(0, 1.0, 1001)  # v / a = 1 s of braking
    rate = table.rate_at(t)[:, 0]
    assert np.all(np.diff(rate) <= 1e-15)  # slows down monotonically, never jumps
    assert rate[0] == pytest.approx(v0, abs=1e-12)
    assert np.diff(rate) / np.diff(t) == pytest.approx(-20 * DEG, rel=1e-6)
    assert rate[-1] == pytest.approx(0.0, abs=1e-12)
    run(clock, table, 2.0)
    assert table.true_pose()[0] == pytest.approx(p0 + v0**2 / (2 * 20 * DEG), abs=1e-3 * ARCSEC)
    assert not table.status().moving and table.status().in_position["outer"]


def test_injected_fault_raises_the_bit_and_brakes():
    table, clock = ready()
    table.move_to("inner", 90 * DEG)
    clock.advance(2.0)
    table.inject_fault("amplifier overtemperature")
    st = table.status()
    assert st.fault and st.fault_reason == "amplifier overtemperature"
    run(clock, table, 2.0)
    assert table.at_rest()
    assert table.true_pose()[2] < 90 * DEG


def test_commands_a_controller_would_refuse():
    clock = VirtualClock()
    table = SimTurntable(station(), clock)
    table.move_to("outer", 1 * DEG)
    assert table.status().fault and "disabled" in table.status().fault_reason
    table.clear_fault()
    table.enable()
    table.move_to("middle", 1 * DEG, rate=15 * DEG)
    assert table.status().fault and "max_rate" in table.status().fault_reason
    with pytest.raises(ValueError, match="unknown frame"):
        table.move_to("iner", 0.0)


def test_disable_brakes_and_refuses_moves():
    table, clock = ready()
    table.move_to("outer", 90 * DEG)
    clock.advance(1.5)
    table.disable()
    assert not table.status().enabled
    run(clock, table, 2.0)
    assert table.at_rest()


def test_steps_accumulate_on_the_setpoint():
    table, clock = ready()
    for _ in range(5):
        table.move_by("middle", 2 * ARCSEC)
        run(clock, table, 0.5)
    assert table.setpoints()["middle"] == pytest.approx(10 * ARCSEC, rel=1e-12)
    run(clock, table, 10.0)
    assert table.true_pose()[1] == pytest.approx(10 * ARCSEC, rel=1e-12)
    assert table.status().positions["middle"] == pytest.approx(10 * ARCSEC, abs=1e-9 * ARCSEC)


def test_a_commanded_rate_below_the_limit_is_used():
    table, clock = ready()
    table.move_to("outer", 10 * DEG, rate=2 * DEG)
    assert table.rate_at(np.linspace(0, 6, 601))[:, 0].max() == pytest.approx(2 * DEG, rel=1e-12)


def test_vector_and_scalar_evaluation_agree():
    table, clock = ready()
    table.move_to("outer", 33 * DEG)
    table.move_to("inner", -12 * DEG)
    ts = np.linspace(0, 6, 61)
    poses = table.true_pose_at(ts)
    rates = table.rate_at(ts)
    for t, p, v in zip(ts, poses, rates):
        # The scalar path is what status() runs on every scan.
        scalar = np.array([f.eval(t) for f in table._frames])
        np.testing.assert_allclose(scalar[:, 0], p, rtol=0, atol=1e-15)
        np.testing.assert_allclose(scalar[:, 1], v, rtol=0, atol=1e-15)


def test_the_physics_is_deterministic():
    def trace():
        table, clock = ready()
        table.move_to("outer", 90 * DEG)
        clock.advance(1.234)
        table.move_by("inner", 5 * DEG)
        clock.advance(2.0)
        table.stop()
        return table.true_pose_at(np.linspace(0, 10, 1001))

    assert np.array_equal(trace(), trace())


def test_trapezoid_lands_exactly_on_the_target():
    segs, t_end = trapezoid(0.0, 0.1, -0.3, 2.0, 0.5, 0.7)
    t_last, p_last, v_last, a_last = segs[-1]
    assert (t_last, p_last, v_last, a_last) == (t_end, 2.0, 0.0, 0.0)
    # Each segment ends where the next begins.
    for (t0, p0, v0, a0), (t1, p1, v1, _) in zip(segs, segs[1:]):
        dt = t1 - t0
        assert p0 + v0 * dt + 0.5 * a0 * dt * dt == pytest.approx(p1, abs=1e-12)
        assert v0 + a0 * dt == pytest.approx(v1, abs=1e-12)


def test_a_misspelt_sim_setting_is_an_error_with_its_place():
    with pytest.raises(DiagnosticError) as e:
        SimTurntable(station("settle_tua: 0.3 s"), VirtualClock())
    d = e.value.diagnostics[0]
    assert d.code == "E201" and d.line == 4 and "settle_tau" in (d.hint or "")


def test_status_of_a_table_at_rest_follows_every_change():
    # status() of a table at rest is answered from the last one; every change must still show.
    table, clock = ready()
    table.move_by("outer", 1 * DEG)
    run(clock, table, 8.0)  # arrived, and the ringing has died out
    st = table.status()
    assert st.in_position["outer"] and table.status() is st
    table.inject_fault("e-stop")
    assert table.status().fault
    table.clear_fault()
    assert not table.status().fault
    table.move_by("outer", 10 * ARCSEC)
    clock.advance(0.01)
    assert not table.status().in_position["outer"]
    run(clock, table, 1.0)
    assert table.status().positions["outer"] == pytest.approx(1 * DEG + 10 * ARCSEC, abs=0.05 * ARCSEC)
    table.disable()
    assert not table.status().enabled



@settings(max_examples=150, deadline=None)
@given(p0=hs.floats(-10, 10), v0=hs.floats(-2, 2), target=hs.floats(-10, 10),
       vmax=hs.floats(0.01, 1.5), amax=hs.floats(0.01, 3))
def test_any_profile_lands_on_target_within_the_limits(p0, v0, target, vmax, amax):
    segs, t_end = trapezoid(0.0, p0, v0, target, vmax, amax)
    assert segs[-1] == (t_end, target, 0.0, 0.0)
    for (t0, p, v, a), (t1, p1, v1, _) in zip(segs, segs[1:]):
        dt = t1 - t0
        assert dt >= 0 and abs(a) <= amax * (1 + 1e-12)
        assert p + v * dt + 0.5 * a * dt * dt == pytest.approx(p1, abs=1e-9)
        assert v + a * dt == pytest.approx(v1, abs=1e-9)
        # Within a segment the speed is monotone, so its ends bound it; above vmax only while braking
        # an initial speed that was already above it.
        if abs(v0) <= vmax:
            assert max(abs(v), abs(v1)) <= vmax * (1 + 1e-9)


def test_position_error_within_accuracy_is_seeded_and_seen_by_the_true_pose():
    st = station("position_error: true")
    accuracy = st.gimbal("outer").accuracy  # the default, 1 arcsec

    def landed(seed, angle):
        clock = VirtualClock()
        table = SimTurntable(st, clock, seed=seed)
        table.enable()
        table.move_to("outer", angle)
        clock.advance(30.0)
        return table.status().positions["outer"], table.true_pose()[0]

    enc, true = landed(1, 40 * DEG)
    assert enc == pytest.approx(40 * DEG, abs=0.05 * ARCSEC)  # the servo puts the encoder there
    assert 0 < abs(true - 40 * DEG) <= accuracy
    assert landed(1, 40 * DEG) == (enc, true)
    assert landed(2, 40 * DEG)[1] != true
    errors = SimTurntable(st, VirtualClock(), seed=1).position_error(np.linspace(0, 2 * np.pi, 721)[:, None].repeat(3, 1))
    assert np.abs(errors).max() <= accuracy and np.ptp(errors[:, 0]) > 0.5 * accuracy
    # Its slope is at most (harmonics x accuracy) per radian: a 2 arcsec step moves by 2 arcsec to ~1e-5.
    clock = VirtualClock()
    table = SimTurntable(st, clock, seed=1)
    table.enable()
    table.move_to("outer", 40 * DEG)
    clock.advance(30.0)
    before = table.true_pose()[0]
    table.move_by("outer", 2 * ARCSEC)
    clock.advance(10.0)
    assert table.true_pose()[0] - before == pytest.approx(2 * ARCSEC, rel=4 * 4 * accuracy)


@settings(max_examples=60, deadline=None)
@given(hs.lists(hs.tuples(hs.sampled_from(["outer", "middle", "inner"]), hs.floats(-20, 20), hs.floats(0, 30)),
                max_size=4),
       hs.floats(0, 40), hs.integers(1, 50), hs.booleans())
def test_motion_at_rest_equals_the_frames_own_evaluation(moves, later, n, position_error):
    """motion_at's shortcut for a table at rest gives what each frame's eval_many/release_many give."""
    table, clock = ready(station("position_error: true" if position_error else ""))
    for frame, deg, after in moves:
        table.move_by(frame, deg * DEG)
        clock.advance(after)
    clock.advance(later)
    t = clock.now() + np.arange(n) * 0.005
    pose, rate, release = table.motion_at(t)
    ref = [f.eval_many(t, want_rate=True) for f in table._frames]
    ref_pose = np.stack([p for p, _ in ref], axis=-1)
    ref_rate = np.stack([v for _, v in ref], axis=-1)
    if table._err is not None:  # the encoder-error terms are applied on top, as in motion_at
        amp, phase = table._err
        h = np.arange(1, amp.shape[1] + 1)
        arg = ref_pose[..., None] * h + phase
        ref_rate = ref_rate * (1.0 + (amp * h * np.cos(arg)).sum(axis=-1))
        ref_pose = ref_pose + (amp * np.sin(arg)).sum(axis=-1)
    assert np.array_equal(pose, ref_pose) and np.array_equal(rate, ref_rate)
    assert np.array_equal(release, np.stack([f.release_many(t) for f in table._frames], axis=-1))
