"""The executor's compiled conditions (engine/core/run/executor.py `_fast`, `condition`) against the one
expression interpreter (engine/lang/expressions.py `evaluate`): on every scan a compiled condition gives
exactly the interpreter's answer, or its error, whatever the expression and the signals' values.

Expressions are generated well typed over the grammar's operators and functions (so that most of them
compile and the closures are exercised), from literals, every signal, parameters and variables; the
process image then takes several random states in turn, as it does scan after scan, and the variables
change value (and kind) between them, as `set` changes them while an interlock stays compiled.
"""

from __future__ import annotations

import functools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.core.run import executor as runtime
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Loc
from tiltlab.engine.lang.signals import SCALE, SIGNALS

AT = Loc("p.yaml", 1, 1)
D, ANG, ACC, TIME, TEMP = u.DIMENSIONLESS, u.ANGLE, u.ACCELERATION, u.TIME, u.TEMPERATURE
DIMS = (D, ANG, ACC, TIME, TEMP)
NAMES = {D: "n", ANG: "angle", ACC: "accel", TIME: "time", TEMP: "temp"}
SIGNALS_OF = {dim: [n for n, s in SIGNALS.items() if s.dim == dim] for dim in (*DIMS, None)}
FALLBACK = (runtime._NotFast, KeyError, ArithmeticError, ValueError, TypeError)  # `condition` falls back on these

# literals near the edges: equality within isclose's tolerance, overflow, underflow, the signals' values
SPECIAL = [0.0, -0.0, 1.0, -1.0, 2.0, 3.0, 3.0000000000001, 0.5, 1e-300, 1e300, 1.7e308, 9.80665, math.pi]
values = st.one_of(st.sampled_from(SPECIAL), st.floats(-1e3, 1e3), st.floats(allow_nan=False, allow_infinity=False))


def num(dim):
    return values.map(lambda v: ir.Num(v, dim, AT))


@functools.cache
def leaf(dim):
    """A literal, a signal, a parameter or a variable of that dimension (None: a boolean)."""
    names = NAMES.get(dim, "flag")
    options = [st.sampled_from(SIGNALS_OF[dim]).map(lambda n: ir.Name(n, "signal", AT))] if SIGNALS_OF[dim] else []
    options += [st.just(ir.Name("p_" + names, "param", AT)), st.just(ir.Name("v_" + names, "var", AT)),
                st.just(ir.Name("w_" + names, "var", AT))]  # w_: a parameter read as a variable
    options.append(st.booleans().map(lambda b: ir.Bool(b, AT)) if dim is None else num(dim))
    return st.one_of(options)


def binary(op, a, b):
    return st.tuples(a, b).map(lambda ab: ir.Binary(op, ab[0], ab[1], AT))


def call(func, *args):
    return st.tuples(*args).map(lambda xs: ir.Call(func, tuple(xs), AT))


@functools.cache  # strategies are built once per dimension and depth, not per example
def quantity(dim, depth: int):
    """An expression of dimension `dim`."""
    if depth == 0:
        return leaf(dim)
    sub = lambda d=dim: quantity(d, depth - 1)  # noqa: E731
    options = [
        leaf(dim),
        st.tuples(st.sampled_from("-+"), sub()).map(lambda t: ir.Unary(t[0], t[1], AT)),
        binary("+", sub(), sub()), binary("-", sub(), sub()),
        binary("*", sub(), sub(D)), binary("*", sub(D), sub()), binary("/", sub(), sub(D)),
        call("abs", sub()), call("sqrt", binary("^", sub(), st.just(ir.Num(2.0, D, AT)))),
        st.lists(sub(), min_size=1, max_size=3).flatmap(lambda xs: st.sampled_from(("min", "max")).map(
            lambda f: ir.Call(f, tuple(xs), AT))),
    ]
    if dim == D:
        other = st.sampled_from(DIMS)
        options += [
            other.flatmap(lambda e: binary("/", quantity(e, depth - 1), quantity(e, depth - 1))),
            binary("^", sub(), sub()),
            st.sampled_from(("sin", "cos", "tan")).flatmap(lambda f: call(f, st.one_of(sub(ANG), sub(D)))),
            st.sampled_from(("round", "floor", "ceil", "exp", "log10")).flatmap(lambda f: call(f, sub())),
        ]
    if dim == ANG:
        options += [
            st.sampled_from(("asin", "acos", "atan")).flatmap(lambda f: call(f, sub(D))),
            st.sampled_from(DIMS).flatmap(lambda e: call("atan2", quantity(e, depth - 1), quantity(e, depth - 1))),
        ]
    return st.one_of(options)


