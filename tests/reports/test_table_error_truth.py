"""The table's errors in the verdict (reports/analysis/measurements.py) and the truth on simulated tables
(issue 33, item 5): declared, the verdicts and brackets are right over 20 seeds and the budget's u(e)
is the spread the simulator's draws give; without a declaration every number is as before."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from tiltlab.engine.app import session
from tiltlab.reports.analysis import measurements as A
from tiltlab.reports.analysis.run import analyse_run
from tiltlab.reports.render.write import write_all

DATA = Path(__file__).resolve().parents[1] / "data"
STATION = DATA / "stations" / "table-errors.yaml"
PROCEDURE = DATA / "procedures" / "table-errors-staircase.yaml"
UG = 1e-6


def test_the_ratios_bounds_combine_the_noise_and_the_expected_increments_uncertainty():
    d, e, s, u = 8 * UG, 10 * UG, 0.3 * UG, 0.5 * UG
    verdict, ratio, lo, hi, _ = A.judge(d, e, s, expected_sigma=u, dominant="tilt")
    kc = 3 * math.sqrt(s * s + (d * u / e) ** 2)
    assert (lo, hi) == (pytest.approx((d - kc) / e), pytest.approx((d + kc) / e)) and verdict == "resolved"
    plain = A.judge(d, e, s)
    assert plain[2] > lo and plain[3] < hi  # wider than the noise's alone
    assert A.judge(d, e, s, expected_sigma=None) == plain == A.judge(d, e, s, expected_sigma=0.0)


def test_a_step_too_uncertain_to_decide_is_inconclusive_and_names_the_dominant_term():
    d, e, s, u = 9 * UG, 10 * UG, 0.3 * UG, 2 * UG
    assert A.judge(d, e, s)[0] == "resolved"
    verdict, _, lo, hi, note = A.judge(d, e, s, expected_sigma=u, dominant="step_repeatability")
    assert verdict == "inconclusive" and lo < 0.5 <= hi
    assert "too uncertain to decide" in note and "dominant term: step_repeatability" in note
    # a dead sensor shows nothing of the expected's uncertainty: still unresolved
    assert A.judge(0.0, e, s, expected_sigma=u)[0] == "unresolved"


def _runs(station: Path, seeds, out: Path):
    for seed in seeds:
        res = session.start(str(PROCEDURE), station_opt=str(station), out=str(out / f"seed{seed}"), seed=seed,
                            reports=False)
        run_dir = Path(res.run_dir) if hasattr(res, "run_dir") else next((out / f"seed{seed}").iterdir())
        yield seed, run_dir, analyse_run(run_dir, cache=False)[2]


def test_declared_errors_verdicts_and_brackets_are_right_over_20_seeds(tmp_path):
    """No step of 0.8 r or less resolved, none of 1.25 r or more failed, no bracket that misses r; and
    most seeds bracket r from both sides (a step the budget leaves undecided gives no bound)."""
    r, two_sided = 10 * UG, 0
    for seed, run_dir, an in _runs(STATION, range(20), tmp_path):
        res = an.resolution["x"]
        assert res.brackets_true is not False and (res.upper_g is None or res.upper_g >= r), (seed, res.statement)
        assert res.lower_g is None or res.lower_g < r, (seed, res.statement)
        two_sided += bool(res.brackets_true)
        for m in an.measurements:
            a = m.results["x"]
            assert a.expected_sigma_g and m.budget["dominant"]["x"] == "step_repeatability"
            if abs(a.expected_g) <= 0.8 * r:
                assert a.verdict != "resolved", (seed, m.planned.id)
            if abs(a.expected_g) >= 1.25 * r:
                assert a.verdict != "unresolved", (seed, m.planned.id)
        if seed == 0:  # result.json and both reports give the budget
            write_all(run_dir, plots=False)
            rec = json.loads((run_dir / "result.json").read_text())["measurements"][0]
            assert rec["expected_sigma_g"]["x"] == pytest.approx(an.measurements[0].results["x"].expected_sigma_g)
            assert set(rec["budget"]) == {"terms_g", "second_order_g", "combined_g", "dominant"}
            assert "## Uncertainty budget of the expected increments" in (run_dir / "report.md").read_text()
            assert 'id="budget"' in (run_dir / "report.html").read_text()
    assert two_sided >= 16, two_sided


def _linear(tmp_path: Path) -> Path:
    """The station as a perfect linear triad (no dead band, no noise, no errors of its own): what it
    reads of a step is the table's true increment, whose spread over seeds is the repeatability's."""
    data = yaml.safe_load(STATION.read_text())
    data["imu"]["resolution"] = "0 ug"
    data["imu"]["noise"] = {"density": "0 ug/sqrt(Hz)"}
    data["imu"]["sim"] = {"breakaway_rate": "1 deg/s"}
    path = tmp_path / "linear.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_budget_is_within_20_percent_of_the_spread_over_20_seeds(tmp_path):
    z = []
    for _, _, an in _runs(_linear(tmp_path), range(20), tmp_path):
        for m in an.measurements:
            a = m.results["x"]
            z.append((a.difference_g - a.expected_g) / a.expected_sigma_g)
    rms = math.sqrt(np.mean(np.square(z)))
    assert len(z) == 160 and 0.8 <= rms <= 1.2, rms


def test_without_declared_errors_the_numbers_are_as_before(tmp_path):
    data = yaml.safe_load(STATION.read_text())
    del data["table"]["errors"]
    plain = tmp_path / "plain.yaml"
    plain.write_text(yaml.safe_dump(data, sort_keys=False))
    (_, _, an), = list(_runs(plain, [3], tmp_path))
    for m in an.measurements:
        a = m.results["x"]
        assert m.budget is None and a.expected_sigma_g is None
        assert A.judge(a.difference_g, a.expected_g, a.sigma_g, dof=None)[2] == a.ratio_low


CALIBRATION = """\
tiltlab: 1
procedure: cal
title: a 24-position tumble on a table with errors
params: {dwell: 10 s, settle: 2 s}
interlocks: ["not table.fault", "imu.alive"]
steps:
  - start imu
  - calibrate: tumble 24
    fit: [bias, scale_factor, misalignment, k2]
