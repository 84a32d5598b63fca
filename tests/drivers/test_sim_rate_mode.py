"""The simulated turntable's rate mode: `rotate(frame, rate)` and `brake(frame)`, within the limits."""

import math

import numpy as np
import pytest
from test_sim_table import DEG, ready, station


def test_rotate_reaches_its_rate_at_max_accel_and_keeps_it():
    table, clock = ready()
    table.rotate("middle", -4 * DEG)  # middle: max_accel 5 deg/s^2
    t = np.linspace(0.0, 3.0, 3001)
    rate = table.rate_at(t)[:, 1]
    assert rate[t >= 0.8 + 1e-9] == pytest.approx(-4 * DEG, rel=1e-12)  # 4 / 5 s to reach it
    assert np.abs(np.diff(rate) / np.diff(t)).max() <= 5 * DEG * (1 + 1e-6)
    clock.advance(10.0)
    st = table.status()
    assert st.moving and not st.in_position["middle"]
    assert st.positions["middle"] == pytest.approx(-(4 * 10 - 0.5 * 4 * 0.8) * DEG, abs=1e-6)
    assert table.setpoints()["outer"] == 0.0  # the other frames are left alone


def test_brake_brings_one_frame_to_rest_and_leaves_the_others():
    table, clock = ready(station("overshoot: 0 %"))  # no ringing: the profile's own rate
    table.rotate("outer", 10 * DEG)
    table.rotate("inner", 10 * DEG)
    clock.advance(2.0)
    table.brake("outer")
    assert table._frames[0].t_arrive == pytest.approx(2.5, abs=1e-12)  # 10 deg/s at 20 deg/s^2: 0.5 s
    clock.advance(1.0)
    assert table.rate()[0] == 0.0
    assert table.rate()[2] == pytest.approx(10 * DEG, rel=1e-12)


def test_a_rate_beyond_max_rate_faults_as_a_controller_would():
    table, _ = ready()
    table.rotate("middle", 11 * DEG)  # max_rate 10 deg/s
    assert table.fault and "max_rate" in table.fault_reason


def test_a_limited_frame_turns_only_to_the_end_of_its_travel():
    table, clock = ready(station(middle_travel="[-30 deg, 45 deg]"))
    table.rotate("middle", 10 * DEG)
    clock.advance(30.0)
    assert table.status().positions["middle"] == pytest.approx(45 * DEG, abs=1e-9)
    assert not table.status().moving


def test_rotate_while_disabled_faults():
    table, _ = ready()
    table.disable()
    table.rotate("outer", 1 * DEG)
    assert table.fault and "disabled" in table.fault_reason
    assert math.isfinite(table.true_pose()[0])