@functools.cache
def condition(depth: int):
    """An expression of a boolean value: comparisons, and/or/not, boolean signals and names."""
    if depth == 0:
        return leaf(None)
    sub = condition(depth - 1)
    compare = st.tuples(st.sampled_from(("<", "<=", ">", ">=", "==", "!=")), st.sampled_from(DIMS)).flatmap(
        lambda od: binary(od[0], quantity(od[1], depth - 1), quantity(od[1], depth - 1)))
    return st.one_of(leaf(None), compare, compare, binary("and", sub, sub), binary("or", sub, sub),
                     sub.map(lambda c: ir.Unary("not", c, AT)), binary("==", sub, sub), binary("!=", sub, sub))


def value_of(kind):
    """A value a parameter or variable may hold: a quantity of `kind` (None: a boolean)."""
    if kind is None:
        return st.booleans()
    return values.map(lambda v: u.Quantity(v, kind))


# one state of the process image per scan; accelerations and the temperature are NaN before a sample
angles = st.floats(-10, 10) | st.sampled_from([0.0, -0.0, math.pi / 2])
maybe_nan = st.floats(-2, 2) | st.sampled_from([math.nan, 0.0, 1e300])
scan = st.fixed_dictionaries({
    "outer": angles, "middle": angles, "inner": angles, "ax": maybe_nan, "ay": maybe_nan, "az": maybe_nan,
    "temp": st.floats(-40, 80) | st.just(math.nan), "t": st.floats(0, 1e6), "dropped": st.integers(0, 5),
    "fault": st.booleans(), "in_position": st.booleans(), "alive": st.booleans()})
kinds = st.sampled_from((*DIMS, None))
# between scans a variable may take another value, or a value of another kind (or a list)
variable_change = st.tuples(st.sampled_from([f"v_{n}" for n in (*NAMES.values(), "flag")]),
                            kinds.flatmap(lambda k: value_of(k)) | st.just([u.Quantity(1.0)]))


def named_values(prefix: str):
    return st.fixed_dictionaries({prefix + NAMES.get(k, "flag"): value_of(k) for k in (*DIMS, None)})


def outcome(fn):
    """("ok", value) or ("error", code): what the interpreter (or a compiled condition) made of it."""
    try:
        return "ok", fn()
    except ex.EvalError as e:
        return "error", e.diagnostics[0].code


def interpreted_condition(node, env) -> bool:
    """What the interpreter makes of a condition: its value, which must be true or false (E304)."""
    v = ex.evaluate(node, env)
    if not isinstance(v, bool):
        raise ex.EvalError(AT, "E304", f"expected a condition (true/false), got {ex.type_name(v)}")
    return v


