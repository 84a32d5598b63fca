"""W466: the station declares an output step (`imu.lsb`) large against its noise, so a window mean is
off by a fraction of the LSB that depends on the pose and no plain repeat can decide a step; the
checker proposes starting points spread over one LSB (`spread:`) and prices it in station time
(engine/core/check/quantised_check.py)."""

import re
from pathlib import Path

import pytest

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model.station import load_station

DATA = Path(__file__).parents[1] / "data"
STATION = DATA / "stations" / "quantised.yaml"


def check(name: str, station=STATION, edit=None):
    text = (DATA / "procedures" / f"{name}.yaml").read_text(encoding="utf-8")
    if edit:
        text = edit(text)
    return checker.check(dsl.parse_procedure(text, f"{name}.yaml"), load_station(str(station)))


def w464(result):
    return [d for d in result.diagnostics if d.code == "W466"]


def test_a_declared_lsb_above_the_noise_is_warned_with_the_spread_that_works_and_its_cost():
    r = check("truth-quantised")
    [d] = w464(r)
    assert "5 µg" in d.message and "LSB" in d.message and d.line == 16
    assert "`spread: 5 urad`" in d.hint and "`approach: true`" in d.hint
    # the cost named is what the fixed file's own check says it adds
    fixed = check("truth-quantised-spread")
    assert not w464(fixed)
    value, unit, sense = re.search(r"about ([0-9.]+) (s|min|h) (more|less) station time", d.hint).groups()
    # (less where the plain measure took the back design, which the spread's before-after leaves out)
    named = float(value) * {"s": 1, "min": 60, "h": 3600}[unit] * (1 if sense == "more" else -1)
    assert named == pytest.approx(fixed.duration_s - r.duration_s, rel=0.1, abs=30), (named, fixed.duration_s - r.duration_s)


def test_no_warning_where_the_lsb_is_undeclared_or_the_noise_dithers_it(tmp_path):
    text = STATION.read_text(encoding="utf-8")
    assert w464(check("truth-quantised"))  # the same file warned on the station as it is
    undeclared = tmp_path / "undeclared.yaml"
    undeclared.write_text(re.sub(r"(?m)^  lsb: .*\n", "", text), encoding="utf-8")
    assert not w464(check("truth-quantised", undeclared))
    dithered = tmp_path / "dithered.yaml"  # 10 ug per sample against a 5 ug LSB: dithered
    dithered.write_text(text.replace("density: 0.1 ug/sqrt(Hz)", "density: 1 ug/sqrt(Hz)"), encoding="utf-8")
    assert not w464(check("truth-quantised", dithered))


def test_a_spread_short_of_one_lsb_is_still_warned():
    r = check("truth-quantised-spread", edit=lambda t: t.replace("spread: 5 urad", "spread: 2 urad"))
    [d] = w464(r)
    assert "`spread: 5 urad`" in d.hint


def test_a_plain_single_measure_is_priced_with_its_repeats_and_approach(tmp_path):
    # one repeat, no approach: the fix adds four repeats and the approaches; the price is the fixed file's
    plain = lambda t: t.replace("        repeat: 5\n        approach: true\n", "")  # noqa: E731
    r = check("truth-quantised", edit=plain)
    [d] = w464(r)
    assert "`repeat: 5`" in d.hint
    fixed = check("truth-quantised-spread")
    value, unit, sense = re.search(r"about ([0-9.]+) (s|min|h) (more|less) station time", d.hint).groups()
    # (less where the plain measure took the back design, which the spread's before-after leaves out)
    named = float(value) * {"s": 1, "min": 60, "h": 3600}[unit] * (1 if sense == "more" else -1)
    assert named == pytest.approx(fixed.duration_s - r.duration_s, rel=0.1), (named, fixed.duration_s - r.duration_s)

