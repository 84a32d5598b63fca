"""The sequential test's stated error rates (engine/model/statistics/sequential.py), measured by simulating the
difference at its looks: at a true change exactly at the criterion both wrong verdicts are each at
most 1 − P (the union bound over the looks); the spending per look is what keeps them there."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest

from tiltlab.engine.model.statistics import sequential


def sigmas(sigma_full: float, looks: int = sequential.LOOKS) -> list[float]:
    # white noise: before window whole (var σ²/2), after window k/K long (var σ²/2 · K/k)
    return [sigma_full * math.sqrt(0.5 + 0.5 * looks / k) for k in range(1, looks + 1)]


@pytest.mark.parametrize("confidence", [0.8, 0.9, 0.99])
def test_wrong_verdicts_at_the_criterion_are_within_the_stated_rate(confidence):
    alpha = 1.0 - confidence
    e, paths = 10e-6, 40000
    z = sequential.z_bound(confidence)
    # a true change at f·|e|: each definite verdict is a wrong one
    _, verdict = sequential.simulate(e, sigmas(1.5e-6), z, true_ratio=0.5, paths=paths, seed=7)
    se = math.sqrt(alpha * (1 - alpha) / paths)
    assert np.mean(verdict == 1) <= alpha + 3 * se
    assert np.mean(verdict == -1) <= alpha + 3 * se


def test_one_look_without_spending_would_break_the_rate():
    # the same rule at z = Φ⁻¹(P) (no share per look) errs more often than 1 − P: the test can fail
    z = NormalDist().inv_cdf(0.9)
    _, verdict = sequential.simulate(10e-6, sigmas(1.5e-6), z, true_ratio=0.5, paths=40000, seed=7)
    assert np.mean(verdict == 1) > 0.1


def test_a_clear_step_stops_at_the_first_look():
    p = sequential.stop_probabilities(12.5e-6, sigmas(0.6e-6), sequential.z_bound(0.999))
    assert p[0] > 0.99
    assert sequential.expected_fraction(p) == pytest.approx(0.25, abs=0.01)


def test_decide_is_signed_by_the_expected_increment():
    assert sequential.decide(-10e-6, -10e-6, 1e-6, 3.0) == "resolved"
    assert sequential.decide(-1e-6, -10e-6, 1e-6, 3.0) == "unresolved"
    assert sequential.decide(-5e-6, -10e-6, 1e-6, 3.0) is None
