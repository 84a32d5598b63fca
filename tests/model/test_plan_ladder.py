"""Where a plan measures (engine/model/plan/ladder.py): on the paper station, the paper's structure (x and
y together, then z), each rung's pose giving its axes the rung as an exact first-order increment, inside
the effective range and the travel, on one branch near the centre."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model import region
from tiltlab.engine.model.plan import ladder as plan_ladder
from tiltlab.engine.model.station import load_station

REPO = Path(__file__).resolve().parents[2]
UG = 1e-6


@pytest.fixture(scope="module")
def paper():
    return load_station(REPO / "procedures" / "stations" / "paper.yaml")


def test_the_ladder_brackets_the_value_within_a_factor_1_25():
    rungs = plan_ladder.ladder(10 * UG)
    assert [round(r / UG, 6) for r in rungs] == [5.12, 8.0, 12.5, 19.53125]


def test_the_paper_station_gets_x_and_y_together_then_z(paper):
    groups = plan_ladder.plan_groups(paper, ["x", "y", "z"], 10 * UG)
    assert [g.axes for g in groups] == [("x", "y"), ("z",)]
    assert set(groups[0].move_rad) == {"inner", "middle"} and set(groups[1].move_rad) == {"middle"}


@pytest.mark.parametrize("axes", [["x", "y", "z"], ["z"], ["y"], ["x", "z"]])
def test_every_pose_gives_the_rung_and_lies_inside_the_effective_range(paper, axes):
    value = 10 * UG
    groups = plan_ladder.plan_groups(paper, axes, value)
    assert sorted(a for g in groups for a in g.axes) == sorted(axes)
    for g in groups:
        v = model.pose_vector(g.move_rad)
        intervals = region.effective_intervals(paper.geometry, model.pose_vector({}), v, list(g.axes), g.bound_g, g.frame)
        for r in g.rungs:
            pose = model.pose_vector(g.pose(r))
            inc = dict(zip(model.AXES, model.increment(paper.geometry, pose, v)))
            mags = [abs(inc[a]) for a in g.axes]
            # the smaller of the group's increments is the rung below the value, the larger above it
            edge = min(mags) if r.target_g < value else max(mags)
            assert math.isclose(edge, r.target_g, rel_tol=1e-9)
            assert max(mags) / min(mags) <= 1 + plan_ladder.TOLERANCE
            assert region.contains(intervals, r.angle_rad, 1e-9)
            # first order: the offset from where the increment vanishes stays within 5°
            assert abs(float(region.wrap(r.angle_rad - g.zero_rad))) <= plan_ladder.MAX_OFFSET


def test_a_station_that_cannot_give_the_increments_says_why(paper):
    with pytest.raises(plan_ladder.PlanError, match="first-order increments"):
        plan_ladder.plan_groups(paper, ["z"], 0.5)  # half a g: no step of arcseconds gives it
