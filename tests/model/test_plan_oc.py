"""The operating characteristic (engine/model/plan/oc.py) against the reports' own rules: draws of the
estimate judged by reports/analysis/measurements.py (`judge`, `group_verdict`, `resolution_bracket`)
must give the frequencies the characteristic predicts."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from tiltlab.drivers.sim.imu import play
from tiltlab.engine.model.plan import oc as plan_oc
from tiltlab.engine.model.statistics.chi2 import chi2_sf
from tiltlab.reports.analysis.measurements import Group, GroupAxis, group_verdict, judge, resolution_bracket
from tiltlab.reports.analysis.sigma.repeats import REJECT_P

UG = 1e-6


def _draws(e, sigma, r, n, rng):
    mu = plan_oc.true_change(e, r)
    return [judge(rng.gauss(mu, sigma), e, sigma)[0] for _ in range(n)]


def _tol(p, n):
    return 4.0 * math.sqrt(max(p * (1 - p), 1e-4) / n)


@pytest.mark.parametrize("e, sigma, r", [(8 * UG, 0.2 * UG, 10 * UG), (12.5 * UG, 0.3 * UG, 10 * UG),
                                         (10 * UG, 0.2 * UG, 10 * UG), (5.12 * UG, 0.4 * UG, 10 * UG),
                                         (6 * UG, 0.5 * UG, 5 * UG), (4 * UG, 0.62 * UG, 10 * UG)])
def test_one_measurement_verdicts_are_those_judge_gives(e, sigma, r):
    rng = random.Random(1)
    n = 20000
    seen = _draws(e, sigma, r, n, rng)
    p = plan_oc.measurement_probabilities(e, sigma, r)
    assert math.isclose(sum(p.values()), 1.0, rel_tol=1e-12)
    for v in ("resolved", "unresolved", "inconclusive"):
        assert abs(seen.count(v) / n - p[v]) < _tol(p[v], n), (v, seen.count(v) / n, p[v])


def test_a_measurement_below_the_noise_is_below_noise_whatever_it_observes():
    p = plan_oc.measurement_probabilities(2 * UG, 0.5 * UG, 10 * UG)  # 3σ = 1.5 µg ≥ half of 2 µg
    assert p == {"resolved": 0.0, "unresolved": 0.0, "inconclusive": 0.0, "below-noise": 1.0}
    assert judge(0.0, 2 * UG, 0.5 * UG)[0] == "below-noise"


def test_a_step_of_exactly_the_resolution_is_the_borderline():
    """The dead band gives half the expected change at |e| = r: resolved only on a 3σ excursion."""
    p = plan_oc.measurement_probabilities(10 * UG, 0.2 * UG, 10 * UG)
    assert math.isclose(p["resolved"], plan_oc.phi(-3.0), rel_tol=1e-9)
    assert math.isclose(p["unresolved"], plan_oc.phi(-3.0), rel_tol=1e-9)


@pytest.mark.parametrize("repeats", [1, 2, 3])
def test_group_verdicts_are_those_group_verdict_gives(repeats):
    rng = random.Random(repeats)
    e, sigma, r = 8.5 * UG, 0.35 * UG, 10 * UG
    n = 12000
    got = {"resolved": 0, "failed": 0, "other": 0}
    for _ in range(n):
        v = group_verdict(_draws(e, sigma, r, repeats, rng))
        got["resolved" if v == "resolved" else "failed" if v in ("unresolved", "mixed") else "other"] += 1
    p = plan_oc.group_probabilities(plan_oc.measurement_probabilities(e, sigma, r), repeats)
    for k in got:
        assert abs(got[k] / n - p[k]) < _tol(p[k], n), (k, got[k] / n, p[k])


def _group(e, verdict, i):
    ga = GroupAxis("y", 1, e, None, None, None, None, None, None, [verdict], verdict)
    return Group(f"g{i}", i, i, None, {}, {}, ["y"], [i], {"y": ga})


@pytest.mark.parametrize("r", [10 * UG, 9 * UG, 11.5 * UG, 6.5 * UG, 8 * UG])
def test_the_bracket_probability_is_that_of_resolution_bracket(r):
    """Four rungs, each with its repeats, judged and bracketed by the reports' code."""
    rng = random.Random(7)
    rungs = [(5.12 * UG, 0.45 * UG, 1), (8 * UG, 0.25 * UG, 2), (12.5 * UG, 0.3 * UG, 1), (19.5 * UG, 0.8 * UG, 1)]
    n = 8000
    inside = tight = 0
    for _ in range(n):
        groups = [_group(e, group_verdict(_draws(e, s, r, k, rng)), i) for i, (e, s, k) in enumerate(rungs)]
        b = resolution_bracket(groups, "y", r)
        if b.lower_g is not None and b.upper_g is not None and b.lower_g < r <= b.upper_g:
            inside += 1
            below = max(e for e, _, _ in rungs if e < r)
            above = min(e for e, _, _ in rungs if e >= r)
            tight += (b.lower_g, b.upper_g) == (below, above)
    probs = [(e, plan_oc.group_probabilities(plan_oc.measurement_probabilities(e, s, r), k)) for e, s, k in rungs]
    p_in, p_tight = plan_oc.bracket_probability(probs, r)
    assert abs(inside / n - p_in) < _tol(p_in, n), (inside / n, p_in)
    assert abs(tight / n - p_tight) < _tol(p_tight, n), (tight / n, p_tight)
    assert p_tight <= p_in + 1e-12


