"""One definition of the difference, one label for it, everywhere (docs/results.md): after − before,
or after − (w₁·before + w₂·back) in the before-after-back design. The terminal, report.md, report.html
and the paper's layout print the same number under the same words, and the back window is shown."""

from __future__ import annotations

import os
import re
import subprocess
from html import unescape
from pathlib import Path

import pytest

from runtime_helpers import TILTLAB, write_procedure

from tiltlab.reports.render.criterion_text import FORMULAS
from tiltlab.reports.render.write import write_all

BACK = "difference (after − (w₁·before + w₂·back))"
PAPER_BACK = "difference ((w₁·before + w₂·back) − after)"
STEPS = ("  - start imu\n  - move middle to 45 deg\n"
         "  - measure: step middle by $step\n    axes: [y]\n    dwell: 2 s\n    repeat: 2\n"
         "    design: before-after-back\n  - home\n")
PARAMS = "{step: 20 arcsec, dwell: 2 s, settle: 1 s, bound: 100 ug}"


def _run(tmp_path: Path):
    proc = write_procedure(tmp_path, STEPS, name="p", params=PARAMS)
    env = {k: v for k, v in os.environ.items() if k not in ("TILTLAB_DB", "COLUMNS")}
    env.update(TILTLAB_REPORT_PLOTS="0")
    r = subprocess.run(TILTLAB + ["run", str(proc), "--out", "runs"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=180, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    run_dir = next((tmp_path / "runs").glob("*-p"))
    return r.stdout, run_dir, write_all(run_dir, operator="A. Tester", plots=False)


def _row_cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|│").split("|" if "|" in line else "│")]


def test_the_back_designs_difference_is_labelled_and_printed_alike_everywhere(tmp_path):
    stdout, run_dir, result = _run(tmp_path)
    m1 = result["measurements"][0]
    d = m1["difference_g"]["y"]
    w = m1["weights"]
    assert m1["design"] == "before-after-back" and len(w) == 3
    reference = -(w[0] * m1["before_g"]["y"] + w[2] * m1["back_g"]["y"])
    assert d == pytest.approx(m1["after_g"]["y"] - reference, abs=1e-12)

    # the terminal: the label says what the number is
    assert BACK in stdout and "difference (after − before)" not in stdout

    md = (run_dir / "report.md").read_text(encoding="utf-8")
    section = md.split("## Measurements", 1)[1].split("\n## ", 1)[0]
    head = next(ln for ln in section.splitlines() if ln.startswith("| # |"))
    cols = _row_cells(head)
    assert "back (g)" in cols and f"{BACK} (g)" in cols
    row = next(ln for ln in section.splitlines() if ln.startswith("| 1 |"))
    cells = dict(zip(cols, _row_cells(row)))
    assert float(cells["back (g)"]) == pytest.approx(m1["back_g"]["y"], abs=1e-9)
    assert float(cells[f"{BACK} (g)"]) == pytest.approx(d, rel=1e-4)

    # the paper's layout: the same difference with the paper's sign, not plain before − after
    paper = md.split("## In the paper's layout", 1)[1].split("\n## ", 1)[0]
    head = next(ln for ln in paper.splitlines() if ln.startswith("| serial |"))
    assert f"g_y {PAPER_BACK}" in _row_cells(head)
    row = dict(zip(_row_cells(head), _row_cells(next(ln for ln in paper.splitlines() if ln.startswith("| 1 |")))))
    assert float(row[f"g_y {PAPER_BACK}"]) == pytest.approx(-d, abs=1e-9)

    # the criterion's definition is the summary's: weighted, not (before + back)/2
    assert "(before + back)/2" not in md and "(before + back)/2" not in " ".join(f[2] for f in FORMULAS)
    assert "after − (w₁·before + w₂·back)" in " ".join(f[2] for f in FORMULAS)

    html = unescape((run_dir / "report.html").read_text(encoding="utf-8"))
    table = html.split('<table id="measurements">', 1)[1].split("</table>", 1)[0]
    heads = [re.sub(r"<[^>]+>", "", h) for h in re.findall(r"<th[^>]*>(.*?)</th>", table)]
    assert "back (g)" in heads and f"{BACK} (g)" in heads
    assert f"g_y {PAPER_BACK}" in html
