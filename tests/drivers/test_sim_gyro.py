"""The simulated gyro triad: the body's rate through the chain plus the earth's, and its error model."""

import math

import numpy as np
import pytest
from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.imu import SimImu
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.earth import EARTH_RATE, earth_rate_nav
from tiltlab.engine.model.station import parse_station

DEG = math.pi / 180
DPH = DEG / 3600  # deg/h in rad/s
LAT = 48.1 * DEG


def station(gyro_sim: str = "", gyro: str = "gyro: {arw: 0.001 deg/sqrt(h)}", accel_noise: str = "0 ug/sqrt(Hz)",
            rate: str = "200 Hz"):
    text = f"""\
tiltlab: 1
station: rate
latitude: 48.1 deg
table:
  sim: {{overshoot: 0 %}}
  frames:
    outer:  {{axis: z, max_rate: 100 deg/s, max_accel: 50 deg/s^2}}
    middle: {{axis: x, max_rate: 100 deg/s, max_accel: 50 deg/s^2}}
    inner:  {{axis: y, max_rate: 100 deg/s, max_accel: 50 deg/s^2}}
imu:
  mounting: {{x: +x, y: -z, z: +y}}
  output: specific-force
  rate: {rate}
  noise: {{density: {accel_noise}}}
  {gyro}
  sim: {{gyro: {{{gyro_sim}}}}}
"""
    return parse_station(text, "rate.yaml")


def rig(st, seed=0):
    clock = VirtualClock()
    table = SimTurntable(st, clock)
    imu = SimImu(st, table, clock, seed=seed)
    table.connect()
    table.enable()
    imu.start()
    return clock, table, imu


def collect(clock, imu, seconds, dt=0.01):
    """(accel, gyro) of every sample read over `seconds`."""
    batches = []
    for _ in range(int(round(seconds / dt))):
        clock.advance(dt)
        batches.append(imu.read())
    return np.concatenate([b.accel for b in batches]), np.concatenate([b.gyro for b in batches])


def truth_at(st, table, t):
    """The body's inertial rate (table + earth) in IMU axes and the specific force, at times t."""
    pose, rate, _ = table.motion_at(np.asarray(t))
    c = model.dcm(st.geometry, pose)
    h = 1e-6
    dc = (model.dcm(st.geometry, pose + h * rate) - model.dcm(st.geometry, pose - h * rate)) / (2 * h)
    w = -dc @ np.swapaxes(c, -1, -2)
    w_table = np.stack([w[..., 2, 1], w[..., 0, 2], w[..., 1, 0]], axis=-1)
    w_earth = c @ earth_rate_nav(LAT)
    f = c @ np.array([0.0, 0.0, 1.0])
    return w_table + w_earth, f


def test_at_rest_a_perfect_gyro_reads_the_earth_rate_in_its_axes():
    st = station()
    clock, table, imu = rig(st)
    table.move_to("outer", 30 * DEG)
    table.move_to("middle", 70 * DEG)
    clock.advance(8.0)
    imu.read()
    clock.advance(1.0)
    b = imu.read()
    # arw 0.001 deg/sqrt(h) at 200 Hz: σ per sample 0.85 deg/h, of a 200-sample mean 0.06 deg/h
    mean = b.gyro.mean(axis=0)
    w, _ = truth_at(st, table, b.t)
    np.testing.assert_allclose(mean, w.mean(axis=0), atol=0.3 * DPH)
    assert np.linalg.norm(w[0]) == pytest.approx(EARTH_RATE, rel=1e-12)
    assert EARTH_RATE / DPH == pytest.approx(15.041, abs=5e-4)


def test_the_earth_rate_vertical_component_is_omega_sin_latitude():
    """Identity pose: nav z (up) is body -y through the mounting {y: -z}."""
    st = station(gyro="gyro: {arw: 0 deg/sqrt(h)}")
    clock, table, imu = rig(st)
    clock.advance(1.0)
    b = imu.read()
    np.testing.assert_allclose(b.gyro[-1], EARTH_RATE * np.array([math.cos(LAT), -math.sin(LAT), 0.0]), atol=1e-15)


def test_the_error_model_is_applied_to_the_true_rate_in_gyro_axes():
    st = station("bias: {x: 3 deg/h, y: -2 deg/h, z: 1 deg/h}, scale_factor: {x: 300 ppm, y: -150 ppm, z: 50 ppm},"
                 " misalignment: {xy: 100 urad, zx: -50 urad}, k2: {x: 10 ppm/(deg/s)},"
                 " g_sensitivity: {y: 0.5 deg/h/g}", gyro="gyro: {arw: 0 deg/sqrt(h)}")
    clock, table, imu = rig(st)
    table.rotate("outer", 40 * DEG)
    table.move_to("middle", 35 * DEG)
    clock.advance(3.0)
    b = imu.read()
    w, f = truth_at(st, table, b.t)
    mis = np.eye(3)
    mis[0, 1], mis[2, 0] = 100e-6, -50e-6
    sf = np.array([300e-6, -150e-6, 50e-6])
    k2 = np.array([10e-6 / DEG, 0, 0])
    expect = ((1 + sf) * (w @ mis.T) + k2 * w ** 2 + np.array([3, -2, 1]) * DPH
              + np.array([0, 0.5, 0]) * DPH * f)
    assert np.abs(w).max() > 30 * DEG  # the table turned
    np.testing.assert_allclose(b.gyro, expect, rtol=0, atol=1e-9)


def test_white_noise_has_the_angle_random_walk_of_its_density():
    st = station("noise: 0.2 deg/sqrt(h)", gyro="gyro: {arw: 0.2 deg/sqrt(h)}")
    clock, table, imu = rig(st, seed=3)
    g = collect(clock, imu, 100.0, dt=0.5)[1]
    # per sample σ = N·√rate: 0.2 deg/√h · √(200 Hz) = 0.2·√(200·3600) deg/h
    sigma = 0.2 * math.sqrt(200 * 3600) * DPH
    assert g.std(axis=0) == pytest.approx(np.full(3, sigma), rel=0.03)


def test_the_gyro_leaves_the_accelerometer_stream_bit_for_bit():
    a = collect(*rig(station(accel_noise="5 ug/sqrt(Hz)"), seed=7)[::2], 5.0)
    b = collect(*rig(station("noise: 1 deg/sqrt(h), bias: 2 deg/h", accel_noise="5 ug/sqrt(Hz)"), seed=7)[::2], 5.0)
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.array_equal(a[1], b[1])


def test_a_sim_gyro_needs_the_unit_to_have_one():
    with pytest.raises(DiagnosticError) as e:
        rig(station("bias: 1 deg/h", gyro=""))
    d = e.value.diagnostics[0]
    assert d.code == "E202" and "imu.gyro" in d.message and d.line == 16


@pytest.mark.parametrize("setting, code, words", [
    ("bias: 1 ug", "E203", "angular rate"),
    ("biass: 1 deg/h", "E201", "biass"),
    ("noise: -1 deg/sqrt(h)", "E206", "noise"),
    ("misalignment: {xx: 1 urad}", "E201", "xx"),
])
def test_bad_sim_gyro_settings_point_at_their_line(setting, code, words):
    with pytest.raises(DiagnosticError) as e:
        rig(station(setting))
    d = e.value.diagnostics[0]
    assert (d.code, d.line) == (code, 16) and words in d.message, d
