"""Truth when the station's noise model is incomplete: the station declares only its white density
while the sensor drifts (a Gauss–Markov drift of 2 µg over 600 s, or a random walk of 0.12 µg/√s).
The five first-step repeats of each step measure the σ of a difference at its own dwell and dead time
(reports/analysis/sigma/repeats.py); where their scatter rejects the model, σ is the data's with a
Student-t k. Then (observed − true)/σ has an RMS of at most 1.5, no step of 0.8 r or less is called
resolved, and no bracket excludes r. The truth is the noise-free twin run (testing/truth.py);
bench/bench_truth_undeclared.py prints the same figures over 20 seeds."""

from __future__ import annotations

from pathlib import Path

import pytest

from tiltlab.testing.truth import truth_figures

DATA = Path(__file__).parents[1] / "data"


def _figures(tmp_path, procedure: str, station: str, seeds):
    return truth_figures(DATA / "procedures" / f"{procedure}.yaml", DATA / "stations" / f"{station}.yaml",
                         seeds, tmp_path)


@pytest.mark.parametrize("station, seeds", [("drift-gm-white", range(3)), ("drift-rw-white", range(100, 102)),
                                           ("thermal-white", range(200, 202))])
def test_undeclared_drift_default_design_sigma_from_the_repeats(tmp_path, station, seeds):
    f = _figures(tmp_path, "truth-repeats-before-after", station, seeds)
    assert f.resolved_small == 0, [s.resolved_small for s in f.seeds]
    assert not [s.statement for s in f.seeds if s.lower_g is not None and s.upper_g is not None and not s.brackets]
    assert len([z for s in f.seeds for z in s.z]) == 20 * len(f.seeds)
    assert f.rms_z <= 1.5, f.rms_z


@pytest.mark.parametrize("station, seeds", [("drift-gm-white", range(3)), ("drift-rw-white", range(100, 103)),
                                           ("thermal-white", range(200, 202))])
def test_the_default_design_brackets_r_where_the_model_declares_no_drift(tmp_path, station, seeds):
    # a measure that names no design takes before-after-back on a white-only station (docs/dsl.md): its
    # figures are true, as the before-after design's are, and they conclude: a bracket around r in every
    # seed, where before-after at the same dwell forms one in about a quarter of them
    f = _figures(tmp_path, "truth-repeats-default", station, seeds)
    assert f.resolved_small == 0, [s.resolved_small for s in f.seeds]
    assert all(s.brackets for s in f.seeds), [s.statement for s in f.seeds]
    assert f.rms_z <= 1.5, f.rms_z


def test_null_differences_test_sigma_where_no_repeat_is_a_first_step(tmp_path):
    # consecutive windows at one pose with no move between them (after of one repeat, before of the
    # next) are null differences; on a white-only station with an undeclared Gauss–Markov drift they
    # reject the model's σ, which alone gives an RMS of (observed − true)/σ near 3
    from tiltlab.testing.truth import _run

    _, _, an, _ = _run(str(DATA / "procedures" / "truth-null-pairs.yaml"), str(DATA / "stations" / "drift-gm-white.yaml"),
                       tmp_path / "one", 0)
    c = an.sigma_checks["x"]
    assert (c.dof, c.null_pairs, c.groups) == (19, 19, 0) and c.rejected and c.ratio > 2
    assert {m.results["x"].sigma_source for m in an.measurements} == {"repeats"}
    assert "null differences" in an.measurements[0].results["x"].note
    # (the repeats are continuations on the dead band, so small steps are really resolved here: only σ's
    # truth is asked of this file)
    f = _figures(tmp_path / "f", "truth-null-pairs", "drift-gm-white", range(2))
    assert f.rms_z <= 1.5, f.rms_z



def quantised_at(tmp_path, start_urad: float, name: str = "truth-quantised") -> Path:
    """truth-quantised.yaml (or `name`) from another starting pose (its `start` parameter), with the
    station's path made absolute."""
    text = (DATA / "procedures" / f"{name}.yaml").read_text(encoding="utf-8")
    text = text.replace("start: 0 urad", f"start: {start_urad:g} urad").replace(
        "station: ../stations/quantised.yaml", f"station: {DATA / 'stations' / 'quantised.yaml'}")
    path = tmp_path / f"{name}-{start_urad:g}.yaml"
    path.write_text(text, encoding="utf-8")
    return path



def test_undithered_quantised_output_is_judged_quantised_with_its_lsb(tmp_path):
    from tiltlab.testing.truth import _run

    _, _, an, _ = _run(str(quantised_at(tmp_path, 1.25)), str(DATA / "stations" / "quantised.yaml"), tmp_path / "q", 0)
    assert an.quant_checks["x"].lsb_g == pytest.approx(5e-6, rel=1e-6)
    verdicts = {m.results["x"].verdict for m in an.measurements}
    assert verdicts == {"quantised"}, verdicts
    res = an.resolution["x"]
    assert res.lower_g is None and res.upper_g is None and len(res.quantised_g) == 4
    assert "quantised: the output moves in steps of 5 µg" in res.statement


@pytest.mark.parametrize("start_urad, seed", [(0.0, 0), (1.25, 1), (3.7, 2)])
def test_starts_spread_over_one_lsb_decide_on_a_quantised_output(tmp_path, start_urad, seed):
    # the design W466 proposes: the five first-step repeats of each step start at points spread over one
    # LSB (`spread: 5 urad`), so the mean of their differences is the true output change and its σ is
    # their scatter's (Student-t, 4 degrees of freedom); the bracket then holds r = 7 µg from any pose
    from tiltlab.testing.truth import _run

    _, _, an, _ = _run(str(quantised_at(tmp_path, start_urad, "truth-quantised-spread")),
                       str(DATA / "stations" / "quantised.yaml"), tmp_path / "q", seed)
    assert an.quant_checks["x"].lsb_g == pytest.approx(5e-6, rel=1e-6)
    assert {m.results["x"].verdict for m in an.measurements} == {"quantised"}  # one start alone cannot decide
    groups = [g.per_axis["x"] for g in an.groups if "x" in g.axes]
    assert [g.pooled_dof for g in groups] == [4, 4, 4, 4]
    res = an.resolution["x"]
    assert res.lower_g is not None and res.upper_g is not None, res.statement
    assert res.lower_g < 7e-6 <= res.upper_g, res.statement
    assert groups[0].verdict == "unresolved" and groups[-1].verdict == "resolved"

