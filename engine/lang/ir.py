"""The procedure IR: typed, immutable dataclasses that every pass after parsing works on.

The parser (engine/lang/parser.py, grammar in engine/lang/procedure.lark) turns a procedure YAML file into a
`Procedure`. The checker executes it symbolically; the runtime executes it on a station. Every node
carries the `Loc` of its source in the YAML file (inside statement strings too), so that any later
diagnostic can point at it.
"""

from __future__ import annotations

from dataclasses import field

from tiltlab.engine.base.frozen import FROZEN_METHODS, compile_inits, fields_only
from tiltlab.engine.lang.diagnostics import Loc
from tiltlab.engine.lang.units import Dim, Quantity


class _Node:
    """__repr__, __eq__ and __hash__ exactly as @dataclass(frozen=True) writes them, written once
    (engine/base/frozen.py FROZEN_METHODS, as `@frozen` classes have them).

    @dataclass compiles six functions per class, each by its own exec(); for the ~30 IR classes that
    was a visible share of every `tiltlab check`'s start-up. `_node` lets @dataclass compile none: the rest
    comes from engine/base/frozen.py (the same fields, repr=False and compare=False ones left out, the same order,
    the same results), frozen's __setattr__/__delattr__ are shared (no IR class is subclassed, so
    frozen's `type(self) is cls` test is always true: they always raise), and every class's __init__,
    the one @dataclass(frozen=True) writes, is compiled by frozen.compile_inits in one exec() for all.
    """

    __slots__ = ()
    _repr_get = _cmp_get = _hash_get = staticmethod(lambda self: ())
    _repr_names: tuple[str, ...] = ()
    __repr__ = FROZEN_METHODS["__repr__"]
    __eq__ = FROZEN_METHODS["__eq__"]
    __hash__ = FROZEN_METHODS["__hash__"]
    __setattr__ = FROZEN_METHODS["__setattr__"]
    __delattr__ = FROZEN_METHODS["__delattr__"]


def _node(cls):
    """@dataclass(frozen=True) for an IR class (see _Node)."""
    cls = fields_only(cls)
    if _PENDING is None:  # made after this module's import: its __init__ on its own
        compile_inits([cls])
    else:
        _PENDING.append(cls)
    return cls


_PENDING: list[type] | None = []  # this module's classes, whose __init__s are compiled at its end


# ---------------------------------------------------------------- expressions

@_node
class Num(_Node):
    """A literal, already in canonical units: `2 arcsec` is Num(9.696e-6, ANGLE)."""

    value: float
    dim: Dim
    loc: Loc
    unit: str = ""


@_node
class Str(_Node):
    value: str
    loc: Loc


@_node
class Bool(_Node):
    value: bool
    loc: Loc


@_node
class Name(_Node):
    """A parameter (`$step`), a variable (`x`), or a live signal (`table.inner`, `imu.alive`)."""

    name: str
    kind: str  # "param" | "var" | "signal"
    loc: Loc


@_node
class Unary(_Node):
    op: str  # "-" | "+" | "not"
    operand: "Expr"
    loc: Loc


@_node
class Binary(_Node):
    op: str  # + - * / ^ < <= > >= == != and or
    left: "Expr"
    right: "Expr"
    loc: Loc


@_node
class Call(_Node):
    func: str  # sin cos tan asin acos atan atan2 sqrt abs min max round floor ceil
    args: tuple["Expr", ...]
    loc: Loc


@_node
class ListExpr(_Node):
    items: tuple["Expr", ...]
    loc: Loc


Expr = Num | Str | Bool | Name | Unary | Binary | Call | ListExpr


# ---------------------------------------------------------------- statements

@_node
class FrameTarget(_Node):
    frame: str  # outer | middle | inner
    value: Expr  # an angle
    relative: bool  # `by` (relative) or `to` (absolute)
    loc: Loc


@_node
class Move(_Node):
    """`move inner to 0 deg, middle to 90 deg`, `move inner by 2 arcsec`, `step inner by $step`."""

    targets: tuple[FrameTarget, ...]
    loc: Loc
    rate: Expr | None = None  # `at 5 deg/s`: slower than the station's limit
    wait: bool = True  # the step completes when the table is in position


@_node
class Home(_Node):
    loc: Loc


@_node
class StartImu(_Node):
    loc: Loc


@_node
class StopImu(_Node):
    loc: Loc


@_node
class Rotate(_Node):
    """`rotate inner at 10 deg/s for 30 s`: rate mode. With `for`, the frame accelerates to the rate,
    holds it for the duration and brakes to rest; without, it keeps turning until `stop inner`."""

    frame: str  # outer | middle | inner
    rate: Expr  # an angular rate, signed: its sign is the direction
    duration: Expr | None  # the time at the rate; None: until `stop FRAME`
    loc: Loc
    frame_loc: Loc | None = None
    # `… for 10 s as NAME`: a measured segment, its whole revolutions at the rate sampled as NAME
    name: str | None = None


@_node
class StopFrame(_Node):
    """`stop inner`: the frame's rate brought to zero; the statement ends with the frame at rest."""

    frame: str
    loc: Loc
    frame_loc: Loc | None = None


@_node
class Wait(_Node):
    """`wait 5 s`."""

    duration: Expr
    loc: Loc


@_node
class WaitUntil(_Node):
    """`wait until table.inner > 1 deg timeout 10 s`: a fault when the timeout elapses first."""

    condition: Expr
    timeout: Expr | None
    loc: Loc


@_node
class Settle(_Node):
    """`settle 5 s`: wait until the table is in position, then dwell."""

    duration: Expr
    loc: Loc


@_node
class Sample(_Node):
    """`sample 60 s as before`: record a window of IMU data under a name."""

    duration: Expr
    name: str | None
    loc: Loc


