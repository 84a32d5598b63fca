"""The dwells and repeats of a plan (engine/model/plan/dwell.py): the choice meets the asked probability
and costs no more station time than the best of every combination of options, found by brute force."""

from __future__ import annotations

import itertools
import math

import pytest

from tiltlab.engine.model.plan import dwell as plan_dwell
from tiltlab.engine.model.noise import NoiseModel
from tiltlab.engine.model.statistics.scatter_test import REJECT_P

UG = 1e-6
MODEL = NoiseModel(density=2 * UG, bias_instability=0.12 * UG, random_walk=0.015 * UG)


def _q(e, overhead=(8.0, 14.0, 20.0)):
    return plan_dwell.RungQuestion({"y": e}, {"y": MODEL}, 5.06, 5.4, {n + 1: o for n, o in enumerate(overhead)})


def _pareto(options):
    return [c for c in options if not any(o.time_s <= c.time_s and o.p_right > c.p_right
                                          or o.time_s < c.time_s and o.p_right >= c.p_right for o in options)]


def _p_all(combo) -> float:
    """P(every rung right), a false rejection by the reports' test of σ counted as lost: repeats give
    the test degrees of freedom, so a choice with any has the factor 1 − REJECT_P."""
    return math.prod(c.p_right for c in combo) * ((1 - REJECT_P) if any(c.repeats > 1 for c in combo) else 1.0)


@pytest.mark.parametrize("design", ["before-after", "before-after-back"])
def test_the_choice_is_the_least_time_that_reaches_the_confidence(design):
    questions = [_q(8 * UG), _q(12.5 * UG), _q(19.5 * UG)]
    dwells = tuple(range(2, 301, 3))
    chosen = plan_dwell.choose(questions, design, 10 * UG, 0.95, dwells=dwells)
    assert _p_all(chosen) >= 0.95
    # brute force over every rung's undominated options (a dominated one is never in the optimum)
    opts = [_pareto(plan_dwell.options(q, design, 10 * UG, dwells=dwells)) for q in questions]
    best = min(sum(c.time_s for c in combo) for combo in itertools.product(*opts) if _p_all(combo) >= 0.95)
    assert sum(c.time_s for c in chosen) <= best * 1.005


def test_repeats_are_worth_it_only_for_a_rung_that_must_fail():
    """Any unresolved repeat fails a rung, every repeat must pass for resolved: with a small overhead
    per repeat the planner repeats the lower rung, never the upper one."""
    cheap = (1.0, 2.0, 3.0)
    chosen = plan_dwell.choose([_q(8 * UG, cheap), _q(12.5 * UG, cheap)], "before-after", 10 * UG, 0.95)
    assert chosen[1].repeats == 1
    p1 = plan_dwell.options(_q(8 * UG, cheap), "before-after", 10 * UG, dwells=(60,))
    assert p1[1].p_right > p1[0].p_right  # two repeats of a rung that must fail: more likely to fail


def test_an_unreachable_confidence_says_so():
    with pytest.raises(plan_dwell.Unreachable, match="at most"):
        plan_dwell.choose([_q(9.9 * UG)], "before-after", 10 * UG, 0.95, dwells=(2, 10, 60))


def test_a_rung_below_the_noise_at_every_dwell_says_which_and_why():
    with pytest.raises(plan_dwell.Unreachable, match=r"the 0\.2 µg rung cannot be judged at any dwell: .* least σ"):
        plan_dwell.choose([_q(0.2 * UG), _q(12.5 * UG)], "before-after", 10 * UG, 0.95, dwells=(2, 60, 600))


def _pareto_expected(options):
    return [c for c in options if not any(o.expected_time_s <= c.expected_time_s and o.p_right > c.p_right
                                          or o.expected_time_s < c.expected_time_s and o.p_right >= c.p_right
                                          for o in options)]


def test_a_sequential_test_is_chosen_where_its_expected_time_is_less():
    """With sequential options (before-after) the choice is the least expected station time that reaches the
    confidence over fixed and sequential options alike (brute force), and no more than the fixed-only one."""
    questions = [_q(8 * UG), _q(12.5 * UG), _q(19.5 * UG)]
    dwells = tuple(range(2, 301, 3))
    chosen = plan_dwell.choose(questions, "before-after", 10 * UG, 0.95, dwells=dwells, sequential=True)
    fixed = plan_dwell.choose(questions, "before-after", 10 * UG, 0.95, dwells=dwells)
    assert _p_all(chosen) >= 0.95
    assert any(c.stop_when_decided == plan_dwell.SEQ_CONFIDENCE for c in chosen)
    assert sum(c.expected_time_s for c in chosen) < sum(c.expected_time_s for c in fixed)
    for c in chosen:
        if c.stop_when_decided is not None:
            assert c.expected_time_s < c.time_s and c.fixed_time_s > c.expected_time_s
    opts = [_pareto_expected(plan_dwell.options(q, "before-after", 10 * UG, dwells=dwells, sequential=True))
            for q in questions]
    best = min(sum(c.expected_time_s for c in combo) for combo in itertools.product(*opts) if _p_all(combo) >= 0.95)
    assert sum(c.expected_time_s for c in chosen) <= best * 1.005


def test_before_after_back_has_no_sequential_option():
    """E128: its back window follows the after window, which cannot end early."""
    opts = plan_dwell.options(_q(12.5 * UG), "before-after-back", 10 * UG, dwells=(60, 120), sequential=True)
    assert opts and all(c.stop_when_decided is None for c in opts)
