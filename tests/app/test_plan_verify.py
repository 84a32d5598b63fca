"""`tiltlab plan --verify`: the written plan run on the station's simulation gives each verdict as often
as the operating characteristic predicts, within binomial error (an exact two-sided binomial tail of
at least 1e-3 for every count), and the paper station's 10 µg plan meets the issue's figures."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tiltlab.engine.app.plan.build import Request, make_plan
from tiltlab.engine.app.plan.verify import verify

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "procedures" / "stations" / "paper.yaml")
UG = 1e-6
SHIPPED_TIME_S = 3122  # procedures/triaxial-resolution.yaml's station time, tiltlab check's estimate


def binomial_tail(k: int, n: int, p: float) -> float:
    """Two-sided exact binomial p-value of k successes in n at probability p."""
    pmf = [math.comb(n, i) * p ** i * (1 - p) ** (n - i) for i in range(n + 1)]
    return min(1.0, 2 * min(sum(pmf[: k + 1]), sum(pmf[k:])))


def _written(tmp_path, axes=("x", "y", "z"), design="auto"):
    out = tmp_path / "plan.yaml"
    plan = make_plan(Request(PAPER, 10 * UG, axes, design=design, out_path=str(out)))
    out.write_text(plan.text, encoding="utf-8")
    return plan, out


def _hold_within_binomial_error(v):
    n = v.runs - len(v.failures)
    assert n == v.runs, v.failures
    for a, c in v.axes.items():
        assert binomial_tail(c.bracketed, n, c.predicted_bracket) >= 1e-3, (a, c.bracketed, c.predicted_bracket)
        for r in c.rungs:
            assert binomial_tail(r.resolved, n, r.predicted_resolved) >= 1e-3, (a, r)
            assert binomial_tail(r.failed, n, r.predicted_failed) >= 1e-3, (a, r)


def test_the_binomial_tail_rejects_what_it_should():
    assert binomial_tail(10, 20, 0.5) == 1.0
    assert binomial_tail(12, 20, 0.98) < 1e-3  # 12 of 20 where 0.98 was predicted: rejected


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_observed_verdicts_hold_to_the_prediction(tmp_path):
    plan, out = _written(tmp_path)
    _hold_within_binomial_error(verify(plan, str(out), 16))


# Over 300 seeds the reports' test of σ rejects about 1 % of the axes whose rungs repeat; the
# characteristic counts it (engine/model/plan/oc.py, assumption 5).
@pytest.mark.slow
@pytest.mark.parametrize("design", ["before-after-back", "before-after"])
def test_observed_verdicts_hold_to_the_prediction_over_many_seeds(tmp_path, design):
    plan, out = _written(tmp_path, design=design)
    _hold_within_binomial_error(verify(plan, str(out), 300))


@pytest.mark.slow  # seconds of real time or many examples: .ci/run runs it after the suite
def test_the_paper_station_at_10ug_meets_the_issues_figures(tmp_path):
    """Station time at most the shipped triaxial-resolution.yaml's, brackets no wider than (8, 12.5] µg,
    predicted p_bracket ≥ 0.95 per axis, observed within 0.15 of it over a dozen seeds, and no step of
    0.8 r or less called resolved (bench/bench_plan.py prints the same figures)."""
    plan, out = _written(tmp_path)
    assert plan.station_time_s <= SHIPPED_TIME_S
    v = verify(plan, str(out), 12)
    for a in ("x", "y", "z"):
        _, rungs = plan.axis_rungs(a)
        es = [abs(r.increments_g[a]) for r in rungs]
        below, above = max(e for e in es if e < 10 * UG), min(e for e in es if e >= 10 * UG)
        assert below >= 8 * UG * (1 - 1e-9) and above <= 12.5 * UG * (1 + 1e-9)
        assert plan.p_bracket(a) >= 0.95 and plan.p_tight(a) >= 0.95
        c = v.axes[a]
        assert abs(c.bracketed / 12 - plan.p_bracket(a)) <= 0.15
        tight = sum(lo is not None and hi is not None and math.isclose(lo, below, rel_tol=1e-6)
                    and math.isclose(hi, above, rel_tol=1e-6) for lo, hi in c.brackets)
        assert abs(tight / 12 - plan.p_tight(a)) <= 0.15
        assert c.small_resolved == 0
