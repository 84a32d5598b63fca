"""A plan made (engine/app/plan/build.py): the station time the optimisation predicts from the trial
checks is the one `tiltlab check` gives the written file, for either design."""

from __future__ import annotations

from pathlib import Path

import pytest

from tiltlab.engine.app.plan.build import Request, make_plan

PAPER = str(Path(__file__).resolve().parents[2] / "procedures" / "stations" / "paper.yaml")


@pytest.mark.parametrize("design", ["before-after", "before-after-back"])
def test_the_predicted_station_time_is_the_checks(tmp_path, design):
    plan = make_plan(Request(PAPER, 10e-6, ("y", "z"), design=design, out_path=str(tmp_path / "p.yaml")))
    assert plan.design == design
    assert abs(plan.times_s[design] - plan.station_time_s) <= 1.0, (plan.times_s, plan.station_time_s)
