"""The live page on a station with several units: a column per unit, its readings, samples and each
measurement's verdict on that unit's own samples and increments."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tiltlab.engine.app import session
from tiltlab.engine.app.console_server import LivePage

sys.path.insert(0, str(Path(__file__).parents[1] / "reports"))
from test_units_truth import procedure  # (the two-unit staircase: left 10 ug, right 5 ug)


def test_the_page_has_a_column_per_unit_with_its_own_verdicts(tmp_path, monkeypatch):
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    path = procedure(tmp_path)
    proc, station = session.load(str(path))
    page = LivePage(proc, station, None)
    result = session.start(str(path), out=tmp_path / "runs", observer=page, seed=0, proc=proc, station=station,
                           reports=False)
    page.close()  # the verdicts' worker done
    assert result.status == "completed"
    _, data = page.snapshot()
    assert data["static"]["units"] == [{"name": "left", "unit": "SN-L1"}, {"name": "right", "unit": "SN-R2"}]
    units = {u["name"]: u for u in data["live"]["units"]}
    assert units["left"]["samples"] == pytest.approx(2 * units["right"]["samples"], rel=0.01)
    assert units["right"]["samples"] > 1000 and not units["right"]["lost"]
    # right is mounted 180 deg about z: its y reads the opposite of left's
    assert units["right"]["y"] == pytest.approx(-units["left"]["y"], abs=1e-4)
    ms = data["live"]["measurements"]
    assert len(ms) == 4
    # the 8 ug rung: left (10 ug) does not resolve it, right (5 ug) does, each on its own samples
    eight = ms[1]
    assert eight["units"]["left"]["expected_g"]["y"] == pytest.approx(8e-6, rel=1e-3)
    assert eight["units"]["right"]["expected_g"]["y"] == pytest.approx(-8e-6, rel=1e-3)
    assert eight["units"]["left"]["verdict"]["y"]["verdict"] == "unresolved"
    assert eight["units"]["right"]["verdict"]["y"]["verdict"] == "resolved"


def test_a_single_unit_page_has_no_unit_columns(tmp_path):
    proc, station = session.load(str(Path(__file__).parents[2] / "procedures" / "resolution-staircase.yaml"))
    page = LivePage(proc, station, None)
    _, data = page.snapshot()
    assert "units" not in data["static"] and "units" not in data["live"]
    page.close()


@pytest.mark.slow  # seconds of real time and a browser: .ci/run runs it after the suite
def test_the_page_in_a_browser_shows_a_column_per_unit(tmp_path):
    import asyncio
    from cdp import Browser, chromium_or_skip
    from runtime_helpers import serve_run

    exe = chromium_or_skip()
    path = procedure(tmp_path)
    text = path.read_text().replace("  - stop imu\n", "  - wait 200 s\n  - stop imu\n")  # time to look
    path.write_text(text)
    p, view, _control = serve_run(path, tmp_path, pace=200)

    async def look():
        async with Browser(exe, str(tmp_path / "profile"), view) as page:
            await page.wait_js("!document.getElementById('units').hidden", 60, "the units table")
            heads = await page.js("[...document.querySelectorAll('#units-head th')].map(e => e.textContent)")
            assert heads == ["unit", "left (SN-L1)", "right (SN-R2)"]
            await page.wait_js("document.querySelectorAll('#measurements tbody tr').length >= 2 && "
                               "!document.querySelector('#measurements tbody tr:nth-child(2)').textContent"
                               ".includes('deciding')", 120, "the 8 ug rung decided for both")
            row = await page.js("[...document.querySelectorAll('#measurements tbody tr:nth-child(2) td')]"
                                ".map(e => e.textContent)")
            return row

    try:
        row = asyncio.run(look())
    finally:
        p.terminate()
        p.wait(30)
    assert row[4].startswith("unresolved") and row[5].startswith("resolved")  # left 10 ug, right 5 ug
