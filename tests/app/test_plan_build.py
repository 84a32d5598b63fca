"""A plan made (engine/app/plan/build.py): the station time the optimisation predicts from the trial
checks is the one `tiltlab check` gives the written file, for either design; a before-after plan ends
an after window by the sequential test where that saves station time, and says so."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tiltlab.engine.app.check import check_file
from tiltlab.engine.app.plan.build import Request, make_plan, plan_json

PAPER = str(Path(__file__).resolve().parents[2] / "procedures" / "stations" / "paper.yaml")


def _checker_se_s(checked) -> float:
    """The standard error of the checker's expected station time: its sequential windows' lengths are
    the mean over MC_PATHS paths (engine/core/check/sequential_check.py)."""
    from tiltlab.engine.model.statistics.sequential import MC_PATHS
    var = 0.0
    for m in checked.measurements:
        s = m.sequential
        if s:
            K = s["looks"]
            taus = [s["dwell_s"] * (k + 1) / K for k in range(K)]
            mean = sum(p * t for p, t in zip(s["p_stop"], taus))
            var += (sum(p * t * t for p, t in zip(s["p_stop"], taus)) - mean * mean) / MC_PATHS
    return math.sqrt(var)


@pytest.mark.parametrize("design", ["before-after", "before-after-back"])
def test_the_predicted_station_time_is_the_checks(tmp_path, design):
    out = tmp_path / "p.yaml"
    plan = make_plan(Request(PAPER, 10e-6, ("y", "z"), design=design, out_path=str(out)))
    assert plan.design == design
    assert abs(plan.longest_times_s[design] - plan.station_time_s) <= 1.0, (plan.longest_times_s, plan.station_time_s)
    out.write_text(plan.text, encoding="utf-8")
    checked = check_file(str(out))
    assert math.isclose(checked.expected_duration_s, plan.expected_station_time_s)
    assert abs(plan.times_s[design] - plan.expected_station_time_s) <= 1.0 + 4 * _checker_se_s(checked), (
        plan.times_s, plan.expected_station_time_s)


def test_a_before_after_plan_stops_when_decided_where_that_saves_time(tmp_path):
    out = tmp_path / "p.yaml"
    plan = make_plan(Request(PAPER, 10e-6, ("y", "z"), design="before-after", out_path=str(out)))
    rungs = [r for g in plan.groups for r in g.rungs]
    sequential = [r for r in rungs if r.stop_when_decided is not None]
    assert sequential, "no rung of the paper station's before-after plan uses the sequential test"
    for r in sequential:
        assert r.expected_time_s < r.time_s and r.expected_time_s < r.fixed_time_s, r
    assert plan.text.count("stop_when_decided: 0.995") == len(sequential)
    assert "fixed windows need" in plan.text or "no fixed windows are" in plan.text
    assert plan.expected_station_time_s < plan.station_time_s
    j = plan_json(plan)
    assert j["expected_station_time_s"] == plan.expected_station_time_s and j["station_time_s"] == plan.station_time_s
    assert j["axes"]["y"]["stop_when_decided"] == [r.stop_when_decided for r in plan.axis_rungs("y")[1]]


def test_a_before_after_back_plan_has_fixed_windows(tmp_path):
    plan = make_plan(Request(PAPER, 10e-6, ("z",), design="before-after-back", out_path=str(tmp_path / "p.yaml")))
    assert all(r.stop_when_decided is None for g in plan.groups for r in g.rungs)
    assert "stop_when_decided" not in plan.text
    assert plan.expected_station_time_s == plan.station_time_s