@_node
class Measure(_Node):
    """Sample before, move, settle, sample after; `repeat` times (the paper's procedure, IV).

    `axes` are the measured axes; the others are reported but not judged. A repeat returns the table
    with the opposite move unless `return_after` is false (the paper steps forward each repeat).
    """

    move: Move
    axes: tuple[str, ...]
    repeat: int
    dwell: Expr | None  # length of each sampling window; default: params.dwell, else 60 s
    settle: Expr | None  # default: params.settle, else the station's settle time
    loc: Loc
    return_after: bool = False
    label: str | None = None
    axes_loc: Loc | None = None
    # an excursion before each repeat that re-centres the dead band's play (engine/approach.py):
    # None = none, True = size and rate from the station, an Expr = the excursion's size (an angle)
    approach: "Expr | bool | None" = None
    # before-after | before-after-back (the drift-cancelling design, docs/dsl.md); None: none given, and
    # the interpreter takes the station's default (engine/core/interpreter.py, `design_of`)
    design: str | None = None
    # an angle over which the repeats' starting points are spread along the step (repeat i of n starts
    # (i − 1)/n of it past the first's pose): on a quantised output the mean difference is then unbiased
    spread: "Expr | None" = None
    # `stop_when_decided: P`: the after window ends at the first of its looks whose verdict is decided at
    # confidence P (the sequential test of engine/model/statistics/sequential.py); None: the whole dwell
    stop_confidence: float | None = None


@_node
class Orientation(_Node):
    """One position of a calibration: a body direction pointing up, or frame angles.

    `up` is the body direction asked to point away from the Earth (`+x up` is (1, 0, 0), `z down`
    (0, 0, -1)); otherwise `targets` are absolute frame angles (frames not named at 0).
    """

    text: str
    loc: Loc
    up: tuple[float, float, float] | None = None
    targets: tuple[FrameTarget, ...] = ()


@_node
class Calibrate(_Node):
    """Visit a scheme of orientations, settle and average over a dwell at each; fit the model.

    `scheme` is `tumble` (count 6, 12 or 24), `dividing` (count points of `frame` over a turn, the
    other frames where they stand) or `positions` (the `positions` list). `fit` names the parameter
    groups of engine/model/calibration_fit.py (bias, scale_factor, misalignment, k2). docs/calibration.md.
    """

    scheme: str
    count: int
    frame: str | None
    positions: tuple[Orientation, ...]
    fit: tuple[str, ...]
    dwell: Expr | None
    settle: Expr | None
    loc: Loc
    label: str | None = None
    fit_loc: Loc | None = None
    scheme_loc: Loc | None = None


@_node
class SetVar(_Node):
    name: str
    value: Expr
    loc: Loc


@_node
class Log(_Node):
    """`log "pose reached: {table.middle}"`: message parts are text and expressions."""

    parts: tuple[str | Expr, ...]
    loc: Loc


@_node
class Check(_Node):
    """`assert expr` (aborts the run when false) or `expect expr` (recorded; `tiltlab test` reports it)."""

    condition: Expr
    hard: bool
    loc: Loc
    message: str | None = None


@_node
class Repeat(_Node):
    count: Expr
    body: tuple["Stmt", ...]
    loc: Loc


@_node
class For(_Node):
    var: str
    values: Expr  # a ListExpr, or an expression that evaluates to a list
    body: tuple["Stmt", ...]
    loc: Loc


@_node
class If(_Node):
    condition: Expr
    then: tuple["Stmt", ...]
    otherwise: tuple["Stmt", ...]
    loc: Loc


Stmt = (Move | Home | StartImu | StopImu | Rotate | StopFrame | Wait | WaitUntil | Settle | Sample | Measure | SetVar | Log
        | Check | Repeat | For | If | Calibrate)


@_node
class Step(_Node):
    """A top-level entry of `steps:`, the unit of progress, journal boundaries and resume."""

    index: int  # 1-based, as the paper numbers its steps
    stmt: Stmt
    text: str  # the source text of the statement, for progress lines and reports
    loc: Loc
    name: str | None = None  # an optional `name:` given in the file


@_node
class PoseTarget(_Node):
    """A parameter given by what it must produce (docs/dsl.md, "Poses by target"): the angle of `frame`
    at which the small `move` gives `target_g` on `axis`, the other frames at `at_rad`; of the angles
    that do, the one nearest `near_rad`. A move's angle is rad, or `$name` of an angle parameter.
    Solved on the station's chain when a check or a run starts (engine/model/pose_target.py)."""
    frame: str
    move: tuple[tuple[str, float | str], ...]
    axis: str
    target_g: float
    at_rad: tuple[tuple[str, float], ...]
    near_rad: float
    loc: Loc


@_node
class Param(_Node):
    name: str
    value: Quantity | bool | str | PoseTarget
    loc: Loc


@_node
class Procedure(_Node):
    name: str
    title: str
    file: str
    station: str | None  # path as written, relative to the procedure file
    params: tuple[Param, ...]
    interlocks: tuple[Expr, ...]
    steps: tuple[Step, ...]
    source: str = field(default="", repr=False, compare=False)
    description: str = ""
    params_given: tuple[tuple[str, str], ...] = ()  # --param NAME=VALUE, as given (engine/lang/param_override.py)
    spec_resolution_g: tuple[tuple[str, float], ...] = ()  # spec.resolution: (axis or "*", limit), engine/lang/spec.py
    on_unit_fault: str = "stop"  # stop | continue: a failing unit of an `imus:` station (engine/core/run/other_units.py)

    def param(self, name: str) -> Param | None:
        return next((p for p in self.params if p.name == name), None)


compile_inits(_PENDING)
_PENDING = None
