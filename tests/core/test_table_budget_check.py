"""The dry run's budget of the table's declared errors and W465 (engine/core/check/table_budget_check.py)."""

import math

import pytest
import yaml

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model.table_errors.budget import budget
from tiltlab.engine.model.station import load_station, parse_station

STATION = "tests/data/stations/table-errors.yaml"
STAIRCASE = "tests/data/procedures/table-errors-staircase.yaml"


def run(steps, station):
    text = ("tiltlab: 1\nprocedure: t\nparams: {dwell: 20 s, settle: 2 s, bound: 30 ug}\nsteps:\n  - start imu\n"
            + steps)
    return checker.check(dsl.parse_procedure(text, "t.yaml"), station)


def repeatability(arcsec: float):
    data = yaml.safe_load(open(STATION, encoding="utf-8").read())
    data["table"]["errors"]["step_repeatability"] = f"{arcsec} arcsec"
    return parse_station(yaml.safe_dump(data, sort_keys=False), STATION)


def test_the_check_predicts_the_budget_the_report_gives():
    st = load_station(STATION)
    res = checker.check(dsl.load_procedure(STAIRCASE), st)
    m = res.measurements[0]
    b = budget(st.geometry, m.pose_rad, [math.radians(m.planned.move_deg[f]) for f in ("outer", "middle", "inner")])
    assert m.expected_sigma_g == {"x": pytest.approx(float(b.combined_g[0, 0]), rel=1e-12)}
    assert m.budget_dominant == {"x": "step_repeatability"}
    assert m.to_json()["expected_sigma_g"] == m.expected_sigma_g


def test_w462_when_the_tables_terms_dominate_the_noise():
    steps = "  - measure: step inner by 2 arcsec\n    axes: [x]\n"
    told = [d for d in run(steps, repeatability(0.4)).diagnostics if d.code == "W465"]
    assert len(told) == 1
    assert "dominant term step_repeatability" in told[0].message and "5× its step repeatability" in told[0].message
    assert "ten times the step repeatability" in told[0].hint
    # the same step on a table ten times better: the noise dominates, no warning
    assert "W465" not in [d.code for d in run(steps, repeatability(0.01)).diagnostics]


def test_no_budget_and_no_w462_without_declared_errors():
    data = yaml.safe_load(open(STATION, encoding="utf-8").read())
    del data["table"]["errors"]
    st = parse_station(yaml.safe_dump(data, sort_keys=False), STATION)
    res = run("  - measure: step inner by 2 arcsec\n    axes: [x]\n", st)
    assert "W465" not in [d.code for d in res.diagnostics]
    assert res.measurements[0].expected_sigma_g == {} and "expected_sigma_g" not in res.measurements[0].to_json()
