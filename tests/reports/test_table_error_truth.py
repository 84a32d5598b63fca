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


ARCSEC = math.pi / 180 / 3600
TABLE_TRUTH = {"tilt_rad": {"x": 20 * ARCSEC, "y": -10 * ARCSEC},
               "non_orthogonality_rad": {"outer_middle": 15 * ARCSEC, "middle_inner": -8 * ARCSEC}}
UNIT = ("bias_g", "scale_factor", "misalignment_rad", "k2_per_g")


def _table_station(tmp_path: Path) -> Path:
    """The station's table with its tilt and non-orthogonality alone as the simulator's truth, which the lab
    does not declare (the fit starts from zero), and a triad of white noise and its own errors only (no dead
    band, no temperature coefficient): what the joint fit's model holds, nothing outside it."""
    data = yaml.safe_load(STATION.read_text())
    del data["table"]["errors"]
    data["table"]["sim"]["errors"] = {"tilt": {"x": "20 arcsec", "y": "-10 arcsec"},
                                      "non_orthogonality": {"outer_middle": "15 arcsec", "middle_inner": "-8 arcsec"}}
    data["imu"]["resolution"] = "0 ug"
    del data["imu"]["sim"]["bias_tc"]
    path = tmp_path / "table-truth.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _table_procedure(tmp_path: Path, station: Path, outer_twin: bool, turn_deg: float = 90.0) -> Path:
    """`tumble 12` as frame angles on the station's chain, and (`outer_twin`) the same 12 again with the outer
    frame turned `turn_deg`: the tumble alone never turns the outer frame, so its tilt and non-orthogonality
    alias."""
    from tiltlab.engine.model import orientation_schemes as schemes
    from tiltlab.engine.model.station import load_station

    geom = load_station(str(station)).geometry
    poses, near = [], None
    for d in schemes.tumble_directions(12):
        near = schemes.solve_up(geom, d, near=near)
        poses.append(np.degrees(near))
    if outer_twin:
        poses += [p + (turn_deg, 0.0, 0.0) for p in poses]
    items = ", ".join(f'"outer to {o:.6f} deg, middle to {m:.6f} deg, inner to {i:.6f} deg"' for o, m, i in poses)
    path = tmp_path / f"table-fit-{outer_twin}-{turn_deg:g}.yaml"
    path.write_text(CALIBRATION.replace("title: a 24-position tumble on a table with errors",
                                        "title: the unit's and the table's errors together")
                    .replace("params: {dwell: 10 s, settle: 2 s}", "params: {dwell: 5 s, settle: 2 s}")
                    .replace("  - calibrate: tumble 24\n    fit: [bias, scale_factor, misalignment, k2]\n",
                             f"  - calibrate: positions\n    positions: [{items}]\n"
                             "    fit: [bias, scale_factor, misalignment, k2, table_tilt, table_non_orthogonality]\n"))
    return path


