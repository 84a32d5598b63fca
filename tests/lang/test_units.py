"""Quantities with units: every number in a procedure or station file carries one."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.lang import units as u


@pytest.mark.parametrize("text,value,dim", [
    ("2 arcsec", 2 * math.pi / 180 / 3600, u.ANGLE),
    ("2arcsec", 2 * math.pi / 180 / 3600, u.ANGLE),
    ("90 deg", math.pi / 2, u.ANGLE),
    ("5 °", 5 * math.pi / 180, u.ANGLE),
    ("3 mrad", 3e-3, u.ANGLE),
    ("1 ug", 9.80665e-6, u.ACCELERATION),
    ("1 µg", 9.80665e-6, u.ACCELERATION),
    ("1e-6 g", 9.80665e-6, u.ACCELERATION),
    ("9.80665 m/s^2", 9.80665, u.ACCELERATION),
    ("9.80665 m/s²", 9.80665, u.ACCELERATION),
    ("10 deg/s", math.radians(10), u.ANGULAR_RATE),
    ("20 deg/s^2", math.radians(20), u.ANGULAR_ACCELERATION),
    ("2 ug/sqrt(Hz)", 2 * 9.80665e-6, u.ACCEL_DENSITY),
    ("2 ug/rtHz", 2 * 9.80665e-6, u.ACCEL_DENSITY),
    ("2 ug/√Hz", 2 * 9.80665e-6, u.ACCEL_DENSITY),
    ("2 ug/Hz^(1/2)", 2 * 9.80665e-6, u.ACCEL_DENSITY),
    ("60 s", 60.0, u.TIME),
    ("10 ms", 0.01, u.TIME),
    ("2 min", 120.0, u.TIME),
    ("200 Hz", 200.0, u.FREQUENCY),
    ("25 degC", 25.0, u.TEMPERATURE),
    ("1 ug/degC", 9.80665e-6, u.ACCEL_PER_TEMPERATURE),
    ("-3 deg", -math.pi / 60, u.ANGLE),
    (".5 s", 0.5, u.TIME),
])
def test_parse_quantity(text, value, dim):
    q = u.parse_quantity(text)
    assert q.value == pytest.approx(value, rel=1e-12)
    assert q.dim == dim


def test_g_is_standard_gravity_never_gram():
    assert u.parse_quantity("1 g").value == u.STANDARD_GRAVITY == 9.80665
    assert u.parse_quantity("1 g").dimension == "acceleration"
    assert u.in_g(u.parse_quantity("3 mg")) == pytest.approx(3e-3)


def test_bare_number_where_a_dimension_is_expected_says_so():
    with pytest.raises(u.UnitError, match="missing unit, expected angle"):
        u.parse_quantity("2", u.ANGLE, what="step")
    with pytest.raises(u.UnitError, match="missing unit"):
        u.parse_quantity(2.0, u.ANGLE)


def test_wrong_dimension_names_both():
    with pytest.raises(u.UnitError, match="expected angle, got time"):
        u.parse_quantity("2 s", u.ANGLE)


def test_unknown_unit_suggests_and_points_at_it():
    with pytest.raises(u.UnitError) as e:
        u.parse_quantity("2 arcsex", u.ANGLE)
    assert "unknown unit 'arcsex'" in str(e.value)
    assert e.value.hint == "did you mean 'arcsec'?"
    assert e.value.offset == 2  # the place of the unit in the text, for file:line:col


@pytest.mark.parametrize("text", ["1e999 deg", "inf deg", "nan s", "deg", "", "2 deg^", "2 deg^x", "2 (deg", True])
def test_unreadable_quantities_are_errors(text):
    with pytest.raises(u.UnitError):
        u.parse_quantity(text)


def test_to_converts_and_refuses_other_dimensions():
    q = u.parse_quantity("1 deg")
    assert q.to("arcsec") == pytest.approx(3600)
    with pytest.raises(u.UnitError):
        q.to("s")
    assert str(u.parse_quantity("2 arcsec")) == "2 arcsec"


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e6, 1e6, allow_nan=False), st.sampled_from(["deg", "arcsec", "rad", "ug", "mg", "s", "ms", "Hz"]))
def test_round_trip(x, unit):
    q = u.parse_quantity(f"{x!r} {unit}")
    assert q.to(unit) == pytest.approx(x, rel=1e-12, abs=1e-300)


def test_suggest_only_close_names():
    assert u.suggest("iner", ["outer", "middle", "inner"]) == "did you mean 'inner'?"
    assert u.suggest("zzz", ["outer", "middle", "inner"]) is None


def test_an_unknown_unit_knows_its_length_so_a_caret_can_underline_it():
    with pytest.raises(u.UnitError) as e:
        u.parse_quantity("2 arcsek/s", u.ANGULAR_RATE)
    assert (e.value.offset, e.value.length) == (2, len("arcsek"))


@pytest.mark.parametrize("unit, bad", [
    ("deg^-1/0", "-1/0"), ("Hz^(1/0)", "1/0"), ("s^0/0", "0/0"),  # a fraction of denominator 0
    ("deg^-99999999999999999999", "-99999999999999999999"),  # deg's factor to that power is no float
])
def test_an_exponent_that_is_no_number_is_a_unit_error_at_it(unit, bad):
    """`deg^-1/0` ended in ZeroDivisionError from Fraction(-1, 0), `deg^-99…9` in OverflowError:
    tracebacks out of `tiltlab check`, where a UnitError is a diagnostic at the exponent."""
    with pytest.raises(u.UnitError) as e:
        u.parse_quantity(f"2 {unit}")
    assert e.value.offset == 2 + unit.index(bad)
    assert "exponent" in str(e.value)


def test_a_number_of_thousands_of_digits_is_out_of_range_in_a_short_message():
    """`set a = 999…9` (5000 digits) is E109, which quoted all 5000 digits."""
    with pytest.raises(u.UnitError, match="out of range") as e:
        u.parse_quantity("9" * 5000 + " deg")
    assert len(str(e.value)) < 80


@pytest.mark.parametrize("text, arcsec", [
    ("10 arcsecond", 10), ("10 arcseconds", 10), ("10 arcsecs", 10),
    ("2 arcminute", 120), ("2 arcminutes", 120), ("2 arcmins", 120),
    ("1 radian", 3600 * 180 / math.pi), ("1 radians", 3600 * 180 / math.pi),
    ("1 milliradian", 3.6 * 180 / math.pi), ("2 milliradians", 7.2 * 180 / math.pi),
    ("1 microradian", 3.6e-3 * 180 / math.pi), ("1 microradians", 3.6e-3 * 180 / math.pi),
    ("1 arcseconds/s", 1),
])
def test_the_usual_spellings_of_angle_units_are_accepted(text, arcsec):
    """`step: 10 arcseconds` was E109 ("did you mean 'seconds'?") although `seconds` was accepted."""
    q = u.parse_quantity(text)
    assert q.value == pytest.approx(math.radians(arcsec / 3600), rel=1e-12)
    assert q.dim == (u.ANGULAR_RATE if "/s" in text else u.ANGLE)


@pytest.mark.parametrize("text, expect, hint", [
    ("10 asec", u.ANGLE, "did you mean 'arcsec'?"),  # 'sec' is nearer, and a time
    ("10 arcsecondz", u.ANGLE, "did you mean 'arcsecond'?"),
    ("10 secnds", u.TIME, "did you mean 'seconds'?"),
    ("1 deg/secnd", u.ANGULAR_RATE, "did you mean 'second'?"),  # the unknown part of a compound
    ("1 arcsecnd/s", u.ANGULAR_RATE, "did you mean 'arcsecond'?"),
    ("3 furlong", u.TIME, "time units: s, ms, us, min, h"),  # nothing near: the dimension's units
    ("1 arcmn", u.ANGLE, "did you mean 'arcmin'?"),
])
def test_an_unknown_unit_gets_a_suggestion_of_the_expected_dimension(text, expect, hint):
    with pytest.raises(u.UnitError) as e:
        u.parse_quantity(text, expect)
    assert e.value.hint == hint


def test_a_suggested_unit_always_has_the_expected_dimension():
    """Every unit and spelling with one letter dropped or doubled, where any dimension is expected:
    a 'did you mean' names a unit that gives that dimension, or there is none."""
    words = [w for w in [*u.UNITS, *u.ALIASES] if len(w) > 2 and w.isalpha()]
    dims = [u.ANGLE, u.TIME, u.FREQUENCY, u.ACCELERATION, u.ANGULAR_RATE, u.DIMENSIONLESS]
    tried = 0
    for word in words:
        for typo in {word[:i] + word[i + 1:] for i in range(len(word))} | {word + word[-1]}:
            if typo in u.UNITS or typo in u.ALIASES:
                continue
            for dim in dims:
                for unit in (typo, f"{typo}/s"):
                    with pytest.raises(u.UnitError) as e:
                        u.parse_unit(unit, dim)
                    tried += 1
                    if e.value.hint and e.value.hint.startswith("did you mean"):
                        name = e.value.hint.split("'")[1]
                        assert u.parse_unit(unit.replace(typo, name, 1))[1] == dim, (unit, dim, name)
    assert tried > 1000


@pytest.mark.parametrize("text, word", [
    ("2 degrees/sekond", "sekond"), ("2 µg/sqrt(Hx)", "Hx"), ("2 m/s²/foo", "foo"), ("2 ug/rtHz/sekond", "sekond"),
    ("2 ″/sekond", "sekond"),
])
def test_an_unknown_unit_after_another_spelling_is_found_where_it_is(text, word):
    """The spellings were replaced in the text before it was read, so the place of a later unknown
    unit was off by the difference in length (`degrees` → `deg`: 4 columns early)."""
    with pytest.raises(u.UnitError) as e:
        u.parse_quantity(text)
    assert (e.value.offset, e.value.length) == (text.index(word), len(word))
