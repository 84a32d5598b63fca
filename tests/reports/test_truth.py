"""Truth on simulated sensors (issue 10, item 6), short: on 10 ug triads with a strong drift (a
Gauss–Markov drift of 2 ug over 600 s, or a random walk of 0.12 ug/√s) and white noise of 2 ug/√Hz,
a staircase at 0.5, 0.8, 1.25 and 2 r with `approach` and the before-after-back design calls no step of
0.8 r or less resolved, brackets r, and its σ covers the drift: (observed − true)/σ, the truth from the
noise-free twin run (testing/truth.py), has an RMS of at most 1.5. bench/bench_truth.py prints the
same figures over 20 seeds."""

from __future__ import annotations

from pathlib import Path

import pytest

from tiltlab.testing.truth import truth_figures

DATA = Path(__file__).parents[1] / "data"


@pytest.mark.parametrize("station, seeds", [("drift-gm", range(3)), ("drift-rw", range(100, 102))])
def test_drifting_station_no_false_resolved_bracket_and_calibrated_sigma(tmp_path, station, seeds):
    f = truth_figures(DATA / "procedures" / "truth-staircase.yaml", DATA / "stations" / f"{station}.yaml",
                      seeds, tmp_path)
    assert f.r_g == pytest.approx(10e-6)
    assert f.resolved_small == 0, [s.resolved_small for s in f.seeds]
    assert f.bracketed == len(f.seeds), [s.statement for s in f.seeds]
    assert len([z for s in f.seeds for z in s.z]) == 8 * len(f.seeds)
    assert f.rms_z <= 1.5, f.rms_z
