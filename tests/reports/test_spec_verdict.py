"""The specification's verdict (docs/results.md, `spec`): pass when the resolution's upper end is within
the limit, fail when its lower end is at or above it, else undecided; said in result.json, first in
both reports' summary and first in the terminal's."""

from __future__ import annotations

import json
import re
import shutil
from html import unescape
from pathlib import Path

import pytest

from tiltlab.reports.analysis.spec_verdict import spec_line, spec_records, verdict
from tiltlab.reports.render.write import write_all

DATA = Path(__file__).parents[1] / "data"


@pytest.mark.parametrize("lower, upper, limit, expected", [
    (9e-6, 11e-6, 12.5e-6, "pass"), (9e-6, 11e-6, 11e-6, "pass"),   # resolution ≤ 11 µg ≤ the limit
    (9e-6, 11e-6, 9e-6, "fail"), (9e-6, 11e-6, 8e-6, "fail"),       # resolution > 9 µg ≥ the limit
    (9e-6, 11e-6, 10e-6, "undecided"),                               # the limit inside the bracket
    (None, 11e-6, 10e-6, "undecided"), (None, None, 10e-6, "undecided"), (9e-6, None, 12e-6, "undecided"),
    (None, 11e-6, 20e-6, "pass"), (9e-6, None, 5e-6, "fail"),
])
def test_the_rule(lower, upper, limit, expected):
    assert verdict(limit, lower, upper) == expected


def test_records_and_line_per_axis():
    res = {"x": {"lower_g": 9e-6, "upper_g": 11e-6}, "y": {"lower_g": 2e-5, "upper_g": None}}
    spec = spec_records({"x": 12.5e-6, "y": 12.5e-6, "z": 1e-6}, res)
    assert spec == {"x": {"limit_g": 12.5e-6, "verdict": "pass"}, "y": {"limit_g": 12.5e-6, "verdict": "fail"},
                    "z": {"limit_g": 1e-6, "verdict": "undecided"}}
    assert spec_line(spec, res) == ("spec: x PASS (resolution ≤ 11 µg, limit 12.5 µg); "
                                    "y FAIL (resolution > 20 µg, limit 12.5 µg); "
                                    "z UNDECIDED (not measured, limit 1 µg)")
    assert spec_line({}, res) is None


def _staircase_with_spec(tmp_path: Path, spec: str) -> Path:
    src = (DATA / "procedures" / "staircase-10ug.yaml").read_text(encoding="utf-8")
    (tmp_path / "procedures").mkdir()
    shutil.copytree(DATA / "stations", tmp_path / "stations")
    text = src.replace("params: {", f"spec: {spec}\nparams: {{", 1)
    assert "spec:" in text
    path = tmp_path / "procedures" / "staircase.yaml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("spec, word, verdict_", [("{resolution: 12.5 ug}", "PASS", "pass"),
                                                  ("{resolution: {x: 10 ug}}", "UNDECIDED", "undecided"),
                                                  ("{resolution: 8 ug}", "FAIL", "fail")])
def test_a_run_with_a_spec_says_its_verdict_first_everywhere(tmp_path, spec, word, verdict_):
    """Seed 4 brackets x in (9 µg, 11 µg] (tests/reports/test_resolution.py)."""
    from tiltlab.engine.app import session

    out = tmp_path / "runs"
    out.mkdir()
    res = session.start(str(_staircase_with_spec(tmp_path, spec)), out=str(out), seed=4, reports=False)
    result = write_all(Path(res.run_dir), operator="A. Tester", plots=False)
    assert result["spec"]["x"]["verdict"] == verdict_
    assert json.loads((Path(res.run_dir) / "result.json").read_text())["spec"] == result["spec"]
    first = result["summary"][0]
    assert first.startswith(f"spec: x {word} (") and first.endswith(")")
    md = (Path(res.run_dir) / "report.md").read_text(encoding="utf-8")
    assert unescape(md.split("## Summary\n\n", 1)[1].splitlines()[0]) == f"- {first}"
    html = (Path(res.run_dir) / "report.html").read_text(encoding="utf-8")
    summary = html.split('<div id="summary">', 1)[1]
    assert unescape(re.sub(r"<[^>]+>", "", re.search(r"<li[^>]*>(.*?)</li>", summary).group(1))) == first


def test_a_run_without_a_spec_has_an_empty_one(tmp_path):
    from tiltlab.engine.app import session

    res = session.start(str(DATA / "procedures" / "staircase-10ug.yaml"), out=str(tmp_path), seed=4, reports=False)
    result = write_all(Path(res.run_dir), operator="A. Tester", plots=False)
    assert result["spec"] == {} and not result["summary"][0].startswith("spec:")