def test_the_calibration_with_the_table_terms_recovers_the_units_and_the_tables_errors_over_10_seeds(tmp_path):
    """Item 4's truth: on a simulated table with a known tilt and non-orthogonality the joint fit holds the
    unit's errors and the table's within 4σ at every seed, its σ the spread over the seeds."""
    from tiltlab.drivers.sim.imu import ImuSimParams
    from tiltlab.engine.model.station import load_station

    station = _table_station(tmp_path)
    proc = _table_procedure(tmp_path, station, outer_twin=True)
    p = ImuSimParams.from_station(load_station(str(station)))
    m = p.misalignment
    unit_truth = np.concatenate([p.bias, p.scale_factor, [m[0, 1], m[0, 2], m[1, 0], m[1, 2], m[2, 0], m[2, 1]], p.k2])
    z = []
    for seed in range(10):
        session.start(str(proc), station_opt=str(station), out=str(tmp_path / f"s{seed}"), seed=seed, reports=False)
        run_dir = next((tmp_path / f"s{seed}").iterdir())
        result = write_all(run_dir, formats=("json", "md"), plots=False)
        c = result["calibration"]
        assert c["model"]["error"] is None and c["dof"] == 3 * 24 - 19, c["model"]
        t = c["table"]
        assert t["aliases"] == [] and t["rank"] == 19
        v = np.concatenate([[c[g][k] for g in UNIT for k in c[g]],
                            [t[g][k] for g in TABLE_TRUTH for k in TABLE_TRUTH[g]]])
        s = np.array([c["sigma"][g][k] for g in UNIT for k in c[g]] +
                     [t["sigma"][g][k] for g in TABLE_TRUTH for k in TABLE_TRUTH[g]], dtype=float)
        truth = np.concatenate([unit_truth, [TABLE_TRUTH[g][k] for g in TABLE_TRUTH for k in TABLE_TRUTH[g]]])
        z.append((v - truth) / s)
        if seed == 0:  # result.json keeps it, and the report shows the table's estimates
            saved = json.loads((run_dir / "result.json").read_text())["calibration"]["table"]
            assert saved["tilt_rad"] == pytest.approx(t["tilt_rad"]) and saved["groups"] == [
                "table_tilt", "table_non_orthogonality"]
            md = (run_dir / "report.md").read_text()
            assert "| table tilt | y |" in md and "| table non-orthogonality | outer_middle |" in md
    z = np.array(z)
    assert np.max(np.abs(z)) < 4.0, np.abs(z).max(axis=0)
    assert 0.7 < math.sqrt(np.mean(z ** 2)) < 1.3  # 190 values: the σ is the spread


def test_without_the_outer_twin_the_check_says_the_tables_terms_alias(tmp_path):
    from tiltlab.engine.core.check import checker
    from tiltlab.engine.lang import parser as dsl
    from tiltlab.engine.model.station import load_station

    station = _table_station(tmp_path)
    result = checker.check(dsl.load_procedure(str(_table_procedure(tmp_path, station, outer_twin=False))),
                           load_station(str(station)))
    assert [d.code for d in result.errors] == ["E472"], result.diagnostics
    assert "tilt_rad.y from non_orthogonality_rad.outer_middle" in result.errors[0].message
    twin = checker.check(dsl.load_procedure(str(_table_procedure(tmp_path, station, outer_twin=True))),
                         load_station(str(station)))
    assert twin.ok and not twin.warnings, twin.diagnostics


def test_a_barely_separating_scheme_is_warned_and_its_run_says_the_estimates_alias(tmp_path):
    from tiltlab.engine.core.check import checker
    from tiltlab.engine.lang import parser as dsl
    from tiltlab.engine.model.station import load_station

    station = _table_station(tmp_path)
    proc = _table_procedure(tmp_path, station, outer_twin=True, turn_deg=2.0)
    result = checker.check(dsl.load_procedure(str(proc)), load_station(str(station)))
    assert result.ok and [d.code for d in result.warnings] == ["W473"], result.diagnostics
    session.start(str(proc), station_opt=str(station), out=str(tmp_path / "runs"), seed=2, reports=False)
    run_dir = next((tmp_path / "runs").iterdir())
    c = write_all(run_dir, formats=("json", "md"), plots=False)["calibration"]
    (alias,) = c["table"]["aliases"]
    assert (alias["first"], alias["second"]) == ("tilt_rad.y", "non_orthogonality_rad.outer_middle")
    assert alias["correlation"] < -0.995
    # the σ hold the correlation: the estimates are still within 4σ, only wide
    t = c["table"]
    for g in TABLE_TRUTH:
        for k, v in TABLE_TRUTH[g].items():
            assert abs(t[g][k] - v) < 4 * t["sigma"][g][k], (g, k)
    assert t["sigma"]["tilt_rad"]["y"] > 10 * t["sigma"]["tilt_rad"]["x"]
    assert "The positions barely separate tilt_rad.y and non_orthogonality_rad.outer_middle" in (
        run_dir / "report.md").read_text()
