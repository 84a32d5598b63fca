"""Poses by target (docs/dsl.md, "Poses by target"): a parameter that is the angle at which a move gives
a chosen increment, solved on the station's chain as `tiltlab region --target` does, instead of radians
copied from its output; the dry run prints the solved angle."""

from __future__ import annotations

import math

import pytest

from tiltlab.engine.cli.check import render_text
from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import region
from tiltlab.engine.model.station import load_station

PAPER = load_station("procedures/stations/paper.yaml")
XY5 = "{solve: middle, move: {inner: $step, middle: $step}, axis: y, target: 5 ug, near: 91 deg}"


def procedure(target: str = XY5, measure: str = "step inner by $step, middle by $step", axes: str = "[x, y]"):
    return dsl.parse_procedure(
        "tiltlab: 1\nprocedure: t\n"
        f"params:\n  step: 60 arcsec\n  bound: 24 ug\n  pose: {target}\n"
        "steps:\n  - start imu\n  - move outer to 0 deg, inner to 0 deg\n  - move middle to $pose\n"
        f"  - measure: {measure}\n    axes: {axes}\n", "t.yaml")


def test_the_target_is_a_parameter_read_with_its_units():
    p = procedure().param("pose").value
    assert isinstance(p, ir.PoseTarget)
    assert (p.frame, p.axis, p.move, p.target_g) == ("middle", "y", (("inner", "$step"), ("middle", "$step")),
                                                    pytest.approx(5e-6))
    assert p.near_rad == pytest.approx(math.radians(91))


def test_the_check_solves_it_on_the_stations_chain_as_region_target_does():
    result = checker.check(procedure(), PAPER)
    assert result.ok, [d.message for d in result.diagnostics]
    (m,) = result.measurements
    step = math.radians(60 / 3600)
    roots = region.target_angles(PAPER.geometry, [0, 0, 0], [0, step, step], "y", 5e-6, "middle")
    middle = min(roots, key=lambda r: abs(r - math.radians(91)))
    assert math.radians(m.planned.pose_deg["middle"]) == pytest.approx(middle, abs=1e-12)
    assert middle == pytest.approx(1.587840463127, abs=1e-11)  # the shipped procedure's former radians
    assert m.planned.expected_g["y"] == pytest.approx(5e-6, rel=1e-9)
    (solved,) = [p.to_json() for p in result.pose_targets]
    assert solved["name"] == "pose" and solved["angle_rad"] == pytest.approx(middle, abs=1e-12)
    assert "pose $pose: middle 90.976557° (1.587840463127 rad) gives y +5 µg with inner +60″, middle +60″" \
        in render_text(result)
    assert result.to_json()["pose_targets"][0]["angle_deg"] == pytest.approx(math.degrees(middle))


def test_the_nearest_root_is_taken():
    low = procedure(XY5.replace("near: 91 deg", "near: -91 deg"))
    (m,) = checker.check(low, PAPER).measurements
    assert m.planned.pose_deg["middle"] < -80


@pytest.mark.parametrize("target, col, words", [
    ("{solve: midle, move: {middle: 2 arcsec}, axis: y, target: 5 ug}", 17, "unknown frame 'midle'"),
    ("{solve: middle, move: {middle: 2 arcsec}, axis: w, target: 5 ug}", 57, "unknown axis 'w'"),
    ("{solve: middle, move: {middle: 2 arcsec}, axis: y}", 9, "missing 'target:'"),
    ("{solve: middle, move: {middle: 2 arcsec}, axis: y, target: 5 deg}", 68, "expected acceleration"),
    ("{solve: middle, move: {middle: 2 ug}, axis: y, target: 5 ug}", 40, "expected angle"),
    ("{solve: middle, move: {middle: 2 arcsec}, axis: y, target: 5 ug, nera: 1 deg}", 74, "unknown key 'nera'"),
])
def test_a_bad_target_is_e125_at_its_place(target, col, words):
    with pytest.raises(DiagnosticError) as e:
        procedure(target, "step middle by 2 arcsec", "[y]")
    (d,) = e.value.diagnostics
    assert (d.code, d.line, d.column) == ("E125", 6, col), d
    assert words in d.message, d.message


def test_a_target_no_angle_reaches_is_e126_at_the_parameter():
    with pytest.raises(DiagnosticError) as e:
        checker.check(procedure(XY5.replace("5 ug", "1 mg")), PAPER)
    (d,) = e.value.diagnostics
    assert (d.code, d.line) == ("E126", 6) and "no middle angle gives y +1 mg" in d.message
