"""The measure option `spread: ANGLE` (docs/dsl.md): the repeats' starting points spread over an angle."""

import pytest

from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.diagnostics import DiagnosticError

HEAD = "tiltlab: 1\nprocedure: t\nsteps:\n  - measure: step inner by 7 urad\n    axes: [x]\n"


def test_spread_is_an_angle_on_the_measure():
    p = dsl.parse_procedure(HEAD + "    repeat: 5\n    spread: 5 urad\n", "t.yaml")
    (step,) = p.steps
    m = step.stmt
    assert m.spread is not None and m.repeat == 5


@pytest.mark.parametrize("extra, code, words", [
    ("    spread: 5 urad\n", "E127", "spread needs repeats"),
    ("    repeat: 5\n    spread: 5 s\n", "E111", "spread"),
    ("    repeat: 5\n    spread: 5 urad\n    design: before-after-back\n", "E127", "before-after-back"),
])
def test_bad_spread_points_at_it(extra, code, words):
    with pytest.raises(DiagnosticError) as e:
        dsl.parse_procedure(HEAD + extra, "t.yaml")
    (d,) = e.value.diagnostics
    assert d.code == code and words in d.message, (d.code, d.message)
    assert d.line >= 6