"""


def _calibration(tmp_path: Path, name: str, data: dict) -> dict:
    (tmp_path / "cal.yaml").write_text(CALIBRATION)
    station = tmp_path / f"{name}.yaml"
    station.write_text(yaml.safe_dump(data, sort_keys=False))
    session.start(str(tmp_path / "cal.yaml"), station_opt=str(station), out=str(tmp_path / name), seed=1, reports=False)
    run_dir = next((tmp_path / name).iterdir())
    write_all(run_dir, plots=False)
    return json.loads((run_dir / "result.json").read_text())["calibration"]


def test_undeclared_table_errors_are_flagged_by_the_calibrations_chi2(tmp_path):
    """The tumble's inputs are the model's: on a table whose errors the station does not declare they are
    arcseconds off what the triad sees, and χ² says so; declared, the inputs hold them and χ² is near
    its degrees of freedom again (the step repeatability, not in the fit's σ, keeps it a little above)."""
    data = yaml.safe_load(STATION.read_text())
    declared = _calibration(tmp_path, "declared", data)
    del data["table"]["errors"]
    undeclared = _calibration(tmp_path, "undeclared", data)
    del data["table"]["sim"]["errors"]
    ideal = _calibration(tmp_path, "ideal", data)
    assert undeclared["model"]["p_value"] < 1e-3 and undeclared["chi2"] / undeclared["dof"] > 100
    assert undeclared["residual_rms_g"] > 30 * ideal["residual_rms_g"]
    assert ideal["model"]["p_value"] > 1e-3
    assert declared["chi2"] / declared["dof"] < 2.0


def test_the_scatter_of_repeats_is_tested_with_the_tables_step_repeatability(tmp_path):
    """A table's step repeatability moves each repeat's true increment, so the scatter of first-step
    repeats holds it besides the noise: the test of σ (reports/analysis/sigma/repeats.py) counts it, and
    on a table that declares it and a sensor whose noise is the model's, σ is not taken from the data
    (at the test's 1 % level, 10 runs reject by chance at most once)."""
    from_data = [seed for seed, _, an in _runs(STATION, range(10), tmp_path)
                 if any(m.results["x"].sigma_source == "repeats" for m in an.measurements)]
    assert len(from_data) <= 1, from_data
