"""The operating characteristic of a sequential measure (engine/model/plan/sequential_oc.py) against the
runtime's stopping rule (engine/model/statistics/sequential.py `decide`) and the reports' judgement of the
stopped window (reports/analysis/measurements.py `judge` at the test's z), on draws of the looks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiltlab.engine.model import noise
from tiltlab.engine.model.noise import NoiseModel
from tiltlab.engine.model.plan import oc as plan_oc
from tiltlab.engine.model.plan import sequential_oc as so
from tiltlab.engine.model.statistics import sequential
from tiltlab.reports.analysis.measurements import Criterion, judge

UG = 1e-6
MODEL = NoiseModel(density=2 * UG, bias_instability=0.12 * UG, random_walk=0.015 * UG)
DEAD_S = 5.06


def _looks(tau: float) -> tuple:
    return tuple(float(noise.sigma_grid(MODEL, "before-after", [tau], DEAD_S, after_fraction=k / 4)[0])
                 for k in range(1, sequential.LOOKS + 1))


def _tol(p, n):
    return 4.0 * math.sqrt(max(p * (1 - p), 1e-4) / n)


def _draw(axes: dict, r: float, z: float, n: int, rng, rho: float = 1.0, k_judge: float | None = None):
    """n measures: each axis' looks drawn with the checker's covariance, stopped by `decide` when every
    axis has decided (or at the last look), each axis then judged by `judge` at the stopping look."""
    kj = z if k_judge is None else k_judge
    d = {a: rng.multivariate_normal(np.full(len(ax.sigmas_g), plan_oc.true_change(ax.expected_g, r)),
                                    so.covariance(ax.sigmas_g), n) for a, ax in axes.items()}
    K = sequential.LOOKS
    stops, verdicts = [], {a: [] for a in axes}
    for i in range(n):
        for j in range(K):
            done = all(sequential.decide(d[a][i, j], ax.expected_g, ax.sigmas_g[j], z) is not None
                       for a, ax in axes.items())
            if done or j == K - 1:
                break
        stops.append(j)
        for a, ax in axes.items():
            verdicts[a].append(judge(float(d[a][i, j]), ax.expected_g, rho * ax.sigmas_g[j],
                                     Criterion(k_sigma=kj))[0])
    return stops, verdicts


def _agree(oc, stops, verdicts, n):
    """The sampled stopping looks (unless None) and verdicts within binomial error of the characteristic's."""
    for k, p in enumerate(oc.p_stop if stops is not None else ()):
        assert abs(stops.count(k) / n - p) < _tol(p, n), (k, stops.count(k) / n, p)
    for a, got in verdicts.items():
        for v, p in oc.verdicts[a].items():
            assert abs(got.count(v) / n - p) < _tol(p, n), (a, v, got.count(v) / n, p)


@pytest.mark.parametrize("e, tau", [(8 * UG, 90), (12.5 * UG, 110), (10 * UG, 100), (19.5 * UG, 8)])
def test_one_axis_verdicts_and_stops_are_those_of_the_runtime_and_the_reports(e, tau):
    rng = np.random.default_rng(5)
    axes = {"x": so.SequentialAxis(e, _looks(tau))}
    z = sequential.z_bound(0.995)
    n = 20000
    stops, verdicts = _draw(axes, 10 * UG, z, n, rng)
    oc = so.measure_characteristic(axes, 10 * UG, z)
    _agree(oc, stops, verdicts, n)
    assert math.isclose(sum(oc.p_stop), 1.0, abs_tol=1e-6) and math.isclose(sum(oc.verdicts["x"].values()), 1.0, abs_tol=1e-6)


def test_two_axes_stop_together_and_each_is_judged_where_the_measure_stopped():
    """x decides early, y late: x is judged at y's look, where it may no longer be decided."""
    rng = np.random.default_rng(6)
    axes = {"x": so.SequentialAxis(12.5 * UG, _looks(60)), "y": so.SequentialAxis(8.5 * UG, _looks(60))}
    z = sequential.z_bound(0.995)
    n = 20000
    stops, verdicts = _draw(axes, 10 * UG, z, n, rng)
    oc = so.measure_characteristic(axes, 10 * UG, z)
    _agree(oc, stops, verdicts, n)


def test_a_rejected_sigma_rejudges_the_stopped_window_with_the_wider_k():
    rng = np.random.default_rng(7)
    axes = {"x": so.SequentialAxis(12.5 * UG, _looks(200))}
    z = sequential.z_bound(0.995)
    n = 20000
    _, verdicts = _draw(axes, 10 * UG, z, n, rng, rho=1.8, k_judge=4.4)
    oc = so.measure_characteristic(axes, 10 * UG, z, rho=1.8, k_judge=4.4)
    _agree(oc, None, verdicts, n)


def test_the_stopping_looks_are_those_the_checker_samples():
    """The checker's expected window (sequential.simulate) and the integration share the picture."""
    e, sig = 12.5 * UG, _looks(110)
    z = sequential.z_bound(0.995)
    paths = 200000
    first, _ = sequential.simulate(e, list(sig), z, plan_oc.true_change(e, 10 * UG) / e, paths=paths, seed=2)
    oc = so.measure_characteristic({"x": so.SequentialAxis(e, sig)}, 10 * UG, z)
    for k, p in enumerate(oc.p_stop):
        assert abs(float(np.mean(first == k)) - p) < _tol(p, paths)


def test_the_vectorised_erfc_is_math_erfc():
    x = np.linspace(-8.0, 20.0, 20001)
    ref = np.array([math.erfc(v) for v in x])
    assert np.max(np.abs(so.erfc(x) - ref) / ref) < 1.2e-7
