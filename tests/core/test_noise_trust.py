"""W462: the dry run warns when the station's noise model cannot vouch for a drift (white term only,
undated, or older than `--noise-age`) and no measure has first-step repeats whose scatter would test σ;
its hint prices the repeats in station time, and W452's dwell hint promises nothing a drift it cannot
see would break (engine/core/check/noise_trust.py)."""

import datetime as dt

import pytest

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model.station import load_station

WHITE = "tests/data/stations/drift-gm-white.yaml"
DECLARED = "tests/data/stations/drift-gm.yaml"  # dated 2026-12-15, Gauss–Markov declared
TODAY = dt.date(2026, 12, 24)

STAIR = """  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - for: k in [0.5, 0.8, 1.25, 2.0]
    steps:
      - measure: step inner by k * 10 urad
        axes: [x]
{extra}"""


def run(extra: str, station: str, **kw):
    text = ("tiltlab: 1\nprocedure: t\nparams: {dwell: 60 s, settle: 2 s, bound: 30 ug}\nsteps:\n"
            + STAIR.format(extra=extra))
    return checker.check(dsl.parse_procedure(text, "t.yaml"), load_station(station), today=TODAY, **kw)


def w462(result):
    return [d for d in result.diagnostics if d.code == "W462"]


def test_white_only_model_without_repeats_is_warned_with_the_cost_of_the_fix():
    r = run("", WHITE)
    [d] = w462(r)
    assert "white term only" in d.message and "undated" in d.message and (d.line, d.column) == (9, 9)
    assert "`repeat: 5` and `approach: true`" in d.hint
    # the cost named is what the fixed file's own check says it adds
    fixed = run("        repeat: 5\n        approach: true\n", WHITE)
    assert not w462(fixed)
    extra_min = (fixed.duration_s - r.duration_s) / 60
    named = float(d.hint.split("about ")[1].split(" min")[0])
    assert named == pytest.approx(extra_min, rel=0.1), (named, extra_min)


def test_repeats_that_are_not_first_steps_test_sigma_by_their_null_differences_alone():
    # repeats without approach are continuations on the dead band: their scatter is not the noise's
    # alone, but each repeat's before window follows the last after window with nothing moved between
    # them, a null difference the report pools (reports/analysis/sigma/repeats.py): 4·5 − 1 of them
    # (in the before-after design: the back design's before window follows its own excursion)
    r = run("        repeat: 5\n        design: before-after\n", WHITE)
    assert (r.in_run_sigma.repeats_dof, r.in_run_sigma.null_pairs, r.in_run_sigma.dof) == (0, 19, 19)
    assert r.in_run_sigma.cost_s == 0.0 and not w462(r)


def test_a_staircase_of_single_measures_has_too_few_null_differences_to_test_sigma():
    r = run("        design: before-after\n", WHITE)
    assert (r.in_run_sigma.null_pairs, r.in_run_sigma.dof) == (3, 3)
    [d] = w462(r)
    assert "3 degrees of freedom" in d.message


def test_the_check_prints_what_the_in_run_test_of_sigma_costs_in_station_time():
    from tiltlab.engine.cli.check import render_text

    once = run("        approach: true\n", WHITE)
    r = run(REPEATS, WHITE)
    assert (r.in_run_sigma.repeats_dof, r.in_run_sigma.null_pairs) == (16, 0)
    # the repeats beyond each measure's first, as the check's own timeline has them
    assert r.in_run_sigma.cost_s == pytest.approx(r.duration_s - once.duration_s, rel=0.02)
    text = render_text(r)
    assert f"in-run test of σ: ν = 16 (16 from first-step repeats, 0 null differences)" in text
    assert f"about {r.in_run_sigma.cost_s / 60:.0f} min of station time" in text
    assert r.to_json()["in_run_sigma"] == {"dof": 16, "repeats_dof": 16, "null_pairs": 0,
                                           "cost_s": pytest.approx(r.in_run_sigma.cost_s)}


def test_a_dated_model_with_a_drift_is_trusted_unless_older_than_asked():
    assert not w462(run("", DECLARED))
    assert not w462(run("", DECLARED, noise_max_age_days=30))
    [d] = w462(run("", DECLARED, noise_max_age_days=5))
    assert "9 days old (more than 5)" in d.message


def test_w452_dwell_hint_on_a_white_only_model_promises_nothing_about_drift():
    text = ("tiltlab: 1\nprocedure: t\nparams: {dwell: 1 s, settle: 2 s, bound: 30 ug}\nsteps:\n"
            "  - start imu\n  - measure: step inner by 3 urad\n    axes: [x]\n")
    r = checker.check(dsl.parse_procedure(text, "t.yaml"), load_station(WHITE), today=TODAY)
    [d] = [d for d in r.diagnostics if d.code == "W452"]
    assert "against the declared white noise alone" in d.hint and "could make every dwell too short" in d.hint


def w463(result):
    return [d for d in result.diagnostics if d.code == "W463"]


REPEATS = "        repeat: 5\n        approach: true\n"


def test_the_before_after_design_on_a_station_that_declares_no_drift_is_warned_even_with_repeats():
    # the truth bench (bench/bench_truth_undeclared.py): σ from the repeats keeps before-after's figures
    # true, but its drift-inflated σ leaves most seeds without a bracket; before-after-back does not
    r = run(REPEATS + "        design: before-after\n", WHITE)
    assert not w462(r)
    [d] = w463(r)
    assert (d.line, d.column) == (9, 9) and "declares no drift" in d.message and "before-after" in d.message
    assert "`design: before-after-back`" in d.hint
    # not before-after-back, nor a station that declares its drift
    assert not w463(run(REPEATS + "        design: before-after-back\n", WHITE))
    assert not w463(run(REPEATS, DECLARED))
    assert not w463(run("", DECLARED))


def test_a_measure_that_names_no_design_takes_the_one_that_is_right_without_a_drift_model():
    # docs/dsl.md: before-after-back where the measured axis's model is white only, and so no W463;
    # before-after where the model declares its drift, or where an option needs before-after
    r = run(REPEATS, WHITE)
    assert {m.planned.design for m in r.measurements} == {"before-after-back"} and not w463(r)
    assert {m.planned.design for m in run(REPEATS, DECLARED).measurements} == {"before-after"}
    kept = run(REPEATS + "        stop_when_decided: 0.99\n", WHITE)
    assert {m.planned.design for m in kept.measurements} == {"before-after"} and w463(kept)
    assert {m.planned.design for m in run("        return: true\n", WHITE).measurements} == {"before-after"}


def test_the_truth_benchs_two_designs_are_told_apart_by_the_dry_run():
    from pathlib import Path

    root = Path("tests/data/procedures")
    for name, warned in (("truth-repeats-before-after", True), ("truth-repeats-back", False)):
        proc = dsl.parse_procedure((root / f"{name}.yaml").read_text(encoding="utf-8"), f"{name}.yaml")
        r = checker.check(proc, load_station(WHITE), today=TODAY)
        assert bool(w463(r)) == warned, name
        assert not w462(r), name  # both test σ by their first-step repeats
