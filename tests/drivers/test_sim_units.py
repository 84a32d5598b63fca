"""Several simulated units on one simulated table (`imus:`): each its own driver, errors and seed
stream, built by drivers/factory.py make_unit_imus."""

import math

import numpy as np

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.factory import make_drivers, make_unit_imus
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.station import parse_station

DEG = math.pi / 180


def two_units(left_noise="2 ug/sqrt(Hz)", left_sim="bias: {x: 10 ug, y: 0 ug, z: 0 ug}"):
    return parse_station(f"""\
tiltlab: 1
station: bench
table:
  sim: {{overshoot: 0 %}}
  frames:
    outer:  {{axis: z, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    middle: {{axis: x, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    inner:  {{axis: y, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
imus:
  left:
    unit: SN-L
    mounting: {{x: +x, y: +y, z: +z}}
    output: gravity-vector
    noise: {{density: {left_noise}}}
    sim: {{{left_sim}}}
  right:
    unit: SN-R
    mounting: {{x: +y, y: -x, z: +z}}
    output: gravity-vector
    rate: 100 Hz
    noise: {{density: 1 ug/sqrt(Hz)}}
""", "bench.yaml")


def run(st, seed=0, seconds=4.0):
    clock = VirtualClock()
    table, _ = make_drivers(st, clock, seed=seed)
    imus = make_unit_imus(st, table, clock, seed=seed)
    table.connect()
    table.enable()
    for imu in imus.values():
        imu.start()
    table.move_to("middle", 30 * DEG)
    table.move_to("inner", -50 * DEG)
    out = {name: [] for name in imus}
    for _ in range(int(seconds / 0.01)):
        clock.advance(0.01)
        for name, imu in imus.items():
            out[name].append(imu.read())
    return {name: (np.concatenate([b.t for b in bs]), np.concatenate([b.accel for b in bs]))
            for name, bs in out.items()}


def test_each_unit_reads_the_table_through_its_own_mounting_rate_and_errors():
    st = two_units(left_noise="0 ug/sqrt(Hz)", left_sim="")
    data = run(st, seconds=8.0)
    (tl, al), (tr, ar) = data["left"], data["right"]
    assert len(tl) == 2 * len(tr) - 1  # 200 Hz and 100 Hz, from t = 0 to 8 s
    pose = np.array([0.0, 30 * DEG, -50 * DEG])
    for view, a in ((st.view("left"), al), (st.view("right"), ar)):
        want = model.reading(view.geometry, pose[None])[0]
        np.testing.assert_allclose(a[-1], want, atol=5e-6)  # at rest at the end, within right's noise
    assert not np.allclose(al[-1], ar[-1], atol=1e-3)  # the mountings differ


def test_one_units_settings_do_not_change_anothers_samples():
    a = run(two_units())
    b = run(two_units(left_noise="7 ug/sqrt(Hz)", left_sim="bias: {x: 0 ug, y: 3 ug, z: 0 ug}"))
    assert np.array_equal(a["right"][1], b["right"][1])  # bit for bit
    assert not np.array_equal(a["left"][1], b["left"][1])


def test_units_draw_from_distinct_streams_and_the_seed_moves_each():
    st = two_units(left_noise="1 ug/sqrt(Hz)", left_sim="")
    a, b = run(st, seed=0), run(st, seed=1)
    assert not np.array_equal(a["right"][1], b["right"][1])
    assert not np.array_equal(a["left"][1], b["left"][1])
    # left at 200 Hz and right at 100 Hz share sample times every other sample; their noises differ
    nl = a["left"][1][::2][-100:] - a["left"][1][::2][-100:].mean(axis=0)
    nr = a["right"][1][-100:] - a["right"][1][-100:].mean(axis=0)
    assert not np.allclose(nl[:, 2], nr[:, 2])
