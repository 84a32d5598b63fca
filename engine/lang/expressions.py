"""Interpreter for procedure expressions, with dimensions checked on every operation.

Expressions are interpreted from the IR tree, never passed to `eval`. The same function serves the
checker (signals from the symbolic station state) and the runtime (signals from the scan's process
image), so a procedure means the same thing at the desk and on the station.

Values are `Quantity` (canonical SI value and dimension), `bool`, `str`, or `list` of values.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from fractions import Fraction
from typing import Union

from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc

Value = Union[u.Quantity, bool, str, list]


class EvalError(DiagnosticError):
    def __init__(self, loc: Loc, code: str, message: str, hint: str | None = None):
        super().__init__(Diagnostic.at(loc, "error", code, message, hint))
        self.loc = loc


FUNCTIONS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "abs", "min", "max", "round",
             "floor", "ceil", "exp", "log10")


def _q(value: float, dim: u.Dim = u.DIMENSIONLESS) -> u.Quantity:
    return u.Quantity(value, dim)


def type_name(v: Value) -> str:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, u.Quantity):
        return u.dim_name(v.dim) if v.dim != u.DIMENSIONLESS else "number"
    if isinstance(v, str):
        return "text"
    if isinstance(v, list):
        return "list"
    return type(v).__name__


class Env:
    """Where names come from: params ($name), variables (name), live signals (table.inner…)."""

    def __init__(self, params: Mapping[str, Value] | None = None, variables: Mapping[str, Value] | None = None,
                 signals: Callable[[str], Value] | Mapping[str, Value] | None = None,
                 known_signals: tuple[str, ...] | None = None):
        self.params = dict(params or {})
        self.variables = dict(variables or {})
        self.signals = signals
        self.known_signals = known_signals

    def lookup(self, node: ir.Name) -> Value:
        if node.kind == "param":
            if node.name not in self.params:
                raise EvalError(node.loc, "E301", f"undefined parameter ${node.name}", u.suggest(node.name, self.params))
            return self.params[node.name]
        if node.kind == "var":
            if node.name in self.variables:
                return self.variables[node.name]
            if node.name in self.params:
                return self.params[node.name]
            raise EvalError(node.loc, "E302", f"undefined variable {node.name!r}",
                            u.suggest(node.name, list(self.variables) + list(self.params)))
        if self.signals is None:
            raise EvalError(node.loc, "E303", f"signal {node.name} is not available here")
        if callable(self.signals):
            try:
                return self.signals(node.name)
            except KeyError:
                raise EvalError(node.loc, "E303", f"unknown signal {node.name!r}",
                                u.suggest(node.name, self.known_signals or ())) from None
        if node.name not in self.signals:
            raise EvalError(node.loc, "E303", f"unknown signal {node.name!r}", u.suggest(node.name, self.signals))
        return self.signals[node.name]


def evaluate(node: ir.Expr, env: Env) -> Value:
    if isinstance(node, ir.Num):
        return u.Quantity(node.value, node.dim, node.unit)
    if isinstance(node, ir.Bool):
        return node.value
    if isinstance(node, ir.Str):
        return node.value
    if isinstance(node, ir.Name):
        return env.lookup(node)
    if isinstance(node, ir.ListExpr):
        return [evaluate(item, env) for item in node.items]
    if isinstance(node, ir.Unary):
        v = evaluate(node.operand, env)
        if node.op == "not":
            return not _bool(v, node.operand.loc if hasattr(node.operand, "loc") else node.loc)
        q = _quantity(v, node.loc, f"unary {node.op}")
        return _q(-q.value if node.op == "-" else q.value, q.dim)
    if isinstance(node, ir.Binary):
        return _binary(node, env)
    if isinstance(node, ir.Call):
        return _call(node, env)
    raise TypeError(f"not an expression node: {node!r}")


def _bool(v: Value, loc: Loc) -> bool:
    if isinstance(v, bool):
        return v
    raise EvalError(loc, "E304", f"expected a condition (true/false), got {type_name(v)}")


def _quantity(v: Value, loc: Loc, what: str) -> u.Quantity:
    if isinstance(v, u.Quantity):
        return v
    raise EvalError(loc, "E304", f"{what}: expected a number or quantity, got {type_name(v)}")


def _same_dim(a: u.Quantity, b: u.Quantity, loc: Loc, op: str) -> None:
    if a.dim != b.dim:
        hint = None
        if u.DIMENSIONLESS in (a.dim, b.dim):
            other = b.dim if a.dim == u.DIMENSIONLESS else a.dim
            example = u.EXAMPLE_UNIT.get(other)
            hint = f"give the number a unit, e.g. {example}" if example else "give the number a unit"
        raise EvalError(loc, "E305", f"'{op}' between {u.dim_name(a.dim)} and {u.dim_name(b.dim)}", hint)


def _binary(node: ir.Binary, env: Env) -> Value:
    op = node.op
    if op in ("and", "or"):
        left = _bool(evaluate(node.left, env), node.loc)
        if op == "and" and not left:
            return False
        if op == "or" and left:
            return True
        return _bool(evaluate(node.right, env), node.loc)
    a, b = evaluate(node.left, env), evaluate(node.right, env)
    if op in ("==", "!="):
        if isinstance(a, u.Quantity) and isinstance(b, u.Quantity):
            _same_dim(a, b, node.loc, op)
            equal = math.isclose(a.value, b.value, rel_tol=1e-12, abs_tol=1e-300)
        elif type(a) is not type(b):
            raise EvalError(node.loc, "E304", f"'{op}' between {type_name(a)} and {type_name(b)}")
        else:
            equal = a == b
        return equal if op == "==" else not equal
    qa, qb = _quantity(a, node.loc, f"'{op}'"), _quantity(b, node.loc, f"'{op}'")
    if op in ("<", "<=", ">", ">="):
        _same_dim(qa, qb, node.loc, op)
        return {"<": qa.value < qb.value, "<=": qa.value <= qb.value,
                ">": qa.value > qb.value, ">=": qa.value >= qb.value}[op]
    if op in ("+", "-"):
        _same_dim(qa, qb, node.loc, op)
        return _q(_finite(qa.value + qb.value if op == "+" else qa.value - qb.value, node.loc, op), qa.dim)
    if op == "*":
        return _q(_finite(qa.value * qb.value, node.loc, op), u.dim_mul(qa.dim, qb.dim))
    if op == "/":
        if qb.value == 0:
            raise EvalError(node.loc, "E306", "division by zero")
        return _q(_finite(qa.value / qb.value, node.loc, op), u.dim_div(qa.dim, qb.dim))
    if op == "^":
        if qb.dim != u.DIMENSIONLESS:
            raise EvalError(node.loc, "E305", f"an exponent must be a plain number, got {u.dim_name(qb.dim)}")
        p = Fraction(qb.value).limit_denominator(12)
        if qa.dim != u.DIMENSIONLESS and abs(float(p) - qb.value) > 1e-12:
            raise EvalError(node.loc, "E305", "a quantity with a unit can only be raised to a rational power")
        try:
            value = qa.value ** qb.value
        except (OverflowError, ZeroDivisionError):
            raise EvalError(node.loc, "E306", "power out of range") from None
        if isinstance(value, complex):
            raise EvalError(node.loc, "E306", "power of a negative number is not real")
        return _q(value, u.dim_pow(qa.dim, p))
    raise EvalError(node.loc, "E304", f"unknown operator {op!r}")


def _finite(value: float, loc: Loc, op: str) -> float:
    """Arithmetic on floats overflows to inf without an error; an infinite value would then turn
    into an OverflowError (round, int) or a wait that never ends. Every operation stays finite."""
    if math.isfinite(value):
        return value
    raise EvalError(loc, "E306", f"'{op}' overflows: the result is beyond the largest number (about 1.8e308)")


def _call(node: ir.Call, env: Env) -> Value:
    f = node.func
    args = [evaluate(a, env) for a in node.args]
    arity = {"atan2": 2, "min": None, "max": None}.get(f, 1)
    if f not in FUNCTIONS:
        raise EvalError(node.loc, "E307", f"unknown function {f!r}", u.suggest(f, FUNCTIONS))
    if arity is not None and len(args) != arity:
        raise EvalError(node.loc, "E307", f"{f}() takes {arity} argument{'s' if arity > 1 else ''}, got {len(args)}")
    qs = [_quantity(a, node.loc, f"{f}()") for a in args]
    if f in ("sin", "cos", "tan"):
        if qs[0].dim not in (u.ANGLE, u.DIMENSIONLESS):
            raise EvalError(node.loc, "E305", f"{f}() of {u.dim_name(qs[0].dim)}; it takes an angle")
        return _q(getattr(math, f)(qs[0].value))
    if f in ("asin", "acos", "atan"):
        if qs[0].dim != u.DIMENSIONLESS:
            raise EvalError(node.loc, "E305", f"{f}() of {u.dim_name(qs[0].dim)}; it takes a plain number")
        if f != "atan" and not -1.0 <= qs[0].value <= 1.0:
            raise EvalError(node.loc, "E306", f"{f}({qs[0].value:g}) is outside [-1, 1]")
        return _q(getattr(math, f)(qs[0].value), u.ANGLE)
    if f == "atan2":
        _same_dim(qs[0], qs[1], node.loc, "atan2")
        return _q(math.atan2(qs[0].value, qs[1].value), u.ANGLE)
    if f == "sqrt":
        if qs[0].value < 0:
            raise EvalError(node.loc, "E306", "sqrt() of a negative value")
        return _q(math.sqrt(qs[0].value), u.dim_pow(qs[0].dim, Fraction(1, 2)))
    if f == "abs":
        return _q(abs(qs[0].value), qs[0].dim)
    if f in ("min", "max"):
        if not qs:
            raise EvalError(node.loc, "E307", f"{f}() needs at least one argument")
        for q in qs[1:]:
            _same_dim(qs[0], q, node.loc, f)
        pick = min if f == "min" else max
        return _q(pick(q.value for q in qs), qs[0].dim)
    if f in ("round", "floor", "ceil"):
        if qs[0].dim != u.DIMENSIONLESS:
            raise EvalError(node.loc, "E305", f"{f}() of {u.dim_name(qs[0].dim)}; convert to a number first (x / 1 deg)")
        return _q(float({"round": round, "floor": math.floor, "ceil": math.ceil}[f](qs[0].value)))
    if f in ("exp", "log10"):
        if qs[0].dim != u.DIMENSIONLESS:
            raise EvalError(node.loc, "E305", f"{f}() of {u.dim_name(qs[0].dim)}; it takes a plain number")
        if f == "log10" and qs[0].value <= 0:
            raise EvalError(node.loc, "E306", "log10() of a value that is not positive")
        try:
            return _q(math.exp(qs[0].value) if f == "exp" else math.log10(qs[0].value))
        except OverflowError:
            raise EvalError(node.loc, "E306", "exp() overflows") from None
    raise EvalError(node.loc, "E307", f"unknown function {f!r}")
