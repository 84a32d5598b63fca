"""The Allan analysis of a noise hold covers the gyro axes where the station has a gyro triad
(reports/analysis/allan.py, docs/results.md "Noise"): angle random walk, bias instability and rate
random walk per gyro axis in result.json's `gyro_noise.<axis>`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
KEYS = {"tau_s", "adev_dph", "adev_lo_dph", "adev_hi_dph", "angle_random_walk_deg_rth",
        "angle_random_walk_deg_rth_lo", "angle_random_walk_deg_rth_hi", "bias_instability_dph",
        "bias_instability_dph_lo", "bias_instability_dph_hi", "rate_random_walk_dph_rth",
        "rate_random_walk_dph_rth_lo", "rate_random_walk_dph_rth_hi", "n_samples", "rate_hz", "window"}


def _run(tmp_path: Path, station: str) -> dict:
    from tiltlab.engine.app import session
    from tiltlab.reports.render.write import write_all

    text = (ROOT / "procedures" / "noise-allan.yaml").read_text(encoding="utf-8")
    text = text.replace("station: stations/paper.yaml", f"station: {ROOT / 'procedures' / 'stations' / station}")
    text = text.replace("hold: 8 h", "hold: 10 min")
    proc = tmp_path / "noise.yaml"
    proc.write_text(text, encoding="utf-8")
    out = tmp_path / "runs"
    session.start(str(proc), out=str(out), seed=3, reports=False)
    (run_dir,) = list(out.iterdir())
    write_all(run_dir, plots=False)
    return json.loads((run_dir / "result.json").read_text())


def test_a_noise_hold_on_a_station_with_a_gyro_gives_the_gyro_axes_noise(tmp_path):
    r = _run(tmp_path, "rate-table.yaml")
    g = r["gyro_noise"]
    assert set(g) == {"x", "y", "z"}
    for a, n in g.items():
        assert KEYS <= set(n), a
        # the simulator's white gyro noise of 0.01 deg/sqrt(h): a T-second mean has σ = N/√T
        assert n["angle_random_walk_deg_rth"] == pytest.approx(0.01, rel=0.05), a
        assert n["angle_random_walk_deg_rth_lo"] < 0.01 * 1.02 and n["angle_random_walk_deg_rth_hi"] > 0.01 * 0.98
        tau0 = n["tau_s"][0]
        # ADEV of white rate noise N at τ: N/√τ (N in deg/√s, ADEV in deg/s), here in deg/h
        assert n["adev_dph"][0] == pytest.approx(0.01 / 60.0 / math.sqrt(tau0) * 3600.0, rel=0.05), a
        assert n["rate_hz"] == 200.0
    assert "noise" in r and set(r["noise"]) == {"x", "y", "z"}  # the accelerometers' as before
    words = " ".join(r["summary"])
    assert "Gyro noise of the z axis (Allan deviation over" in words
    assert f"angle random walk {g['z']['angle_random_walk_deg_rth']:.3g} deg/√h" in words


def test_a_station_without_a_gyro_has_no_gyro_noise(tmp_path):
    r = _run(tmp_path, "paper.yaml")
    assert r["gyro_noise"] == {}
