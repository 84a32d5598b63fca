"""One unit per column of the Repeats table (report.md and report.html): the unit in the header, plain
numbers in the cells. It showed −6.45 ng beside values in µg, each cell in its own unit."""

from __future__ import annotations

import re
from html import unescape

import pytest

from tiltlab.reports.render.columns import column_unit
from tiltlab.reports.render.write import write_all
from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run


def test_the_unit_of_a_column_is_the_one_of_its_largest_value():
    assert column_unit([7e-9, -20e-6, None]).unit == "µg"
    assert column_unit([7e-9, 1.6e-9]).unit == "ng"
    assert column_unit([2e-3, 1e-6]).unit == "mg"
    u = column_unit([7.439e-9, -2.5e-7])
    assert [u.cell(v) for v in (7.439e-9, -2.5e-7, None)] == ["+0.007439", "-0.250000", "—"]
    assert column_unit([9.52e-9, 0.1766e-9]).decimals == 4  # four figures of the smallest


def _run(tmp_path):
    ms = [SynthMeasurement(expected_g={"x": 7e-9, "y": 0.0, "z": 0.0}, step=2, repeat=r) for r in (1, 2)]
    ms += [SynthMeasurement(expected_g={"x": 20e-6, "y": 0.0, "z": 0.0}, step=4, repeat=r) for r in (1, 2)]
    run = make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2))
    return run, write_all(run, plots=False)


def test_the_repeats_table_has_one_unit_per_column(tmp_path):
    run, result = _run(tmp_path)
    md = (run / "report.md").read_text(encoding="utf-8")
    section = md.split("## Repeats", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ")]
    head = [c.strip() for c in rows[0].strip("|").split("|")]
    assert head[3:6] == ["expected (µg)", "mean difference (µg)", "spread (1σ) (µg)"]
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows[1:]]
    for row in cells:
        assert not any(re.search(r"[nµm]g\b", c) for c in row[3:6]), row
    groups = {g["step"]: g["per_axis"]["x"] for g in result["groups"]}
    by_step = {int(r[0]): r for r in cells}
    for step, ga in groups.items():
        assert float(by_step[step][3]) == pytest.approx(ga["expected_g"] * 1e6, abs=1e-4)
        assert float(by_step[step][4]) == pytest.approx(ga["mean_difference_g"] * 1e6, abs=1e-4)
    html = unescape((run / "report.html").read_text(encoding="utf-8"))
    table = html.split('<table id="repeats">', 1)[1].split("</table>", 1)[0]
    heads = [re.sub(r"<[^>]+>", "", h) for h in re.findall(r"<th[^>]*>(.*?)</th>", table)]
    assert heads[3:6] == head[3:6]
    tds = [re.sub(r"<[^>]+>", "", t) for t in re.findall(r"<td[^>]*>(.*?)</td>", table)]
    assert not any(re.search(r"[nµm]g\b", t) for t in tds)
