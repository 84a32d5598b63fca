"""`rotate FRAME at RATE [for DURATION]` and `stop FRAME`: parsed into IR, bad input at file:line:col."""

import math

import pytest

from tiltlab.engine.lang import ir
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.statement_parser import parse_statement


def test_rotate_with_a_duration():
    s = parse_statement("rotate inner at 10 deg/s for 5 s")
    assert isinstance(s, ir.Rotate) and s.frame == "inner"
    assert s.rate.value == pytest.approx(math.radians(10)) and s.duration.value == 5.0
    assert s.frame_loc.column == 8


def test_rotate_without_a_duration_and_a_negative_rate():
    s = parse_statement("rotate outer at -2.5 deg/s")
    assert isinstance(s, ir.Rotate) and s.duration is None
    assert isinstance(s.rate, ir.Unary) and s.rate.op == "-"


def test_for_is_not_read_as_a_unit_after_a_number():
    # `10 for` would otherwise lex as the quantity "10 for" with an unknown unit
    with pytest.raises(DiagnosticError) as e:
        parse_statement("rotate inner at 10 for 5 s")
    d = e.value.diagnostics[0]
    assert (d.code, d.column) == ("E110", 17) and "angular rate" in d.message


def test_parameters_for_rate_and_duration():
    s = parse_statement("rotate middle at $rate for $t")
    assert (s.rate.name, s.duration.name) == ("rate", "t")


def test_stop_frame_and_stop_imu_are_different_statements():
    assert isinstance(parse_statement("stop inner"), ir.StopFrame)
    assert isinstance(parse_statement("stop imu"), ir.StopImu)


@pytest.mark.parametrize("text,code,column,word", [
    ("rotate innr at 1 deg/s", "E106", 8, "did you mean 'inner'"),
    ("stop midle", "E106", 6, "did you mean 'middle'"),
    ("rotate inner at 5 deg", "E111", 17, "angular rate"),
    ("rotate inner at 5 deg/s for 3", "E110", 29, "time"),
    ("rotate inner at 5 deg/s for 3 deg", "E111", 29, "time"),
    ("rotate inner to 5 deg", "E101", 14, "'at'"),
])
def test_bad_rate_statements(text, code, column, word):
    with pytest.raises(DiagnosticError) as e:
        parse_statement(text)
    d = e.value.diagnostics[0]
    assert (d.code, d.column) == (code, column), d
    assert word in d.message + (d.hint or "")


def test_positions_are_in_the_file():
    text = "tiltlab: 1\nprocedure: t\nsteps:\n  - rotate outr at 5 deg/s\n"
    with pytest.raises(DiagnosticError) as e:
        dsl.parse_procedure(text, "p.yaml")
    d = e.value.diagnostics[0]
    assert (d.file, d.line, d.column, d.code) == ("p.yaml", 4, 12, "E106")
