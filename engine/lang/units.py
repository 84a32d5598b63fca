"""Physical quantities with units and dimensions.

Every quantity in a procedure or station file carries a unit. Values are held in one canonical unit
per dimension (SI: m, s, rad, degC) so that arithmetic never mixes scales; `g` is standard gravity
(9.80665 m/s^2), never gram. Dimensions are exponent vectors over (length, time, angle, temperature),
with fractional exponents so that noise densities such as ug/sqrt(Hz) are first-class.
"""

from __future__ import annotations

import functools
import math
import re
from fractions import Fraction

from tiltlab.engine.base.frozen import frozen

STANDARD_GRAVITY = 9.80665  # m/s^2, exact by definition (CGPM 1901)

Dim = tuple[Fraction, Fraction, Fraction, Fraction]  # length, time, angle, temperature


def _dim(length=0, time=0, angle=0, temperature=0) -> Dim:
    return (Fraction(length), Fraction(time), Fraction(angle), Fraction(temperature))


DIMENSIONLESS = _dim()
ANGLE = _dim(angle=1)
TIME = _dim(time=1)
FREQUENCY = _dim(time=-1)
ACCELERATION = _dim(length=1, time=-2)
ANGULAR_RATE = _dim(time=-1, angle=1)
ANGULAR_ACCELERATION = _dim(time=-2, angle=1)
ACCEL_DENSITY = _dim(length=1, time=Fraction(-3, 2))  # (m/s^2)/sqrt(Hz)
TEMPERATURE = _dim(temperature=1)
LENGTH = _dim(length=1)
ACCEL_PER_TEMPERATURE = _dim(length=1, time=-2, temperature=-1)
ANGLE_RANDOM_WALK = _dim(angle=1, time=Fraction(-1, 2))  # a gyro's white-noise density, deg/sqrt(h)
RATE_PER_ACCELERATION = _dim(angle=1, time=1, length=-1)  # a gyro's g-sensitivity, deg/h/g
PER_ANGULAR_RATE = _dim(angle=-1, time=1)  # a gyro's second-order coefficient, ppm/(deg/s)

DIM_NAMES: dict[Dim, str] = {
    DIMENSIONLESS: "dimensionless",
    ANGLE: "angle",
    TIME: "time",
    FREQUENCY: "frequency",
    ACCELERATION: "acceleration",
    ANGULAR_RATE: "angular rate",
    ANGULAR_ACCELERATION: "angular acceleration",
    ACCEL_DENSITY: "noise density",
    TEMPERATURE: "temperature",
    LENGTH: "length",
    ACCEL_PER_TEMPERATURE: "acceleration per temperature",
    ANGLE_RANDOM_WALK: "angle random walk",
    RATE_PER_ACCELERATION: "angular rate per acceleration",
    PER_ANGULAR_RATE: "inverse angular rate",
}

# name -> (factor to the canonical unit, dimension). Temperatures are degC only: offsets between
# temperature scales would make products meaningless, and a lab thermometer reads degC anyway.
UNITS: dict[str, tuple[float, Dim]] = {
    "rad": (1.0, ANGLE),
    "mrad": (1e-3, ANGLE),
    "urad": (1e-6, ANGLE),
    "deg": (math.pi / 180.0, ANGLE),
    "arcmin": (math.pi / 180.0 / 60.0, ANGLE),
    "arcsec": (math.pi / 180.0 / 3600.0, ANGLE),
    "g": (STANDARD_GRAVITY, ACCELERATION),
    "mg": (STANDARD_GRAVITY * 1e-3, ACCELERATION),
    "ug": (STANDARD_GRAVITY * 1e-6, ACCELERATION),
    "ng": (STANDARD_GRAVITY * 1e-9, ACCELERATION),
    "m": (1.0, LENGTH),
    "s": (1.0, TIME),
    "ms": (1e-3, TIME),
    "us": (1e-6, TIME),
    "min": (60.0, TIME),
    "h": (3600.0, TIME),
    "Hz": (1.0, FREQUENCY),
    "kHz": (1e3, FREQUENCY),
    "degC": (1.0, TEMPERATURE),
    "ppm": (1e-6, DIMENSIONLESS),
    "percent": (1e-2, DIMENSIONLESS),
    "%": (1e-2, DIMENSIONLESS),
}

