"""The simulated table's own errors (`table.sim.errors`, docs/stations.md): the angle error and the step
repeatability in the true pose, the tilt and non-orthogonality in what the simulated IMU reads, and
the declared `table.errors` never realised by the simulator."""

import math

import numpy as np
import pytest

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.sim.imu import SimImu
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.station import parse_station
from tiltlab.engine.model.table_errors.model import Harmonic, TableErrors

DEG = math.pi / 180
ARCSEC = DEG / 3600


def station(sim_errors: str = "", declared: str = ""):
    text = f"""\
tiltlab: 1
station: test
table:
  sim:
    overshoot: 0 %
    errors: {{{sim_errors}}}
  errors: {{{declared}}}
  frames:
    outer:  {{axis: z, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    middle: {{axis: x, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    inner:  {{axis: y, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
imu:
  output: gravity-vector
  rate: 200 Hz
  noise: {{density: 0 ug/sqrt(Hz)}}
"""
    return parse_station(text, "test.yaml")


def rig(st, seed=0):
    clock = VirtualClock()
    table = SimTurntable(st, clock, seed=seed)
    imu = SimImu(st, table, clock, seed=seed)
    table.connect()
    table.enable()
    imu.start()
    return clock, table, imu


def test_the_true_angle_carries_the_frames_angle_error_harmonics():
    st = station("angle_error: {middle: [{harmonic: 1, amplitude: 2 arcsec, phase: 30 deg}, "
                 "{harmonic: 3, amplitude: 0.5 arcsec, phase: 0 deg}]}")
    clock, table, _ = rig(st)
    for target in (10.0, 47.0, -120.0):
        table.move_to("middle", target * DEG)
        clock.advance(20.0)
        th = table.setpoints()["middle"]
        e = 2 * ARCSEC * math.sin(th + 30 * DEG) + 0.5 * ARCSEC * math.sin(3 * th)
        assert table.true_pose()[1] - th == pytest.approx(e, rel=1e-9, abs=1e-15)
        assert table.true_pose()[0] == 0.0 and table.true_pose()[2] == 0.0


def test_every_commanded_move_lands_with_a_draw_of_the_step_repeatability():
    st = station("step_repeatability: {inner: 0.5 arcsec}")
    clock, table, _ = rig(st, seed=4)
    offsets = []
    for k in range(400):
        table.move_by("inner", 2 * ARCSEC)
        clock.advance(1.0)
        offsets.append(table.true_pose()[2] - table.setpoints()["inner"])
        assert table.true_pose()[1] == 0.0  # frames without a repeatability land exactly
    offsets = np.array(offsets)
    assert np.std(offsets) == pytest.approx(0.5 * ARCSEC, rel=0.1)
    assert abs(np.mean(offsets)) < 4 * 0.5 * ARCSEC / math.sqrt(400)
    assert len(set(offsets.tolist())) == 400  # a new draw per move
    clock, again, _ = rig(st, seed=4)
    again.move_by("inner", 2 * ARCSEC)
    clock.advance(1.0)
    assert again.true_pose()[2] - again.setpoints()["inner"] == offsets[0]  # the seed's, reproducibly


def test_the_simulated_imu_reads_through_the_tables_true_tilt_and_non_orthogonality():
    st = station("tilt: {x: 20 arcsec, y: -10 arcsec}, non_orthogonality: {outer_middle: 15 arcsec, middle_inner: -8 arcsec}")
    clock, table, imu = rig(st)
    table.move_to("middle", 30 * DEG)
    table.move_to("inner", -50 * DEG)
    clock.advance(10.0)
    batch = imu.read()
    truth = TableErrors(tilt_rad=(20 * ARCSEC, -10 * ARCSEC), non_orthogonality_rad=(15 * ARCSEC, -8 * ARCSEC))
    g = model.Geometry(*(getattr(st.geometry, k) for k in ("axes", "signs", "mounting", "f_n")), truth)
    want = model.reading(g, table.true_pose_at(batch.t))
    assert np.abs(batch.accel - want).max() < 1e-15
    assert np.abs(batch.accel - model.reading(st.geometry, table.true_pose_at(batch.t))).max() > 1e-5


def test_the_declared_errors_are_the_models_not_the_simulators():
    st = station(declared="tilt: {x: 20 arcsec, y: 0 arcsec, u: 5 arcsec}, step_repeatability: 1 arcsec")
    assert st.geometry.errors.tilt_rad[0] == pytest.approx(20 * ARCSEC)
    clock, table, imu = rig(st)
    table.move_to("middle", 30 * DEG)
    clock.advance(10.0)
    batch = imu.read()
    assert np.abs(batch.accel - model.reading(st.ideal_geometry, table.true_pose_at(batch.t))).max() < 1e-15
    assert table.true_pose()[1] == table.setpoints()["middle"]


def test_the_truth_has_no_uncertainties():
    with pytest.raises(DiagnosticError) as e:
        SimTurntable(station("tilt: {x: 20 arcsec, u: 5 arcsec}"), VirtualClock())
    (d,) = e.value.diagnostics
    assert d.code == "E201" and "unknown key 'u'" in d.message and d.line == 6


def test_an_angle_error_written_as_sine_and_cosine_is_the_amplitude_and_phase():
    h = Harmonic(2, 3.0 * math.cos(0.4), 3.0 * math.sin(0.4))
    e = TableErrors(angle_error=((), (h,), ()))
    th = np.linspace(-3, 3, 7)
    assert np.allclose(e.angle(1, th), 3.0 * np.sin(2 * th + 0.4), rtol=1e-14, atol=0)
    d = 1e-5
    assert np.allclose(e.angle_difference(1, th, d), 3.0 * (np.sin(2 * (th + d) + 0.4) - np.sin(2 * th + 0.4)),
                       rtol=1e-9, atol=0)