def test_the_bracket_is_open_below_and_closed_above():
    """(lower, upper] as the reports give it: a truth on the failed rung is outside, on the resolved one inside."""
    certain = [(8 * UG, {"resolved": 0.0, "failed": 1.0, "other": 0.0}),
               (12.5 * UG, {"resolved": 1.0, "failed": 0.0, "other": 0.0})]
    assert plan_oc.bracket_probability(certain, 8 * UG) == (0.0, 0.0)
    assert plan_oc.bracket_probability(certain, 12.5 * UG) == (1.0, 1.0)
    assert plan_oc.bracket_probability(certain, 10 * UG) == (1.0, 1.0)


@pytest.mark.parametrize("e", [2 * UG, 4.9 * UG, 5.12 * UG, 8 * UG, 12.5 * UG, 30 * UG])
def test_the_assumed_output_change_is_the_simulators_dead_band(e):
    """Assumption 1: a first step of e on a centred play of width r gives max(0, e − r/2)."""
    r = 10 * UG
    x = np.zeros((200, 3))
    x[100:, :] = e
    y = play(x, np.zeros(200, dtype=bool), None, r / 2)
    assert math.isclose(y[-1, 0] - y[0, 0], plan_oc.true_change(e, r), abs_tol=1e-15)


def _axis_draw(rungs, r, rng, reject_p):
    """One run of an axis as the reports judge it: the repeats' differences, the scatter test of σ
    (repeats.scatter_check's X and ν for first-step repeats), a rejection re-judging every rung with
    σ·ρ and the Student-t k, then the group verdicts and the bracket."""
    ds = [[rng.gauss(plan_oc.true_change(e, r), s) for _ in range(n)] for e, s, n in rungs]
    nu = sum(n - 1 for _, _, n in rungs)
    rho, dof = 1.0, None
    if nu:
        x = sum(sum((d - sum(g) / len(g)) ** 2 for d in g) / s ** 2 for g, (_, s, _) in zip(ds, rungs))
        if chi2_sf(x, nu) < reject_p:
            rho, dof = math.sqrt(x / nu), nu
    groups = [_group(e, group_verdict([judge(d, e, s * rho, dof=dof)[0] for d in g]), i)
              for i, (g, (e, s, _)) in enumerate(zip(ds, rungs))]
    return resolution_bracket(groups, "y", r), [gr.per_axis["y"].verdict for gr in groups]


@pytest.mark.parametrize("reject_p", [REJECT_P, 0.3])
def test_the_axis_characteristic_counts_the_reports_test_of_sigma(reject_p):
    """Repeats give the reports' χ² test of σ degrees of freedom; a false rejection re-judges the axis with
    the data's σ and a Student-t k. The characteristic must give the frequencies the reports' code does
    (a test level of 0.3 makes the rejected branch large enough to be seen in the draws)."""
    rng = random.Random(11)
    r = 10 * UG
    rungs = [(5.12 * UG, 0.12 * UG, 1), (8 * UG, 0.1 * UG, 3), (12.5 * UG, 0.1 * UG, 2), (19.5 * UG, 0.2 * UG, 1)]
    n = 6000
    inside = 0
    seen = [{"resolved": 0, "failed": 0} for _ in rungs]
    for _ in range(n):
        b, verdicts = _axis_draw(rungs, r, rng, reject_p)
        inside += b.lower_g is not None and b.upper_g is not None and b.lower_g < r <= b.upper_g
        for c, v in zip(seen, verdicts):
            c["resolved"] += v == "resolved"
            c["failed"] += v in ("unresolved", "mixed")
    oc = plan_oc.axis_characteristic(rungs, r, reject_p=reject_p)
    assert abs(inside / n - oc.p_bracket) < _tol(oc.p_bracket, n), (inside / n, oc.p_bracket)
    for c, g in zip(seen, oc.groups):
        for k in c:
            assert abs(c[k] / n - g[k]) < _tol(g[k], n), (k, c[k] / n, g[k])


def test_without_repeats_there_is_no_test_of_sigma_and_nothing_changes():
    r = 10 * UG
    rungs = [(5.12 * UG, 0.4 * UG, 1), (8 * UG, 0.27 * UG, 1), (12.5 * UG, 0.25 * UG, 1), (19.5 * UG, 0.7 * UG, 1)]
    probs = [(e, plan_oc.group_probabilities(plan_oc.measurement_probabilities(e, s, r), n)) for e, s, n in rungs]
    assert plan_oc.axis_characteristic(rungs, r).p_bracket == plan_oc.bracket_probability(probs, r)[0]
