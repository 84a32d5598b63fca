"""The noise-sufficiency rule: one function that both `tiltlab check` (W452) and the reports'
below-noise verdict use, so a dwell the checker accepts is one the report can judge."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model import criteria
from tiltlab.engine.model.station import load_station
from tiltlab.reports.analysis.measurements import Criterion, judge

N = 2e-6  # g/√Hz, the paper station's white noise


def test_an_increment_is_decidable_when_k_sigma_is_below_half_of_it():
    assert criteria.decidable(1e-6, 0.16e-6)  # 3σ = 0.48 ug < 0.5 ug
    assert not criteria.decidable(1e-6, 0.17e-6)  # 3σ = 0.51 ug
    assert not criteria.decidable(-1e-6, 0.17e-6)  # the sign of the increment does not matter
    assert criteria.decidable(-1e-6, 0.16e-6)


def test_an_uneven_fraction_takes_the_larger_side():
    # f = 0.8: a dead sensor (d = 0) must be told from 0.8|e|, so kσ must stay below 0.8|e|
    assert criteria.decidable(1e-6, 0.25e-6, fraction=0.8)
    assert not criteria.decidable(1e-6, 0.25e-6, fraction=0.5)
    assert criteria.margin(0.2) == criteria.margin(0.8) == 0.8


def test_dwell_for_is_where_the_rule_flips():
    for e in (0.25e-6, 1e-6, -3e-6):
        t = criteria.dwell_for(e, N)
        assert t == pytest.approx((3 * N / (0.5 * abs(e))) ** 2)
        assert criteria.decidable(e, criteria.difference_sigma(N, 1.001 * t))
        assert not criteria.decidable(e, criteria.difference_sigma(N, 0.999 * t))


def test_the_staircase_numbers():
    # 2 ug/√Hz: 1 ug needs more than 144 s, 0.5 ug more than 576 s (four times the k·σ < |e| rule)
    assert criteria.dwell_for(1e-6, N) == pytest.approx(144.0)
    assert criteria.dwell_for(0.5e-6, N) == pytest.approx(576.0)
    assert criteria.dwell_for(0.0, N) == math.inf and criteria.dwell_for(1e-6, 0.0) == 0.0


@pytest.mark.parametrize("expected", [0.3e-6, -0.7e-6, 2e-6, 9e-6])
@pytest.mark.parametrize("ratio", [0.0, 0.5, 1.0])
def test_the_reports_below_noise_verdict_is_this_rule(expected, ratio):
    crit = Criterion()
    for sigma in [x * abs(expected) for x in (0.05, 0.1, 0.16, 0.1666, 0.1667, 0.17, 0.3, 1.0)]:
        verdict = judge(ratio * expected, expected, sigma, crit)[0]
        assert (verdict == "below-noise") == (not criteria.decidable(expected, sigma, crit.k_sigma, crit.fraction))


@pytest.fixture(scope="module")
def paper():
    """The paper station with white noise alone in its model (σ = N/√T, the closed form)."""
    from tiltlab.engine.model.station import parse_station

    path = "procedures/stations/paper.yaml"
    text = open(path, encoding="utf-8").read()
    for line in ("    bias_instability: 0.12 ug\n", "    random_walk: 0.015 ug/sqrt(s)\n"):
        assert line in text
        text = text.replace(line, "")
    return parse_station(text, path)


@pytest.fixture(scope="module")
def drifting():
    """The paper station as shipped: its fitted model has bias instability and a random walk."""
    return load_station("procedures/stations/paper.yaml")


def _one_measure(station, dwell_s, middle_deg=88.0):
    # the before-after design named: criteria.dwell_for is its closed form (a white-only station's
    # default is before-after-back, docs/dsl.md)
    text = ("tiltlab: 1\nprocedure: t\nparams: {step: 2 arcsec, bound: 1 ug, settle: 5 s}\nsteps:\n"
            f"  - start imu\n  - move middle to {middle_deg} deg\n"
            f"  - measure: step middle by $step\n    axes: [y]\n    dwell: {dwell_s} s\n    design: before-after\n")
    return checker.check(dsl.parse_procedure(text, "t.yaml"), station)


def test_checker_warns_exactly_when_the_report_would_say_below_noise(paper):
    # middle 88°: the 2 arcsec step gives y ≈ 0.34 ug; the old k·σ < |e| rule was met from 311 s on,
    # the report's rule only from 1245 s on
    for dwell in (60, 400, 1000, 1300, 3000):
        r = _one_measure(paper, dwell)
        (m,) = r.measurements
        below = judge(m.planned.expected_g["y"], m.planned.expected_g["y"], m.sigma_g, Criterion())[0] == "below-noise"
        assert ("W452" in [d.code for d in r.diagnostics]) == below, dwell
    assert below is False


def test_w452_names_a_dwell_that_would_suffice(paper):
    # the white-only station also gets W462 (no first-step repeats test σ) and W463 (the before-after
    # design without a declared drift): tests/core/test_noise_trust.py
    r = _one_measure(paper, 400)
    (w,) = [d for d in r.diagnostics if d.code not in ("W462", "W463")]
    (m,) = r.measurements
    need = criteria.dwell_for(m.planned.expected_g["y"], paper.noise.density)
    assert w.code == "W452" and "below-noise" in w.message
    assert f"longer than {math.ceil(need / 60 * 10) / 10:.3g} min" in w.hint
    assert [d.code for d in _one_measure(paper, need * 1.001).diagnostics] == ["W462", "W463"]


def test_with_the_stations_drift_the_checker_still_warns_exactly_when_the_report_would(drifting):
    """The same rule on the same σ: the model's (with its dead time) in both. At middle 92.36° the
    10 arcsec step gives y 2 ug; the drift makes σ fall and then rise with the dwell."""
    text = lambda dwell: (  # noqa: E731
        "tiltlab: 1\nprocedure: t\nparams: {step: 10 arcsec, bound: 24 ug, settle: 5 s}\nsteps:\n"
        "  - start imu\n  - move middle to 92.362903 deg\n"
        f"  - measure: step middle by $step\n    axes: [y]\n    dwell: {dwell} s\n")
    seen = set()
    for dwell in (20, 100, 300, 1000, 5000, 20000):
        r = checker.check(dsl.parse_procedure(text(dwell), "t.yaml"), drifting)
        (m,) = r.measurements
        below = judge(m.planned.expected_g["y"], m.planned.expected_g["y"], m.sigma_g, Criterion())[0] == "below-noise"
        assert ("W452" in [d.code for d in r.diagnostics]) == below, dwell
        seen.add(below)
    assert seen == {True, False}  # decidable in the middle, not at either end


def _bisected(sigma_at, need, lo, hi, halvings=40):
    """The reference: bisection in ln T, as the dwell search did before `crossing`."""
    for _ in range(halvings):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if sigma_at(mid) < need else (mid, hi)
    return hi


@settings(max_examples=300, deadline=None)
@given(density=st.floats(1e-7, 1e-4), bias=st.floats(0, 1e-6), walk=st.floats(0, 1e-7),
       quant=st.floats(0, 1e-6), gm=st.floats(0, 1e-6), tau=st.floats(1.0, 1e5),
       dead=st.floats(0, 60.0), design=st.sampled_from(["before-after", "before-after-back"]),
       e=st.floats(1e-8, 1e-4))
def test_the_dwell_search_finds_bisections_crossing_in_fewer_evaluations(density, bias, walk, quant, gm, tau,
                                                                          dead, design, e):
    """Regula falsi (criteria.crossing) against bisection, over noise models with every term: the same
    grid cell, a length that decides (σ below the need), and a sign change of σ − need as narrow as
    bisection's 40 halvings leave: a length it evaluated that does not decide lies that close below the
    answer. (Where σ is flat at the crossing its rounding makes several sign changes, e.g. a
    Gauss–Markov term at τ ≪ τc: each method ends at one of them, not always the same one, so the
    answers are held to that property, not to each other's value; test_the_crossing_takes_... below
    holds them to each other where the crossing is well defined.)"""
    from tiltlab.engine.model import noise

    model = noise.NoiseModel(density=density, bias_instability=bias, random_walk=walk, quantisation=quant,
                             gm_sigma=gm, gm_tau=tau)
    calls = []

    def sigma_at(t):
        calls.append(t)
        wins = noise.before_after(t, dead) if design == "before-after" else noise.before_after_back(t, dead, dead)
        return noise.sigma(model, wins)

    found = criteria.dwell_for_sigma(e, sigma_at)
    evaluated = list(calls)
    need = criteria.margin(criteria.FRACTION) * e / criteria.K_SIGMA
    grid = [0.1 * 1e8 ** (i / 120) for i in range(121)]
    first = next((i for i, t in enumerate(grid) if sigma_at(t) < need), None)
    if first is None:
        assert found == math.inf
        return
    if first == 0:
        assert found == grid[0]
        return
    assert sigma_at(found) < need and grid[first - 1] < found <= grid[first]
    width = math.log(grid[first] / grid[first - 1]) * 2.0 ** -40 + 1e-15  # in ln T (+ exp/log rounding)
    assert any(found * math.exp(-width) <= t < found and sigma_at(t) >= need for t in evaluated)


def test_the_crossing_takes_about_ten_evaluations_where_bisection_took_forty():
    calls = []

    def sigma_at(t):
        calls.append(t)
        return 1e-6 / math.sqrt(t) + 1e-9 * t  # white noise and a drift: a minimum, as with a random walk

    assert sigma_at(10.0) > 3.1e-7 > sigma_at(11.66)
    calls.clear()
    hi = criteria.crossing(sigma_at, 3.1e-7, 10.0, 11.66)
    evaluations = len(calls)
    assert sigma_at(hi) < 3.1e-7
    assert hi == pytest.approx(_bisected(sigma_at, 3.1e-7, 10.0, 11.66), rel=1e-12)
    assert evaluations <= 14 + 2  # the two ends, then the steps (bisection: 40)