# Spellings engineers type that mean one of the units above. For each unit that has any, the usual
# ones all (a file that may say `seconds` but not `secs` or `minutes` trips over the rule): docs/dsl.md
# lists exactly these, and tests/docs/test_docs_consistency.py keeps the two equal.
ALIASES = {
    "µg": "ug", "μg": "ug", "radian": "rad", "radians": "rad", "milliradian": "mrad", "milliradians": "mrad",
    "µrad": "urad", "μrad": "urad", "microradian": "urad", "microradians": "urad",
    "°": "deg", "degree": "deg", "degrees": "deg",
    "′": "arcmin", "arcmins": "arcmin", "arcminute": "arcmin", "arcminutes": "arcmin",
    "″": "arcsec", "arcsecs": "arcsec", "arcsecond": "arcsec", "arcseconds": "arcsec",
    "sec": "s", "secs": "s", "second": "s", "seconds": "s",
    "msec": "ms", "msecs": "ms", "millisecond": "ms", "milliseconds": "ms",
    "µs": "us", "μs": "us", "usec": "us", "usecs": "us", "microsecond": "us", "microseconds": "us",
    "mins": "min", "minute": "min", "minutes": "min",
    "hr": "h", "hrs": "h", "hour": "h", "hours": "h",
    "°C": "degC", "rtHz": "sqrt(Hz)", "√Hz": "sqrt(Hz)", "²": "^2", "³": "^3",
}


class UnitError(ValueError):
    """A unit that cannot be read, with the offset in the unit text where reading stopped and, when
    known, the length of the offending token (so a caret can underline all of it)."""

    def __init__(self, message: str, offset: int = 0, hint: str | None = None, length: int | None = None,
                 unknown: int | None = None):
        super().__init__(message)
        self.offset = offset
        self.hint = hint
        self.length = length
        self.unknown = unknown  # an unknown name: its index among the unit's tokens (for parse_unit's hint)


def dim_name(dim: Dim) -> str:
    if dim in DIM_NAMES:
        return DIM_NAMES[dim]
    parts = []
    for base, exp in zip(("m", "s", "rad", "degC"), dim):
        if exp:
            parts.append(base if exp == 1 else f"{base}^{exp}")
    return "·".join(parts) or "dimensionless"


def dim_mul(a: Dim, b: Dim) -> Dim:
    # most exponents are 0: Fraction arithmetic only where both are not (equal values either way)
    return tuple((x + y if x else y) if y else x for x, y in zip(a, b))  # type: ignore[return-value]


def dim_div(a: Dim, b: Dim) -> Dim:
    return tuple((x - y if x else -y) if y else x for x, y in zip(a, b))  # type: ignore[return-value]


def dim_pow(a: Dim, p: Fraction) -> Dim:
    return tuple(x * p for x in a)  # type: ignore[return-value]


@frozen
class Quantity:
    """A value in the canonical unit of its dimension, with the unit text it was written in."""

    value: float
    dim: Dim = DIMENSIONLESS
    unit: str = ""

    def to(self, unit: str) -> float:
        factor, dim = parse_unit(unit)
        if dim != self.dim:
            raise UnitError(f"cannot express {dim_name(self.dim)} in {unit} ({dim_name(dim)})")
        return self.value / factor

    @property
    def dimension(self) -> str:
        return dim_name(self.dim)

    def __str__(self) -> str:
        """As written (`60 arcsec`), else in base units' number."""
        if self.unit:
            try:
                return f"{self.to(self.unit):g} {self.unit}"
            except UnitError:
                pass
        return f"{self.value:g}"


# A unit's tokens: `sqrt(`, an operator or bracket, a (signed, maybe fractional) exponent, a superscript
# power, a name. Names are read whole, so that a spelling (ALIASES) is one token.
_TOKEN = re.compile(r"\s*(sqrt\(|[()*/^]|[-+]?\d+(?:/\d+)?|[²³]|[A-Za-z%µμ°″′√][A-Za-z%µμ°″′√]*)")


