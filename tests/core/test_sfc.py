"""SFC primitives: TON timers and the transitions a waiting step yields to the scan loop."""

from __future__ import annotations

import math

import pytest

from tiltlab.engine.core.run.sfc import At, Held, NextScan, Ton, Until


class Img:
    def __init__(self, t=0.0):
        self.t = t


def scans(period=0.01, n=1000, t0=0.0):
    """Scan times on a k*period grid, as the engine makes them."""
    return [t0 + k * period for k in range(n)]


def test_ton_fires_after_its_preset_of_uninterrupted_input():
    ton = Ton(0.05)
    fired = [t for t in scans(n=20) if ton.update(True, t)]
    assert fired[0] == pytest.approx(0.05)  # on the 5th scan after the start, not the 6th
    assert ton.q and ton.elapsed(fired[-1]) == pytest.approx(0.05)


def test_ton_restarts_when_its_input_drops():
    ton = Ton(0.03)
    inputs = [True, True, False, True, True, True, True]
    q = [ton.update(i, k * 0.01) for k, i in enumerate(inputs)]
    assert q == [False, False, False, False, False, False, True]
    ton.reset()
    assert not ton.q and ton.elapsed(1.0) == 0.0


def test_ton_rejects_a_negative_preset():
    with pytest.raises(ValueError):
        Ton(-1.0)
    with pytest.raises(ValueError):
        Ton(math.nan)


def test_at_fires_on_the_first_scan_at_or_after_its_time():
    w = At(0.5)
    first = next(t for t in scans() if w.fire(Img(t)))
    assert first == pytest.approx(0.5)


def test_until_fires_on_its_condition_or_times_out():
    w = Until(lambda img: img.t > 0.2, timeout_at=1.0)
    first = next(t for t in scans() if w.fire(Img(t)))
    assert first == pytest.approx(0.21) and not w.timed_out
    w = Until(lambda img: False, timeout_at=0.3)
    first = next(t for t in scans() if w.fire(Img(t)))
    assert first == pytest.approx(0.3) and w.timed_out


def test_held_needs_the_condition_for_its_whole_preset():
    # in position from 0.1 s, out at 0.15 s (a ringing overshoot), back at 0.2 s for good
    def in_pos(img):
        return 0.1 <= img.t < 0.15 or img.t >= 0.2
    w = Held(in_pos, 0.1, timeout_at=5.0)
    first = next(t for t in scans() if w.fire(Img(t)))
    assert first == pytest.approx(0.3) and not w.timed_out


def test_next_scan_always_fires():
    assert NextScan().fire(Img(0.0))
