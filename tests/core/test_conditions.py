"""The runtime's conditions (executor.condition: interlocks and `wait until`), asked of the
interpreter on every scan: they read the variables as the run has set them by then, and an error on a
later scan is the interpreter's, at the expression's place."""

from __future__ import annotations

import math

import pytest
from runtime_helpers import run, write_procedure

from tiltlab.engine.core.run import executor as runtime
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Loc
from tiltlab.engine.lang.parser import parse_procedure
from tiltlab.engine.lang.signals import SIGNALS

L = Loc("c.yaml", 1, 1)


def test_a_variable_set_after_checking_shadows_the_parameter_of_its_name():
    """Issue 9 item 13: `params {a: 10 deg}`, interlock `table.middle < a`, then `set a = 1 deg`:
    the interlock reads the variable from then on, as the interpreter does."""
    img = runtime.Image()
    env = ex.Env({"a": u.Quantity(math.radians(10), u.ANGLE)}, None, img.signal, tuple(SIGNALS))
    node = ir.Binary("<", ir.Name("table.middle", "signal", L), ir.Name("a", "var", L), L)
    cond = runtime.condition(node, env)
    img.middle = math.radians(5)
    assert cond(img) is True
    env.variables["a"] = u.Quantity(math.radians(1), u.ANGLE)
    assert cond(img) is False and runtime._interp_bool(node, env) is False


def test_a_variable_that_changes_kind_is_the_interpreters_error():
    img = runtime.Image()
    env = ex.Env({}, None, img.signal, tuple(SIGNALS))
    env.variables["a"] = u.Quantity(1.0, u.ANGLE)
    node = ir.Binary("<", ir.Name("table.middle", "signal", L), ir.Name("a", "var", L), L)
    cond = runtime.condition(node, env)
    env.variables["a"] = u.Quantity(1.0, u.TIME)
    with pytest.raises(ex.EvalError) as e:
        cond(img)
    assert e.value.diagnostics[0].code == "E305"


def test_the_interlock_on_a_parameter_trips_when_a_repeat_sets_it_lower(tmp_path):
    """The run of issue 9 item 13: the interlock trips; compiled closures (since removed) once let the
    run complete with the table at 5 deg, beyond the interlock's 1 deg."""
    path = write_procedure(tmp_path, "  - repeat: 1\n    steps:\n      - set a = 1 deg\n      - move middle to 5 deg\n",
                           params="{a: 10 deg}", interlocks='["table.middle < a"]')
    parse_procedure(path.read_text(encoding="utf-8"), str(path))
    result, *_ = run(path, tmp_path / "runs")
    assert result.status == "faulted" and result.source == "interlock", result.reason
    assert "table.middle < a" in result.reason