@functools.lru_cache(maxsize=1024)  # a procedure names a handful of units thousands of times
def parse_unit(text: str, expect: Dim | None = None) -> tuple[float, Dim]:
    """Factor to canonical and dimension of a unit expression such as `deg/s^2` or `ug/sqrt(Hz)`.

    `expect` is the dimension the caller wants, for the hint of an unknown unit only ("did you mean"
    a unit that gives that dimension); the caller judges the dimension itself."""
    tokens = _tokens(text)
    try:
        return _parse(tokens, text)
    except UnitError as e:
        if e.unknown is not None:
            e.hint = _unit_hint(tokens, e.unknown, text, expect)
        raise


def _tokens(text: str) -> list[tuple[str, int]]:
    """(token, offset in `text`) of each token; a spelling in ALIASES stands for the tokens of the unit
    it spells, each at the spelling's place (so a later error is found where it is in `text`)."""
    if not text.strip():
        raise UnitError("missing unit", 0)
    end = len(text.rstrip())
    tokens = []
    pos = 0
    while pos < end:
        m = _TOKEN.match(text, pos)
        if not m:
            raise UnitError(f"unexpected {text[pos]!r} in unit {text!r}", pos)
        tok, off = m.group(1), m.start(1)
        spelled = ALIASES.get(tok)
        if spelled is None:
            tokens.append((tok, off))
        else:
            tokens += ((t, off) for t in _SPELLED[spelled])
        pos = m.end()
    return tokens


def _parse(tokens, text):
    factor, dim, i = _parse_product(tokens, 0, text)
    if i != len(tokens):
        raise UnitError(f"unexpected {tokens[i][0]!r} in unit {text!r}", tokens[i][1])
    return factor, dim


_SPELLED = {real: [m.group(1) for m in _TOKEN.finditer(real)] for real in set(ALIASES.values())}
# the names a "did you mean" may offer (not the superscripts, which are no names)
_NAMES = [*UNITS, *(a for a, real in ALIASES.items() if not real.startswith("^"))]


def _unit_hint(tokens, i: int, text: str, expect: Dim | None) -> str | None:
    """"did you mean" for the unknown name tokens[i]: the closest name; with `expect`, the closest of
    the names that make the whole unit of that dimension (`10 asec` for an angle: 'arcsec', not
    'sec'), or, with none close, that dimension's units when the name is the whole unit."""
    word, off = tokens[i]
    if expect is None:
        return suggest(word, _NAMES)
    fits = []
    for name in _NAMES:
        spelled = [(t, off) for t in _SPELLED.get(ALIASES.get(name, ""), [name])]
        try:
            if _parse(tokens[:i] + spelled + tokens[i + 1:], text)[1] == expect:
                fits.append(name)
        except (UnitError, ArithmeticError):
            pass
    hint = suggest(word, fits)
    if hint is None and len(tokens) == 1 and any(d == expect for _, d in UNITS.values()):
        hint = f"{dim_name(expect)} units: " + ", ".join(n for n, (_, d) in UNITS.items() if d == expect)
    return hint


def _parse_product(tokens, i, src):
    factor, dim, i = _parse_power(tokens, i, src)
    while i < len(tokens) and tokens[i][0] in "*/":
        op = tokens[i][0]
        f2, d2, i = _parse_power(tokens, i + 1, src)
        if op == "*":
            factor, dim = factor * f2, dim_mul(dim, d2)
        else:
            factor, dim = factor / f2, dim_div(dim, d2)
    return factor, dim, i


