"""The simulated triad: true input from the model, the play dead band, errors, noise, drift, timing."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.imu import SimImu, play
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.core.devices import Imu
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.station import load_station, parse_station

PAPER = Path(__file__).resolve().parents[2] / "procedures" / "stations" / "paper.yaml"
DEG = math.pi / 180
ARCSEC = DEG / 3600
UG = 1e-6


def station(sim: str = "", noise: str = "0 ug/sqrt(Hz)", resolution: str = "0 ug", rate: str = "200 Hz",
            output: str = "gravity-vector", table_sim: str = "overshoot: 0 %"):
    """A test station; by default the table does not ring after small steps (overshoot 0)."""
    text = f"""\
tiltlab: 1
station: test
table:
  sim: {{{table_sim}}}
  frames:
    outer:  {{axis: z, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    middle: {{axis: x, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    inner:  {{axis: y, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
imu:
  mounting: {{x: +x, y: -z, z: +y}}
  output: {output}
  rate: {rate}
  resolution: {resolution}
  noise: {{density: {noise}}}
  sim: {{{sim}}}
"""
    return parse_station(text, "test.yaml")


def rig(st, seed=0):
    clock = VirtualClock()
    table = SimTurntable(st, clock)
    imu = SimImu(st, table, clock, seed=seed)
    table.connect()
    table.enable()
    imu.start()
    return clock, table, imu


def collect(clock, imu, seconds, dt=0.01):
    batches = []
    for _ in range(int(round(seconds / dt))):
        clock.advance(dt)
        batches.append(imu.read())
    return (np.concatenate([b.seq for b in batches]), np.concatenate([b.t for b in batches]),
            np.concatenate([b.accel for b in batches]), np.concatenate([b.temp for b in batches]))


def test_it_is_an_imu():
    st = load_station(PAPER)
    clock = VirtualClock()
    assert isinstance(SimImu(st, SimTurntable(st, clock), clock), Imu)


def test_a_perfect_triad_reads_the_model_exactly_even_while_moving():
    st = station()
    clock, table, imu = rig(st)
    table.move_to("middle", 30 * DEG)
    table.move_to("inner", -50 * DEG)
    clock.advance(0.5)
    table.move_to("outer", 10 * DEG)  # a command mid-run: samples after it are recomputed
    seq, t, a, _ = collect(clock, imu, 6.0)
    assert np.abs(np.diff(table.true_pose_at(t), axis=0)).max() > 1e-3  # it did move
    expected = model.reading(st.geometry, table.true_pose_at(t))
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-15)


def test_samples_lie_on_the_clock_grid_and_seq_has_no_gaps():
    clock, table, imu = rig(station())
    clock.advance(0.0123)
    seq, t, _, _ = collect(clock, imu, 3.0, dt=0.0137)  # reads at odd times
    assert np.array_equal(seq, np.arange(len(seq)))
    np.testing.assert_allclose(t, np.arange(len(t)) / 200.0, atol=1e-12)
    assert t[-1] <= clock.now() < t[-1] + 1 / 200.0 + 1e-12


def test_imu_started_later_starts_on_the_next_grid_point():
    st = station()
    clock = VirtualClock()
    table = SimTurntable(st, clock)
    imu = SimImu(st, table, clock)
    assert len(imu.read()) == 0 and not imu.alive()
    clock.advance(1.0021)
    imu.start()
    clock.advance(0.1)
    b = imu.read()
    assert b.seq[0] == 0 and b.t[0] == pytest.approx(1.005, abs=1e-12)


def test_white_noise_sigma_follows_the_density():
    # N = 20 ug/sqrt(Hz) one-sided at 200 Hz: per-sample sigma = N * sqrt(100 Hz) = 200 ug.
    clock, table, imu = rig(station(noise="20 ug/sqrt(Hz)"), seed=7)
    _, _, a, _ = collect(clock, imu, 100.0, dt=0.5)
    n = a.shape[0]
    resid = a - a.mean(axis=0)
    sigma = resid.std(axis=0, ddof=1)
    # The estimate of sigma from n samples has a relative standard error of 1/sqrt(2n) = 0.5 %.
    assert sigma == pytest.approx(np.full(3, 200 * UG), rel=4 / math.sqrt(2 * n))
    lag1 = (resid[1:] * resid[:-1]).mean(axis=0) / resid.var(axis=0)
    assert np.all(np.abs(lag1) < 4 / math.sqrt(n))  # white: no correlation between samples


def test_the_simulator_generates_the_density_the_station_holds():
    """The simulator reads the white-noise density from the station record (`Station.noise`), the
    one place it is parsed into, not from the YAML again."""
    from dataclasses import replace

    from tiltlab.drivers.sim.settings import ImuSimParams

    st = load_station(PAPER)
    louder = replace(st, noise=replace(st.noise, density=5e-6))
    assert ImuSimParams.from_station(st).density == st.noise.density
    assert ImuSimParams.from_station(louder).density == 5e-6


def test_noise_of_the_paper_station_keeps_a_60s_difference_well_below_1ug():
    st = load_station(PAPER)
    sigma_diff = st.noise.density / math.sqrt(60.0)  # difference of two 60 s means
    assert sigma_diff < 0.3 * UG


def test_a_step_inside_the_dead_band_leaves_the_output_where_it_was():
    r = 10 * UG
    st = station(resolution="10 ug")
    clock, table, imu = rig(st)
    table.move_to("middle", 60 * DEG)  # a slew: the play is re-centred, and stays so until in position
    collect(clock, imu, 10.0)
    pose = table.true_pose()
    x0 = model.reading(st.geometry, pose)
    _, _, a, _ = collect(clock, imu, 1.0)
    y0 = a[-1]
    np.testing.assert_allclose(y0, x0, rtol=0, atol=1e-15)  # centred: output = input after a slew
    # The body axis an inner step moves most at this pose, and by how much per arcsec (the model).
    per_arcsec = model.increment(st.geometry, pose, [0, 0, ARCSEC])
    axis = int(np.argmax(np.abs(per_arcsec)))
    per_arcsec = abs(per_arcsec[axis])

    def step_inner(delta_g):
        table.move_by("inner", delta_g / per_arcsec * ARCSEC)  # arcsec steps: far below breakaway
        return collect(clock, imu, 8.0)[2][-1]

    out1 = step_inner(0.4 * r)
    assert out1[axis] == y0[axis]  # |Δ| = 0.4 r < r/2: nothing
    out2 = step_inner(1.5 * r)
    # The input is now 1.9 r from the centred start: the output followed by 1.9 r - r/2.
    total = model.reading(st.geometry, table.true_pose())[axis] - x0[axis]
    assert abs(total) == pytest.approx(1.9 * r, rel=1e-6)
    assert out2[axis] - y0[axis] == pytest.approx(total - math.copysign(r / 2, total), abs=1e-15)
    # Back by 0.8 r, less than the band's width r: the play sat at one edge, so nothing moves.
    out3 = step_inner(-0.8 * r)
    assert out3[axis] == out2[axis]


def test_a_slew_re_centres_the_play():
    r = 10 * UG
    st = station(resolution="10 ug")
    clock, table, imu = rig(st)
    table.move_to("inner", 30 * DEG)
    collect(clock, imu, 5.0)
    pose = table.true_pose()
    per_arcsec = model.increment(st.geometry, pose, [0, 0, ARCSEC])
    axis = int(np.argmax(np.abs(per_arcsec)))
    table.move_by("inner", 1.5 * r / abs(per_arcsec[axis]) * ARCSEC)
    _, _, a, _ = collect(clock, imu, 8.0)
    x = model.reading(st.geometry, table.true_pose())
    assert abs(a[-1][axis] - x[axis]) == pytest.approx(r / 2, rel=1e-9)  # dragged: lags by r/2
    # A slew out and back: the input returns to where it was, the play comes back centred.
    table.move_to("middle", 40 * DEG, rate=5 * DEG)
    collect(clock, imu, 12.0)
    table.move_to("middle", 0.0, rate=5 * DEG)
    _, _, a, _ = collect(clock, imu, 12.0)
    x = model.reading(st.geometry, table.true_pose())
    np.testing.assert_allclose(a[-1], x, rtol=0, atol=1e-15)  # stiction broken: centred again


def test_slow_motion_below_breakaway_drags_the_play():
    r = 10 * UG
    st = station(resolution="10 ug", sim="breakaway_rate: 1 deg/s")
    clock, table, imu = rig(st)
    table.move_to("inner", 1 * DEG, rate=0.5 * DEG)  # never faster than 0.5 deg/s
    _, t, a, _ = collect(clock, imu, 5.0)
    x = model.reading(st.geometry, table.true_pose_at(t))
    lag = np.abs(a - x)
    assert lag.max() == pytest.approx(r / 2, rel=1e-9)  # dragged along at the band's edge
    assert np.all(lag <= r / 2 * (1 + 1e-9))


def test_play_operator_by_hand():
    x = np.array([0.0, 0.3, 0.6, 1.2, 1.0, 0.4, 0.4, -0.5, 2.0])[:, None].repeat(3, axis=1)
    reset = np.zeros(9, dtype=bool)
    reset[7] = True
    y = play(x, reset, None, 0.5)
    np.testing.assert_allclose(y[:, 0], [0.0, 0.0, 0.1, 0.7, 0.7, 0.7, 0.7, -0.5, 1.5])


def test_bias_scale_factor_and_misalignment():
    st = station(sim="bias: {x: 100 ug, y: -50 ug, z: 10 ug}, scale_factor: {x: 1000 ppm, z: -500 ppm}, "
                     "misalignment: {xy: 10 arcsec, zx: -20 arcsec}")
    clock, table, imu = rig(st)
    table.move_to("middle", 25 * DEG)
    table.move_to("inner", 40 * DEG)
    _, t, a, _ = collect(clock, imu, 8.0)
    x = model.reading(st.geometry, table.true_pose_at(t))
    k = np.diag([1.001, 1.0, 0.9995]) @ np.array([[1, 10 * ARCSEC, 0], [0, 1, 0], [-20 * ARCSEC, 0, 1]])
    expected = x @ k.T + np.array([100, -50, 10]) * UG
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-15)


def test_temperature_drift_and_bias_coefficient():
    st = station(sim="bias_tc: {x: 10 ug/degC}, temperature: {value: 20 degC, drift: 36 degC/h, reference: 25 degC, "
                     "resolution: 0 degC}")
    clock, table, imu = rig(st)
    _, t, a, temp = collect(clock, imu, 10.0)
    np.testing.assert_allclose(temp, 20.0 + 0.01 * t, atol=1e-12)  # 36 degC/h = 0.01 degC/s
    x = model.reading(st.geometry, np.zeros(3))
    np.testing.assert_allclose(a[:, 0] - x[0], 10 * UG * (temp - 25.0), atol=1e-15)
    np.testing.assert_allclose(a[:, 1:], np.broadcast_to(x[1:], (len(t), 2)), atol=1e-15)


def test_random_walk_drift_steps_have_the_set_sigma():
    # q = 100 ug/sqrt(s) at 200 Hz: each step has sigma q*sqrt(5 ms) = 7.07 ug.
    clock, table, imu = rig(station(sim="drift: {model: random-walk, random_walk: 100 ug/sqrt(s)}"), seed=3)
    _, _, a, _ = collect(clock, imu, 50.0, dt=0.25)
    steps = np.diff(a, axis=0)
    n = steps.shape[0]
    assert steps.std(axis=0) == pytest.approx(np.full(3, 100 * UG * math.sqrt(0.005)), rel=4 / math.sqrt(2 * n))


def test_gauss_markov_drift_is_stationary_with_the_set_sigma():
    st = station(rate="10 Hz", sim="drift: {model: gauss-markov, sigma: 50 ug, tau: 2 s}")
    clock, table, imu = rig(st, seed=11)
    _, _, a, _ = collect(clock, imu, 4000.0, dt=1.0)
    x = model.reading(st.geometry, np.zeros(3))
    d = a - x
    # ~2000 independent stretches of 2 tau: the sigma estimate is good to a few percent.
    assert d.std(axis=0) == pytest.approx(np.full(3, 50 * UG), rel=0.12)
    lag = int(2 / 0.1)  # one tau: correlation 1/e
    rho = (d[lag:] * d[:-lag]).mean(axis=0) / d.var(axis=0)
    assert rho == pytest.approx(np.full(3, math.exp(-1)), abs=0.1)


def test_output_is_quantised_to_the_lsb():
    clock, table, imu = rig(station(noise="5 ug/sqrt(Hz)", sim="lsb: 0.5 ug"))
    _, _, a, _ = collect(clock, imu, 2.0)
    counts = a / (0.5 * UG)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_same_seed_same_samples_whatever_the_read_pattern():
    def trace(seed, dt):
        clock, table, imu = rig(load_station(PAPER), seed=seed)
        table.move_to("middle", 90 * DEG)
        out = collect(clock, imu, 8.0, dt=dt)
        table.move_by("inner", 2 * ARCSEC)
        more = collect(clock, imu, 4.0, dt=dt)
        return [np.concatenate((p, q)) for p, q in zip(out, more)]

    a = trace(5, 0.01)
    b = trace(5, 0.25)
    c = trace(6, 0.01)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)
    assert not np.array_equal(a[2], c[2])


def test_stall_stops_samples_and_alive_turns_false_after_half_a_second():
    clock, table, imu = rig(station())
    collect(clock, imu, 1.0)
    assert imu.alive()
    imu.stall()
    seq_before = imu.samples_produced
    clock.advance(0.4)
    assert imu.alive()
    assert len(imu.read()) == 0
    clock.advance(0.2)
    assert not imu.alive()
    imu.stall(False)
    clock.advance(0.1)
    b = imu.read()
    assert imu.alive()
    assert b.seq[0] == seq_before  # the stream goes on without a gap in sequence numbers
    assert b.t[0] > 1.6 - 1e-9  # nothing from the silent stretch


def test_stop_and_restart():
    clock, table, imu = rig(station())
    collect(clock, imu, 0.5)
    imu.stop()
    n = imu.samples_produced
    clock.advance(1.0)
    assert len(imu.read()) == 0 and not imu.alive()
    imu.start()
    clock.advance(0.05)
    b = imu.read()
    assert b.seq[0] == n and imu.alive()


def test_a_wrongly_typed_or_misspelt_setting_is_an_error_with_its_place():
    with pytest.raises(DiagnosticError) as e:
        SimImu(station(sim="bais: 3 ug"), SimTurntable(station(), VirtualClock()), VirtualClock())
    d = e.value.diagnostics[0]
    assert (d.code, d.line) == ("E201", 15) and "bias" in (d.hint or "")
    with pytest.raises(DiagnosticError) as e:
        SimImu(station(sim="bias: {x: 3 deg}"), SimTurntable(station(), VirtualClock()), VirtualClock())
    assert e.value.diagnostics[0].code == "E203" and "acceleration" in e.value.diagnostics[0].message


def test_gyro_is_the_body_rate_of_the_chain():
    st = station()
    clock, table, imu = rig(st)
    table.move_to("outer", 40 * DEG)
    table.move_to("middle", -30 * DEG)
    table.move_to("inner", 70 * DEG)
    clock.advance(1.7)
    b = imu.read()
    t = b.t[-1]
    h = 1e-6
    pose, rate = table.true_pose_at([t])[0], table.rate_at([t])[0]
    assert np.abs(rate).min() > 5 * DEG  # all three frames turning
    c = model.dcm(st.geometry, pose)
    dc = (model.dcm(st.geometry, pose + h * rate) - model.dcm(st.geometry, pose - h * rate)) / (2 * h)
    w = -dc @ c.T  # = [ω×]
    np.testing.assert_allclose(b.gyro[-1], [w[2, 1], w[0, 2], w[1, 0]], atol=1e-8)



def play_reference(x, reset, y0, half):
    """The play operator, one sample and one axis at a time."""
    y = np.empty_like(x)
    cur = x[0].copy() if y0 is None else np.array(y0, float)
    for k in range(x.shape[0]):
        for j in range(3):
            if reset[k]:
                cur[j] = x[k, j]
            else:
                cur[j] = min(max(cur[j], x[k, j] - half), x[k, j] + half)
        y[k] = cur
    return y


@settings(max_examples=100, deadline=None)
@given(steps=hs.lists(hs.tuples(hs.floats(-3, 3), hs.floats(-3, 3), hs.floats(-3, 3), hs.booleans()),
                      min_size=1, max_size=60),
       hold=hs.integers(0, 5), half=hs.floats(0.0, 2.0), centred=hs.booleans())
def test_play_matches_the_sample_by_sample_definition(steps, hold, half, centred):
    # Runs of constant input (hold) exercise the vectorised path, the steps the loop.
    rows = [(a, b, c) for a, b, c, _ in steps for _ in range(hold + 1)]
    resets = [r for *_, r in steps for _ in range(hold + 1)]
    x = np.cumsum(np.array(rows), axis=0)
    reset = np.array(resets) & (np.arange(len(resets)) % 7 == 0)
    y0 = None if centred else x[0] + 0.5
    np.testing.assert_array_equal(play(x, reset, y0, half), play_reference(x, reset, y0, half))


def test_a_measurement_on_the_paper_station_sees_the_step_minus_half_the_dead_band():
    # The paper's triad: r = 10 ug, N = 2 ug/sqrt(Hz), bias, scale, misalignment, drift, temperature.
    st = load_station(PAPER)
    clock, table, imu = rig(st, seed=2)
    table.move_to("middle", 60 * DEG)
    collect(clock, imu, 12.0, dt=0.5)  # slew, settle, ringing gone

    def window():
        _, _, a, _ = collect(clock, imu, 60.0, dt=0.5)
        return a.mean(axis=0)

    pose = table.true_pose()
    before = window()
    table.move_by("inner", 8 * ARCSEC)  # ~0.2 deg/s at most: the play is not re-centred
    collect(clock, imu, 5.0, dt=0.5)
    after = window()
    expected = model.increment(st.geometry, pose, [0, 0, 8 * ARCSEC])
    axis = int(np.argmax(np.abs(expected)))
    assert abs(expected[axis]) > 1.5 * st.imu_resolution  # 19.4 ug at 60 deg
    observed = after - before
    # Noise (density/sqrt(60 s)) and 65 s of Gauss-Markov drift (0.5 ug, 1800 s): sigma ~0.3 ug.
    sigma = math.hypot(st.noise.density / math.sqrt(60), 0.5 * UG * math.sqrt(2 * (1 - math.exp(-65 / 1800))))
    r = st.imu_resolution
    want = expected.copy()
    want[axis] -= math.copysign(r / 2, expected[axis])
    for j in range(3):
        small = abs(expected[j]) < r / 2  # inside the band: no change at all
        target = 0.0 if small else want[j]
        assert abs(observed[j] - target) < 4 * sigma, (j, observed[j], target)
