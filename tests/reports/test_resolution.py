"""The resolution bracket: the rule on its own, and the acceptance test on the simulator — a staircase
of steps at 0.5, 0.9, 1.1 and 2 times the IMU's configured resolution r brackets r for 20 seeds, for
r = 1 µg and r = 10 µg.

The simulator's dead band (docs/stations.md, "Simulated drivers"): after a slew a step Δ changes the
output by max(0, Δ − r/2), so the 50 % criterion holds exactly for Δ ≥ r: 0.9 r gives a ratio of 0.444,
1.1 r 0.545. The test stations' noise makes 3σ of a 5-s difference ≈ r/40, well inside that margin.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tiltlab.reports.analysis import measurements as A
from tiltlab.reports.analysis.run import analyse_run
from tiltlab.reports.render.write import write_all

DATA = Path(__file__).parents[1] / "data"


def group(step, e, verdict, axis="x"):
    ga = A.GroupAxis(axis, 1, e, None, None, None, None, None, None, [verdict], verdict)
    return A.Group(f"k{step}", step, 1, None, {}, {}, [axis], [step], {axis: ga})


def test_bracket_of_a_monotone_staircase():
    gs = [group(1, 5e-6, "unresolved"), group(2, 9e-6, "unresolved"), group(3, 11e-6, "resolved"),
          group(4, 20e-6, "resolved")]
    r = A.resolution_bracket(gs, "x", true_g=10e-6)
    assert (r.lower_g, r.upper_g, r.monotone, r.brackets_true) == (9e-6, 11e-6, True, True)
    assert "between 9 µg and 11 µg" in r.statement and "contains it" in r.statement


def test_bracket_ignores_inconclusive_steps_and_says_so():
    gs = [group(1, 5e-6, "unresolved"), group(2, 9e-6, "inconclusive"), group(3, 11e-6, "resolved")]
    r = A.resolution_bracket(gs, "x")
    assert (r.lower_g, r.upper_g) == (5e-6, 11e-6)
    assert "1 step (9 µg) was inconclusive" in r.statement


def test_the_statement_tells_second_order_steps_from_steps_below_the_noise():
    """The 8-step process measures second-order increments; a staircase's small rungs drown in noise:
    different causes, different remedies, so the sentence names each."""
    r = A.resolution_bracket([group(1, 9e-11, "degenerate")], "x", true_g=10e-6)
    assert r.statement.startswith("No resolution can be given for the x axis: its step could not test the criterion.")
    assert "1 step had a second-order expected increment at the pose" in r.statement
    assert "noise" not in r.statement and "no bracket could be formed" in r.statement
    gs = [group(1, 0.5e-6, "below-noise"), group(2, 1e-6, "below-noise"), group(3, 5e-6, "unresolved"),
          group(4, 20e-6, "resolved")]
    r = A.resolution_bracket(gs, "x")
    assert "2 steps (0.5 µg and 1 µg) were below the noise of the dwell" in r.statement
    assert "second-order" not in r.statement


def test_a_configured_resolution_on_the_brackets_open_end_is_the_borderline_not_a_contradiction():
    """A step of exactly r gives exactly half the expected change: it cannot pass the confidence bound,
    so a staircase with a rung at r brackets (r, next rung] — which agrees with r, it does not refute it."""
    gs = [group(1, 5e-6, "unresolved"), group(2, 10e-6, "unresolved"), group(3, 20e-6, "resolved")]
    r = A.resolution_bracket(gs, "x", true_g=10e-6)
    assert r.brackets_true is False  # result.json keeps the strict interval test
    assert "NOT" not in r.statement and "the bracket's lower end" in r.statement and "borderline" in r.statement
    r = A.resolution_bracket(gs, "x", true_g=4e-6)
    assert "the bracket does NOT contain it" in r.statement
    r = A.resolution_bracket(gs[:2], "x", true_g=10e-6)  # no resolved step: one-sided
    assert "CONTRADICTS" not in r.statement and "borderline" in r.statement


def test_a_non_monotone_staircase_is_bracketed_above_its_largest_failure():
    gs = [group(1, 5e-6, "resolved"), group(2, 9e-6, "unresolved"), group(3, 11e-6, "resolved"),
          group(4, 20e-6, "resolved")]
    r = A.resolution_bracket(gs, "x")
    assert (r.lower_g, r.upper_g, r.monotone) == (9e-6, 11e-6, False)
    assert "not monotone" in r.statement


def test_one_sided_results():
    up = A.resolution_bracket([group(1, 11e-6, "resolved"), group(2, 20e-6, "resolved")], "x", true_g=10e-6)
    assert (up.lower_g, up.upper_g, up.brackets_true) == (None, 11e-6, None)
    assert "11 µg or better" in up.statement and "consistent" in up.statement
    down = A.resolution_bracket([group(1, 5e-6, "unresolved")], "x", true_g=10e-6)
    assert (down.lower_g, down.upper_g) == (5e-6, None)
    assert "coarser than 5 µg" in down.statement
    wrong = A.resolution_bracket([group(1, 5e-6, "resolved")], "x", true_g=10e-6)
    assert "CONTRADICTS" in wrong.statement


def _run(procedure: Path, seed: int, out: Path) -> Path:
    from tiltlab.engine.app import session

    res = session.start(str(procedure), out=str(out), seed=seed, reports=False)
    return Path(res.run_dir) if hasattr(res, "run_dir") else max((p for p in out.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime)


@pytest.mark.parametrize("r_ug", [1, 10])
def test_staircase_brackets_the_configured_resolution_over_20_seeds(tmp_path, r_ug):
    procedure = DATA / "procedures" / f"staircase-{r_ug}ug.yaml"
    r = r_ug * 1e-6
    tight = 0
    for seed in range(20):
        out = tmp_path / f"s{seed}"
        out.mkdir()
        run_dir = _run(procedure, seed, out)
        _, _, an, station = analyse_run(run_dir, cache=False)
        assert station is not None and station.imu_resolution == pytest.approx(r)
        res = an.resolution["x"]
        assert res.lower_g is not None and res.upper_g is not None, (seed, res.statement)
        assert res.lower_g < r <= res.upper_g, (seed, res.statement)
        assert res.brackets_true is True
        assert res.monotone
        tight += (res.lower_g == pytest.approx(0.9 * r) and res.upper_g == pytest.approx(1.1 * r))
    # 3σ ≈ r/40 against a margin of r/20: the 0.9 r and 1.1 r steps decide nearly always
    assert tight >= 18


def test_the_report_says_so_in_words(tmp_path):
    run_dir = _run(DATA / "procedures" / "staircase-10ug.yaml", 4, tmp_path)
    result = write_all(run_dir, operator="A. Tester", plots=False)
    assert result["summary"][0] == "x: 9 µg < resolution ≤ 11 µg"  # the result first, in one line
    words = result["resolution"]["x"]["statement"]  # the full sentence: in the per-axis table, said once
    assert "The x axis resolution lies between 9 µg and 11 µg" in words
    assert "configured with a resolution of 10 µg; the bracket contains it" in words
    assert result["resolution_g"] == {"x": pytest.approx(11e-6)}
    md = (run_dir / "report.md").read_text()
    assert "The x axis resolution lies between 9 µg and 11 µg" in md
