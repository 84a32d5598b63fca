"""Whatever text reaches the checker, every failure is a diagnostic, never an internal exception."""

import random
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import load_station

REPO = Path(__file__).resolve().parents[2]

SHIPPED = sorted((REPO / "procedures").glob("*.yaml"))
TEXTS = {p.name: p.read_text(encoding="utf-8") for p in SHIPPED}
STATION = load_station(REPO / "procedures/stations/paper.yaml")
# pieces of the language, so that mutations often stay close to something meaningful
PIECES = ["move", "step", "inner", "middle", "outer", " to ", " by ", "deg", "arcsec", "$step", "ug", "g", " s",
          "repeat: 3", "steps:", "measure:", "axes: [x]", "if:", "then:", "for: a in [1 deg]", "-", "  ", "\n",
          "(", ")", "[", "]", "{", "}", ",", ":", "'", '"', "#", "*", "/", "^", "1e308", "0", "-1", "wait until",
          "timeout", "table.inner", "imu.x", "clock.t", "and", "or", "not", "\t", "\x00", "é", "1/0", ".inf",
          "9" * 400, "repeat: 99999999999", "\u202e", "rotate ", "stop ", " at ", "deg/s", " for "]


def check_text(text: str, name: str = "fuzz.yaml") -> None:
    try:
        proc = dsl.parse_procedure(text, name)
    except DiagnosticError as e:
        assert e.diagnostics and all(d.code[0] in "EW" for d in e.diagnostics)
        return
    try:
        result = checker.check(proc, STATION)
    except DiagnosticError as e:  # a file that cannot be checked at all (a pose target it cannot solve)
        assert e.diagnostics and all(d.code[0] == "E" and d.line >= 1 and d.column >= 1 for d in e.diagnostics)
        return
    assert isinstance(result.ok, bool)
    result.to_json()
    for d in result.diagnostics:
        assert d.line >= 1 and d.column >= 1


def mutate(text: str, rng: random.Random, n: int) -> str:
    for _ in range(n):
        i = rng.randrange(len(text) + 1)
        op = rng.randrange(5)
        if op == 0:
            text = text[:i] + rng.choice(PIECES) + text[i:]
        elif op == 1:
            text = text[:i] + text[i + rng.randrange(1, 8):]
        elif op == 2:
            text = text[:i] + chr(rng.randrange(32, 0x250)) + text[i + 1:]
        elif op == 3:  # duplicate a line
            lines = text.split("\n")
            k = rng.randrange(len(lines))
            lines.insert(k, lines[k])
            text = "\n".join(lines)
        else:  # swap two lines
            lines = text.split("\n")
            a, b = rng.randrange(len(lines)), rng.randrange(len(lines))
            lines[a], lines[b] = lines[b], lines[a]
            text = "\n".join(lines)
    return text


FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.text(alphabet=st.characters(), max_size=300))  # any code point, lone surrogates included
def test_random_text(text):
    check_text(text)


@FAST
@given(st.sampled_from(sorted(TEXTS)), st.integers(0, 2**32 - 1), st.integers(1, 6))
@example("triaxial-resolution.yaml", 491452, 2)  # found by the search: a pose target naming no parameter
def test_random_mutations_of_the_shipped_files(name, seed, n):
    check_text(mutate(TEXTS[name], random.Random(seed), n), name)


@FAST
@given(st.lists(st.sampled_from(PIECES), max_size=40))
def test_statements_made_of_language_pieces(pieces):
    body = "".join(pieces).replace("\n", " ")
    check_text("tiltlab: 1\nprocedure: f\nparams: {step: 2 arcsec}\nsteps:\n  - start imu\n  - " + body + "\n")


@pytest.mark.parametrize("depth", [50, 400, 3000])
def test_deep_nesting_is_a_diagnostic(depth):
    check_text("tiltlab: 1\nprocedure: f\nsteps:\n  - set a = " + "(" * depth + "1" + ")" * depth + "\n")
    check_text("tiltlab: 1\nprocedure: f\nsteps:\n  - set a = " + "-" * depth + "1\n")
    check_text("tiltlab: 1\nprocedure: f\nsteps:\n" + "".join("  " * i + "  - repeat: 1\n" + "  " * i + "    steps:\n"
                                                            for i in range(min(depth, 60))) + "  " * 60 + "  - home\n")


BIG = "1" + "0" * 400


@pytest.mark.parametrize("text", [
    f"tiltlab: 1\nprocedure: t\nparams: {{n: {BIG}}}\nsteps: [home]\n",
    f"tiltlab: 1\nprocedure: t\nsteps:\n  - repeat: {BIG}\n    steps: [home]\n",
    f"tiltlab: 1\nprocedure: t\nsteps:\n  - start imu\n  - measure: step inner by 2 arcsec\n    axes: [x]\n    repeat: {BIG}\n",
    f"tiltlab: 1\nprocedure: t\nsteps:\n  - wait {BIG} s\n",
    f"tiltlab: {BIG}\nprocedure: t\nsteps: [home]\n",
    "tiltlab: 1\nprocedure: t\nsteps:\n  - move inner to 1e308 deg * 10\n",
    "tiltlab: 1\nprocedure: t\nsteps:\n  - set a = exp(1000)\n",
])
def test_numbers_too_large_for_a_float(text):
    check_text(text)


_KEYS = st.sampled_from(["measure", "axes", "repeat", "dwell", "settle", "return", "label", "name", "steps", "for",
                         "if", "then", "else", "do", "x", 1, True, None, 2.5])
_SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True),
                     st.sampled_from(PIECES + ["move inner by 2 arcsec", "home", "a in [1 deg]", "start imu", "[x]"]),
                     st.text(max_size=20))
_VALUES = st.recursive(_SCALARS, lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(_KEYS, c, max_size=4)),
                       max_leaves=20)
_DOCS = st.fixed_dictionaries(
    {"tiltlab": st.sampled_from([1, 1, 2, "1"]), "procedure": st.sampled_from(["p", 3, None]),
     "steps": st.lists(_VALUES, max_size=6)},
    optional={"params": st.dictionaries(st.sampled_from(["step", "bound", "dwell", "settle", "n", "x y"]), _SCALARS,
                                        max_size=4),
              "interlocks": _VALUES})


@FAST
@given(_DOCS)
def test_random_yaml_structures(doc):
    import yaml

    check_text(yaml.safe_dump(doc, allow_unicode=True))
