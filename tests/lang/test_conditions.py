"""The runtime's compiled conditions (runtime.condition, the per-scan fast path of interlocks and
`wait until`) against the interpreter (expr.evaluate): generated expressions over generated
parameters, variables and process images, with the variables changed after the condition was
compiled, as `set` and `for` change them during a run. Where the interpreter answers, the fast path
gives the same answer; where it raises, the fast path raises the same diagnostic."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tiltlab.engine.core.run import executor as runtime
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Loc
from tiltlab.engine.lang.parser import parse_procedure
from tiltlab.engine.lang.signals import SIGNALS

L = Loc("c.yaml", 1, 1)
DIMS = [u.DIMENSIONLESS, u.ANGLE, u.TIME, u.ACCELERATION]
NAMES = ["a", "b", "c"]

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
small = st.sampled_from([0.0, 0.5, 1.0, 2.0, -1.0, 1e-9])
number = st.one_of(finite, small)


def quantity(draw_dims=st.sampled_from(DIMS)):
    return st.builds(lambda v, d: u.Quantity(v, d), number, draw_dims)


value = st.one_of(quantity(), st.booleans())

leaf = st.one_of(
    st.builds(lambda v, d: ir.Num(v, d, L), number, st.sampled_from(DIMS)),
    st.builds(lambda b: ir.Bool(b, L), st.booleans()),
    st.builds(lambda n: ir.Name(n, "var", L), st.sampled_from(NAMES)),
    st.builds(lambda n: ir.Name(n, "param", L), st.sampled_from(NAMES)),
    st.builds(lambda n: ir.Name(n, "signal", L), st.sampled_from(sorted(SIGNALS))),
)


def extend(children):
    return st.one_of(
        st.builds(lambda op, x: ir.Unary(op, x, L), st.sampled_from(["-", "+", "not"]), children),
        st.builds(lambda op, x, y: ir.Binary(op, x, y, L),
                  st.sampled_from(["+", "-", "*", "/", "^", "<", "<=", ">", ">=", "==", "!=", "and", "or"]),
                  children, children),
        st.builds(lambda f, x: ir.Call(f, (x,), L),
                  st.sampled_from(["sin", "cos", "abs", "sqrt", "round", "floor", "ceil", "exp", "log10", "asin"]),
                  children),
        st.builds(lambda f, x, y: ir.Call(f, (x, y), L), st.sampled_from(["min", "max", "atan2"]), children, children),
    )


expression = st.recursive(leaf, extend, max_leaves=8)  # anything: mostly not well typed
condition_expr = st.one_of(
    expression,
    st.builds(lambda op, x, y: ir.Binary(op, x, y, L), st.sampled_from(["<", ">=", "==", "!="]), expression, expression),
)

# Well-typed ones too, so that most conditions compile: each name has a kind in the environment the
# condition is compiled in (a an angle, b a number, c a boolean); what the run sets later may differ.
KIND = {"a": u.ANGLE, "b": u.DIMENSIONLESS}
SIGNALS_OF = {d: [n for n, s in SIGNALS.items() if s.dim == d] for d in (u.ANGLE, u.DIMENSIONLESS, u.TIME, None)}


def typed(dim, depth=3):
    names = [n for n, d in KIND.items() if d == dim]
    leaves = [st.builds(lambda v: ir.Num(v, dim, L), number)]
    leaves += [st.builds(lambda n, k: ir.Name(n, k, L), st.sampled_from(names), st.sampled_from(["var", "param"]))] if names else []
    leaves += [st.builds(lambda n: ir.Name(n, "signal", L), st.sampled_from(SIGNALS_OF[dim]))] if SIGNALS_OF.get(dim) else []
    if depth == 0:
        return st.one_of(leaves)
    sub = typed(dim, depth - 1)
    options = leaves + [
        st.builds(lambda op, x: ir.Unary(op, x, L), st.sampled_from(["-", "+"]), sub),
        st.builds(lambda op, x, y: ir.Binary(op, x, y, L), st.sampled_from(["+", "-"]), sub, sub),
        st.builds(lambda f, x, y: ir.Call(f, (x, y), L), st.sampled_from(["min", "max"]), sub, sub),
        st.builds(lambda x: ir.Call("abs", (x,), L), sub),
    ]
    if dim == u.DIMENSIONLESS:
        ang = typed(u.ANGLE, depth - 1)
        options += [
            st.builds(lambda f, x: ir.Call(f, (x,), L), st.sampled_from(["sin", "cos"]), ang),
            st.builds(lambda x, y: ir.Binary("/", x, y, L), ang, ang),
            st.builds(lambda op, x, y: ir.Binary(op, x, y, L), st.sampled_from(["*", "/", "^"]), sub, sub),
            st.builds(lambda f, x: ir.Call(f, (x,), L), st.sampled_from(["round", "floor", "sqrt", "log10", "asin"]), sub),
        ]
    return st.one_of(options)


def typed_bool(depth=2):
    cmp = st.builds(lambda op, d, data: ir.Binary(op, data.draw(typed(d)), data.draw(typed(d)), L),
                    st.sampled_from(["<", "<=", ">", ">=", "==", "!="]), st.sampled_from([u.ANGLE, u.DIMENSIONLESS, u.TIME]),
                    st.data())
    leaves = [cmp, st.builds(lambda b: ir.Bool(b, L), st.booleans()),
              st.builds(lambda k: ir.Name("c", k, L), st.sampled_from(["var", "param"])),
              st.builds(lambda n: ir.Name(n, "signal", L), st.sampled_from(SIGNALS_OF[None]))]
    if depth == 0:
        return st.one_of(leaves)
    sub = typed_bool(depth - 1)
    return st.one_of(leaves + [st.builds(lambda x: ir.Unary("not", x, L), sub),
                               st.builds(lambda op, x, y: ir.Binary(op, x, y, L), st.sampled_from(["and", "or"]), sub, sub)])


def kind_value(name):
    if name == "c":
        return st.booleans()
    return st.builds(lambda v: u.Quantity(v, KIND[name]), number)


def environment(kinds_may_change: bool):
    def one(name):
        return st.one_of(kind_value(name), value) if kinds_may_change else kind_value(name)
    return st.fixed_dictionaries({}, optional={n: one(n) for n in NAMES})


@st.composite
def image(draw):
    img = runtime.Image()
    for name, sig in SIGNALS.items():
        if sig.dim is None:
            setattr(img, sig.attr, draw(st.booleans()))
        elif sig.attr == "dropped":
            setattr(img, sig.attr, draw(st.integers(0, 5)))
        else:
            setattr(img, sig.attr, draw(st.one_of(finite, small)))
    return img


def outcome(fn):
    """('value', v) or ('error', code) of a call."""
    try:
        return ("value", fn())
    except ex.EvalError as e:
        return ("error", e.diagnostics[0].code)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(node=st.one_of(typed_bool(), condition_expr), params=environment(False), variables=environment(False),
       later=st.one_of(environment(False), environment(True)), img0=image(), img1=image())
def test_the_compiled_condition_agrees_with_the_interpreter(node, params, variables, later, img0, img1):
    img = runtime.Image()
    env = ex.Env(params, None, img.signal, tuple(SIGNALS))
    for k in runtime.Image.__slots__:
        setattr(img, k, getattr(img0, k))
    env.variables.update(variables)
    try:
        cond = runtime.condition(node, env, img)
    except ex.EvalError:
        return  # not a condition here: the interpreter's error is what the runtime reports
    assert outcome(lambda: cond(img)) == outcome(lambda: runtime._interp_bool(node, env))
    # the run goes on: `set` and `for` change variables (sometimes to another kind), the station moves
    env.variables.update(later)
    for k in runtime.Image.__slots__:
        setattr(img, k, getattr(img1, k))
    assert outcome(lambda: cond(img)) == outcome(lambda: runtime._interp_bool(node, env))


def test_a_variable_set_after_compiling_shadows_the_parameter_of_its_name():
    """Issue 9 item 13: `params {a: 10 deg}`, interlock `table.middle < a`, then `set a = 1 deg`:
    the interlock reads the variable from then on, as the interpreter does."""
    img = runtime.Image()
    env = ex.Env({"a": u.Quantity(math.radians(10), u.ANGLE)}, None, img.signal, tuple(SIGNALS))
    node = ir.Binary("<", ir.Name("table.middle", "signal", L), ir.Name("a", "var", L), L)
    cond = runtime.condition(node, env, img)
    img.middle = math.radians(5)
    assert cond(img) is True
    env.variables["a"] = u.Quantity(math.radians(1), u.ANGLE)
    assert cond(img) is False and runtime._interp_bool(node, env) is False


def test_a_variable_that_changes_kind_falls_back_to_the_interpreter_error():
    img = runtime.Image()
    env = ex.Env({}, None, img.signal, tuple(SIGNALS))
    env.variables["a"] = u.Quantity(1.0, u.ANGLE)
    node = ir.Binary("<", ir.Name("table.middle", "signal", L), ir.Name("a", "var", L), L)
    cond = runtime.condition(node, env, img)
    env.variables["a"] = u.Quantity(1.0, u.TIME)
    with pytest.raises(ex.EvalError) as e:
        cond(img)
    assert e.value.diagnostics[0].code == "E305"


def test_the_interlock_on_a_parameter_trips_when_a_repeat_sets_it_lower(tmp_path):
    """The run of issue 9 item 13: the interpreter trips the interlock; the fast path used to let the
    run complete with the table at 5 deg, beyond the interlock's 1 deg."""
    from runtime_helpers import run, write_procedure

    path = write_procedure(tmp_path, "  - repeat: 1\n    steps:\n      - set a = 1 deg\n      - move middle to 5 deg\n",
                           params="{a: 10 deg}", interlocks='["table.middle < a"]')
    parse_procedure(path.read_text(encoding="utf-8"), str(path))
    result, *_ = run(path, tmp_path / "runs")
    assert result.status == "faulted" and result.source == "interlock", result.reason
    assert "table.middle < a" in result.reason
