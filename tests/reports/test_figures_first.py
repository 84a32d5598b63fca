"""A calibration run and a noise run open with their own figures (issue: they opened with "0
measurement(s) analysed … no resolution is given"): the summary of result.json and both reports, and
the terminal, give the fitted parameters with their σ (bias, scale factor, misalignment, K2) and the
noise terms (N, B, K) first."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest

from runtime_helpers import TILTLAB

from tiltlab.reports.render.write import write_all

REPO = Path(__file__).resolve().parents[2]
NO_RESOLUTION = "no resolution is given"


def _procedure(tmp_path: Path, name: str, replace: tuple[str, str] | None = None) -> Path:
    text = (REPO / "procedures" / name).read_text(encoding="utf-8")
    text = text.replace("station: stations/paper.yaml", f"station: {REPO / 'procedures/stations/paper.yaml'}")
    if replace:
        assert replace[0] in text
        text = text.replace(*replace)
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _run(tmp_path: Path, proc: Path):
    env = {k: v for k, v in os.environ.items() if k not in ("TILTLAB_DB", "COLUMNS")}
    env.update(TILTLAB_REPORT_PLOTS="0")
    r = subprocess.run(TILTLAB + ["run", str(proc), "--out", "runs"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    # runs/ holds the run history (tiltlab.sqlite) beside the run folder, in no set order
    run_dir = next(p for p in (tmp_path / "runs").iterdir() if p.is_dir())
    return r.stdout, run_dir, write_all(run_dir, plots=False)


def _md_summary(run_dir: Path) -> list[str]:
    md = (run_dir / "report.md").read_text(encoding="utf-8")
    return [ln[2:] for ln in md.split("## Summary\n\n", 1)[1].split("\n\n", 1)[0].splitlines()]


def test_a_calibration_run_opens_with_its_parameters_and_their_sigma(tmp_path):
    stdout, run_dir, result = _run(tmp_path, _procedure(tmp_path, "calibration-tumble.yaml"))
    c = result["calibration"]
    first = result["summary"][:4]
    assert [ln.split(":")[0] for ln in first] == ["Calibration bias K0 (µg)", "Calibration scale factor s (ppm)",
                                                   "Calibration misalignment M (arcsec)", "Calibration second order K2 (µg/g²)"]
    # the figures are result.json's, with their σ
    x = re.search(r"x ([+-]\d+\.\d+) ± (\d+\.\d+)", first[0])
    assert float(x.group(1)) == pytest.approx(c["bias_g"]["x"] * 1e6, abs=1e-4)
    assert float(x.group(2)) == pytest.approx(c["sigma"]["bias_g"]["x"] * 1e6, abs=1e-4)
    assert "xy " in first[2] and "zy " in first[2]
    assert result["summary"][4].startswith("Calibration (tumble 24, 24 positions): fitted")
    assert not any(NO_RESOLUTION in ln or "0 measurement(s)" in ln for ln in result["summary"])
    assert _md_summary(run_dir)[:5] == [ln.replace("&", "&amp;") for ln in result["summary"][:5]]
    # the terminal prints the same lines under the box
    lines = stdout.splitlines()
    at = lines.index("calibration:")
    assert lines[at + 1:at + 6] == result["summary"][:5]


def test_a_noise_run_opens_with_its_noise_terms(tmp_path):
    proc = _procedure(tmp_path, "noise-allan.yaml", ("hold: 8 h", "hold: 10 min"))
    stdout, run_dir, result = _run(tmp_path, proc)
    first = result["summary"][:3]
    assert [ln.split(" (")[0] for ln in first] == [f"Noise of the {a} axis" for a in "xyz"]
    n = result["noise"]["y"]
    assert f"white noise {n['white_density_g_rtHz'] * 1e6:.3g} µg/√Hz" in first[1]
    assert f"random walk {n['random_walk_g_rts'] * 1e6:.3g} µg/√s" in first[1]
    assert not any(NO_RESOLUTION in ln or "0 measurement(s)" in ln for ln in result["summary"])
    assert _md_summary(run_dir)[:3] == first
    lines = stdout.splitlines()
    at = lines.index("noise per axis:")
    assert lines[at + 1:at + 4] == first
