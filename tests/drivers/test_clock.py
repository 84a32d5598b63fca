"""Clocks: a virtual one that the scan loop drives, a real one on the monotonic clock."""

import time

import pytest

from tiltlab.drivers.clock import RealClock, VirtualClock
from tiltlab.engine.core.devices import Clock


def test_virtual_clock_moves_only_when_told():
    clock = VirtualClock(t0=5.0)
    assert clock.now() == 5.0
    assert clock.now() == 5.0
    assert clock.advance(0.25) == 5.25
    clock.sleep_until(7.0)
    assert clock.now() == 7.0


def test_virtual_sleep_into_the_past_does_nothing():
    clock = VirtualClock()
    clock.advance(2.0)
    clock.sleep_until(1.0)
    assert clock.now() == 2.0


def test_virtual_clock_refuses_to_run_backwards():
    with pytest.raises(ValueError, match="backwards"):
        VirtualClock().advance(-0.1)


@pytest.mark.clock
def test_real_clock_starts_near_zero_and_sleeps():
    clock = RealClock()
    assert 0.0 <= clock.now() < 0.5
    t = clock.now() + 0.02
    clock.sleep_until(t)
    assert clock.now() >= t
    before = time.monotonic()
    clock.sleep_until(clock.now() - 1.0)  # in the past: returns at once
    assert time.monotonic() - before < 0.05


def test_both_clocks_satisfy_the_protocol():
    assert isinstance(VirtualClock(), Clock)
    assert isinstance(RealClock(), Clock)