def same(a, b) -> bool:
    """The same result to the bit (NaN is NaN; a bool is not the number 1)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def image(state) -> runtime.Image:
    img = runtime.Image()
    set_scan(img, state)
    return img


def set_scan(img, state) -> None:
    for key, v in state.items():
        setattr(img, key, v)


def env_for(img, params, variables) -> ex.Env:
    env = ex.Env(params, variables, img.signal, tuple(SIGNALS))
    env.params.update({"w_" + k[2:]: v for k, v in params.items()})  # w_*: no variable, the parameter stands in
    return env


@settings(max_examples=400, deadline=None)
@given(node=condition(3), params=named_values("p_"), variables=named_values("v_"),
       scans=st.lists(st.tuples(scan, st.lists(variable_change, max_size=2)), min_size=1, max_size=4))
def test_a_compiled_condition_answers_as_the_interpreter_on_every_scan(node, params, variables, scans):
    img = image(scans[0][0])
    env = env_for(img, params, variables)
    first = outcome(lambda: interpreted_condition(node, env))
    if first[0] == "error":  # not compiled: the interpreter's error, at the condition's place
        with pytest.raises(ex.EvalError) as e:
            runtime.condition(node, env, img)
        assert e.value.diagnostics[0].code == first[1]
        return
    cond = runtime.condition(node, env, img)
    try:  # the closures themselves, without condition()'s probe that would hide a wrong one
        fast = runtime._fast(node, env)
    except FALLBACK:
        fast = None
    for state, changes in scans:
        set_scan(img, state)
        env.variables.update(changes)
        want = outcome(lambda: interpreted_condition(node, env))
        got = outcome(lambda: cond(img))
        assert got[0] == want[0] and (same(got[1], want[1]) if got[0] == "ok" else got[1] == want[1]), \
            (runtime.expr_text(node), state, want, got)
        try:
            direct = fast(img) if fast is not None else None
        except FALLBACK:  # the interpreter's answer stands
            continue
        assert fast is None or (want[0] == "ok" and same(direct, want[1])), (runtime.expr_text(node), state, want, direct)


@settings(max_examples=400, deadline=None)
@given(dim=st.sampled_from(DIMS), data=st.data(), params=named_values("p_"), variables=named_values("v_"),
       states=st.lists(scan, min_size=1, max_size=3))
def test_a_compiled_expression_gives_the_interpreters_value_or_falls_back(dim, data, params, variables, states):
    node = data.draw(quantity(dim, 3))
    img = image(states[0])
    env = env_for(img, params, variables)
    try:
        fast = runtime._fast(node, env)
    except FALLBACK:  # not compiled: the interpreter serves it
        return
    for state in states:
        set_scan(img, state)
        want = outcome(lambda: ex.evaluate(node, env))
        try:
            got = fast(img)
        except FALLBACK:  # the interpreter's answer (or error) stands
            continue
        assert want[0] == "ok", (runtime.expr_text(node), state, want, got)
        assert isinstance(want[1], u.Quantity) and want[1].dim == dim
        assert same(got, want[1].value), (runtime.expr_text(node), state, want[1].value, got)


def operand(kind: str, dim, value, img, env, side: str):
    """An operand of `value` (its canonical value) read from a signal, a parameter, a variable or a
    literal; a signal's raw image attribute is set so that the expression reads `value`."""
    if kind == "signal":
        name = SIGNALS_OF[dim][0]
        sig = SIGNALS[name]
        raw = value / SCALE.get(sig.attr, 1.0)
        setattr(img, sig.attr, int(raw) if isinstance(getattr(img, sig.attr), int) else raw)
        return ir.Name(name, "signal", AT)
    if kind == "literal":
        return ir.Num(value, dim, AT)
    q = u.Quantity(value, dim)
    if kind == "param":
        env.params["p" + side] = q
        return ir.Name("p" + side, "param", AT)
    env.variables["v" + side] = q
    return ir.Name("v" + side, "var", AT)


@settings(max_examples=300, deadline=None)
@given(op=st.sampled_from(("==", "!=", "<", "<=", ">", ">=")), dim=st.sampled_from(DIMS),
       kinds=st.tuples(st.sampled_from(("signal", "var")), st.sampled_from(("literal", "param", "var"))),
       x=st.integers(-5, 5) | st.floats(-1e3, 1e3), rel=st.sampled_from([0.0, 1e-13, -1e-13, 5e-13, 1e-11, -1e-11]),
       earlier=st.integers(-5, 5))
def test_comparisons_at_the_edge_of_equality_agree(op, dim, kinds, x, rel, earlier):
    """Two operands equal, within the interpreter's tolerance of `==` (rel 1e-12) or just outside it:
    a live operand (a signal, a variable) compared with a literal, a parameter or a variable. The
    condition is compiled while the live operand holds another value, then asked again as scan follows
    scan; a counter signal (imu.dropped, an int in the image) compares as the float the interpreter sees."""
    img = runtime.Image()
    env = ex.Env({}, {}, img.signal, tuple(SIGNALS))
    x = float(round(x)) if dim == D and kinds[0] == "signal" else float(x)  # the dimensionless signal counts
    node = ir.Binary(op, operand(kinds[0], dim, float(earlier), img, env, "_l"),
                     operand(kinds[1], dim, x * (1.0 + rel), img, env, "_r"), AT)
    cond = runtime.condition(node, env, img)
    for value in (x, float(earlier), x):
        operand(kinds[0], dim, value, img, env, "_l")
        assert cond(img) is interpreted_condition(node, env), (runtime.expr_text(node), value, x * (1.0 + rel))