def _parse_power(tokens, i, src):
    if i >= len(tokens):
        raise UnitError("unit ends too early", len(src))
    tok, off = tokens[i]
    if tok == "sqrt(":
        factor, dim, i = _parse_product(tokens, i + 1, src)
        if i >= len(tokens) or tokens[i][0] != ")":
            raise UnitError("missing ')' in unit", len(src))
        factor, dim = math.sqrt(factor), dim_pow(dim, Fraction(1, 2))
        i += 1
    elif tok == "(":
        factor, dim, i = _parse_product(tokens, i + 1, src)
        if i >= len(tokens) or tokens[i][0] != ")":
            raise UnitError("missing ')' in unit", len(src))
        i += 1
    elif tok in UNITS:
        factor, dim = UNITS[tok]
        i += 1
    elif tok == "1":
        factor, dim = 1.0, DIMENSIONLESS
        i += 1
    else:  # parse_unit gives the hint, which depends on the other tokens
        raise UnitError(f"unknown unit {tok!r}", off, length=len(tok), unknown=i)
    if i < len(tokens) and tokens[i][0] == "^":
        if i + 1 >= len(tokens):
            raise UnitError("missing exponent after '^'", len(src))
        j = i + 1
        paren = tokens[j][0] == "("  # Hz^(1/2), Hz^(-1)
        if paren:
            j += 1
        try:
            p = Fraction(tokens[j][0]) if j < len(tokens) else None
        except ValueError:
            p = None
        except ZeroDivisionError:  # `deg^-1/0`
            raise UnitError(f"bad exponent {_short(tokens[j][0])!r}: its denominator is 0", tokens[j][1]) from None
        if p is None or (paren and (j + 1 >= len(tokens) or tokens[j + 1][0] != ")")):
            bad = tokens[min(j, len(tokens) - 1)]
            raise UnitError(f"bad exponent {_short(bad[0])!r}", bad[1])
        try:
            factor = factor ** float(p)
        except OverflowError:  # `deg^-99999999999999999999`: no float is that large
            raise UnitError(f"exponent {_short(tokens[j][0])!r} is out of range", tokens[j][1]) from None
        dim = dim_pow(dim, p)
        i = j + (2 if paren else 1)
    return factor, dim, i


def _short(token: str) -> str:
    """A token as a message quotes it: an exponent of thousands of digits is not shown whole."""
    return token if len(token) <= 24 else token[:20] + "…"


_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def parse_quantity(text: str | float | int, expect: Dim | None = None, *, what: str = "value",
                   likely: Dim | None = None) -> Quantity:
    """Read `2 arcsec`, `1 ug`, `9.80665 m/s^2`. A bare number is dimensionless.

    With `expect`, a quantity of another dimension, or a bare number where a dimension is expected,
    is an error that names both dimensions. `likely` is the dimension a caller that judges it itself
    expects: an unknown unit's "did you mean" offers units of that dimension (as with `expect`).
    """
    if isinstance(text, bool):
        raise UnitError(f"{what}: expected a quantity, got {text!r}")
    if isinstance(text, (int, float)):
        q = Quantity(float(text))
    else:
        m = _QUANTITY.match(str(text))
        if not m:
            raise UnitError(f"{what}: {_short(str(text))!r} is not a number with a unit", 0)
        number, unit = m.group(1), m.group(2)
        if unit:
            try:
                factor, dim = parse_unit(unit, expect or likely)
            except UnitError as e:
                raise UnitError(f"{what}: {e}", m.start(2) + e.offset, e.hint, e.length) from None
            q = Quantity(float(number) * factor, dim, unit)
        else:
            q = Quantity(float(number))
        if not math.isfinite(q.value):
            raise UnitError(f"{what}: {_short(str(text))!r} is out of range", 0)
    if expect is not None and q.dim != expect:
        if q.dim == DIMENSIONLESS and not q.unit:
            raise UnitError(f"{what}: missing unit, expected {dim_name(expect)} (e.g. {EXAMPLE_UNIT.get(expect, '')})")
        raise UnitError(f"{what}: expected {dim_name(expect)}, got {dim_name(q.dim)} ({text})")
    return q


EXAMPLE_UNIT = {
    ANGLE: "2 arcsec", TIME: "60 s", FREQUENCY: "200 Hz", ACCELERATION: "1 ug",
    ANGULAR_RATE: "10 deg/s", ANGULAR_ACCELERATION: "20 deg/s^2", ACCEL_DENSITY: "5 ug/sqrt(Hz)",
    TEMPERATURE: "25 degC", LENGTH: "1 m", ACCEL_PER_TEMPERATURE: "1 ug/degC",
    ANGLE_RANDOM_WALK: "0.005 deg/sqrt(h)", RATE_PER_ACCELERATION: "1 deg/h/g", PER_ANGULAR_RATE: "10 ppm/(deg/s)",
}


def suggest(word: str, candidates) -> str | None:
    """'did you mean' for a misspelt name: the closest candidate, if it is close."""
    import difflib  # start-up: only for an error's "did you mean"

    found = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f"did you mean {found[0]!r}?" if found else None


def in_g(q: Quantity) -> float:
    """An acceleration in units of standard gravity, the unit the model and reports work in."""
    return q.value / STANDARD_GRAVITY
