"""A procedure's `spec:` (docs/dsl.md, "Specification"): the resolution it must meet, for every measured
axis or per axis, read with the parser's units and located like every other error."""

from __future__ import annotations

import pytest

from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import DiagnosticError

HEAD = "tiltlab: 1\nprocedure: t\n"
STEPS = "steps:\n  - start imu\n"


def parse(spec_lines: str):
    return dsl.parse_procedure(HEAD + spec_lines + STEPS, "t.yaml")


def test_one_limit_for_every_measured_axis():
    p = parse("spec: {resolution: 12.5 ug}\n")
    assert p.spec_resolution_g == (("*", pytest.approx(12.5e-6)),)


def test_a_limit_per_axis():
    p = parse("spec:\n  resolution: {x: 10 ug, y: 0.02 mg}\n")
    assert dict(p.spec_resolution_g) == {"x": pytest.approx(10e-6), "y": pytest.approx(20e-6)}


def test_no_spec_is_no_limit():
    assert parse("").spec_resolution_g == ()


@pytest.mark.parametrize("spec, line, col, words", [
    ("spec: 12.5 ug\n", 3, 7, "spec: expected a mapping such as {resolution: 12.5 ug}"),
    ("spec: {resolutoin: 12.5 ug}\n", 3, 8, "spec: unknown key 'resolutoin'"),
    ("spec: {resolution: 12.5 arcsec}\n", 3, 20, "spec.resolution: expected acceleration, got angle"),
    ("spec: {resolution: 12.5}\n", 3, 20, "spec.resolution: missing unit"),
    ("spec: {resolution: -1 ug}\n", 3, 20, "spec.resolution must be positive"),
    ("spec: {resolution: {w: 1 ug}}\n", 3, 21, "spec.resolution: unknown axis 'w'"),
    ("spec: {resolution: {x: 1 ugg}}\n", 3, 26, "unknown unit"),
    ("spec: {resolution: {}}\n", 3, 20, "spec.resolution: no axis given"),
])
def test_a_bad_spec_is_e124_at_its_place(spec, line, col, words):
    with pytest.raises(DiagnosticError) as e:
        parse(spec)
    (d,) = e.value.diagnostics
    assert (d.code, d.line, d.column) == ("E124", line, col), d
    assert words in d.message, d.message


def test_the_check_warns_of_a_spec_axis_no_measure_judges():
    """W464: a limit on z where the measures judge y only (or a spec with no measure at all) can only
    be UNDECIDED; the check says so at the `spec:` line."""
    from tiltlab.engine.core.check import checker
    from tiltlab.engine.model.station import load_station

    paper = load_station("procedures/stations/paper.yaml")
    measure = "  - move middle to 45 deg\n  - measure: step middle by 20 arcsec\n    axes: [y]\n"
    text = HEAD + "spec:\n  resolution: {y: 100 ug, z: 10 ug}\nparams: {bound: 100 ug, dwell: 2 s}\n" + STEPS + measure
    (w,) = [d for d in checker.check(dsl.parse_procedure(text, "t.yaml"), paper).diagnostics if d.code == "W464"]
    assert (w.line, w.column) == (3, 1) and "z" in w.message and "UNDECIDED" in w.message
    ok = HEAD + "spec: {resolution: 100 ug}\nparams: {bound: 100 ug, dwell: 2 s}\n" + STEPS + measure
    assert not [d for d in checker.check(dsl.parse_procedure(ok, "t.yaml"), paper).diagnostics if d.code == "W464"]
    none = HEAD + "spec: {resolution: 100 ug}\n" + STEPS
    (w,) = [d for d in checker.check(dsl.parse_procedure(none, "t.yaml"), paper).diagnostics if d.code == "W464"]
    assert "no measure" in w.message
