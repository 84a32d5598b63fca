"""The procedure IR: typed, immutable dataclasses that every pass after parsing works on.

The parser (engine/dsl.py, grammar in engine/dsl.lark) turns a procedure YAML file into a
`Procedure`. The checker executes it symbolically; the runtime executes it on a station. Every node
carries the `Loc` of its source in the YAML file (inside statement strings too), so that any later
diagnostic can point at it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .diagnostics import Loc
from .units import Dim, Quantity


# ---------------------------------------------------------------- expressions

@dataclass(frozen=True)
class Num:
    """A literal, already in canonical units: `2 arcsec` is Num(9.696e-6, ANGLE)."""

    value: float
    dim: Dim
    loc: Loc
    unit: str = ""


@dataclass(frozen=True)
class Str:
    value: str
    loc: Loc


@dataclass(frozen=True)
class Bool:
    value: bool
    loc: Loc


@dataclass(frozen=True)
class Name:
    """A parameter (`$step`), a variable (`x`), or a live signal (`table.inner`, `imu.alive`)."""

    name: str
    kind: str  # "param" | "var" | "signal"
    loc: Loc


@dataclass(frozen=True)
class Unary:
    op: str  # "-" | "+" | "not"
    operand: "Expr"
    loc: Loc


@dataclass(frozen=True)
class Binary:
    op: str  # + - * / ^ < <= > >= == != and or
    left: "Expr"
    right: "Expr"
    loc: Loc


@dataclass(frozen=True)
class Call:
    func: str  # sin cos tan asin acos atan atan2 sqrt abs min max round floor ceil
    args: tuple["Expr", ...]
    loc: Loc


@dataclass(frozen=True)
class ListExpr:
    items: tuple["Expr", ...]
    loc: Loc


Expr = Num | Str | Bool | Name | Unary | Binary | Call | ListExpr


# ---------------------------------------------------------------- statements

@dataclass(frozen=True)
class FrameTarget:
    frame: str  # outer | middle | inner
    value: Expr  # an angle
    relative: bool  # `by` (relative) or `to` (absolute)
    loc: Loc


@dataclass(frozen=True)
class Move:
    """`move inner to 0 deg, middle to 90 deg`, `move inner by 2 arcsec`, `step inner by $step`."""

    targets: tuple[FrameTarget, ...]
    loc: Loc
    rate: Expr | None = None  # `at 5 deg/s`: slower than the station's limit
    wait: bool = True  # the step completes when the table is in position


@dataclass(frozen=True)
class Home:
    loc: Loc


@dataclass(frozen=True)
class StartImu:
    loc: Loc


@dataclass(frozen=True)
class StopImu:
    loc: Loc


@dataclass(frozen=True)
class Wait:
    """`wait 5 s`."""

    duration: Expr
    loc: Loc


@dataclass(frozen=True)
class WaitUntil:
    """`wait until table.inner > 1 deg timeout 10 s`: a fault when the timeout elapses first."""

    condition: Expr
    timeout: Expr | None
    loc: Loc


@dataclass(frozen=True)
class Settle:
    """`settle 5 s`: wait until the table is in position, then dwell."""

    duration: Expr
    loc: Loc


@dataclass(frozen=True)
class Sample:
    """`sample 60 s as before`: record a window of IMU data under a name."""

    duration: Expr
    name: str | None
    loc: Loc


@dataclass(frozen=True)
class Measure:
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
    design: str = "before-after"  # | before-after-back (the drift-cancelling design, docs/dsl.md)


@dataclass(frozen=True)
class Orientation:
    """One position of a calibration: a body direction pointing up, or frame angles.

    `up` is the body direction asked to point away from the Earth (`+x up` is (1, 0, 0), `z down`
    (0, 0, -1)); otherwise `targets` are absolute frame angles (frames not named at 0).
    """

    text: str
    loc: Loc
    up: tuple[float, float, float] | None = None
    targets: tuple[FrameTarget, ...] = ()


@dataclass(frozen=True)
class Calibrate:
    """Visit a scheme of orientations, settle and average over a dwell at each; fit the model.

    `scheme` is `tumble` (count 6, 12 or 24), `dividing` (count points of `frame` over a turn, the
    other frames where they stand) or `positions` (the `positions` list). `fit` names the parameter
    groups of engine/calibration.py (bias, scale_factor, misalignment, k2). docs/calibration.md.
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


@dataclass(frozen=True)
class SetVar:
    name: str
    value: Expr
    loc: Loc


@dataclass(frozen=True)
class Log:
    """`log "pose reached: {table.middle}"`: message parts are text and expressions."""

    parts: tuple[str | Expr, ...]
    loc: Loc


@dataclass(frozen=True)
class Check:
    """`assert expr` (aborts the run when false) or `expect expr` (recorded; `tiltlab test` reports it)."""

    condition: Expr
    hard: bool
    loc: Loc
    message: str | None = None


@dataclass(frozen=True)
class Repeat:
    count: Expr
    body: tuple["Stmt", ...]
    loc: Loc


@dataclass(frozen=True)
class For:
    var: str
    values: Expr  # a ListExpr, or an expression that evaluates to a list
    body: tuple["Stmt", ...]
    loc: Loc


@dataclass(frozen=True)
class If:
    condition: Expr
    then: tuple["Stmt", ...]
    otherwise: tuple["Stmt", ...]
    loc: Loc


Stmt = (Move | Home | StartImu | StopImu | Wait | WaitUntil | Settle | Sample | Measure | SetVar | Log
        | Check | Repeat | For | If | Calibrate)


@dataclass(frozen=True)
class Step:
    """A top-level entry of `steps:`, the unit of progress, journal boundaries and resume."""

    index: int  # 1-based, as the paper numbers its steps
    stmt: Stmt
    text: str  # the source text of the statement, for progress lines and reports
    loc: Loc
    name: str | None = None  # an optional `name:` given in the file


@dataclass(frozen=True)
class Param:
    name: str
    value: Quantity | bool | str
    loc: Loc


@dataclass(frozen=True)
class Procedure:
    name: str
    title: str
    file: str
    station: str | None  # path as written, relative to the procedure file
    params: tuple[Param, ...]
    interlocks: tuple[Expr, ...]
    steps: tuple[Step, ...]
    source: str = field(default="", repr=False, compare=False)
    description: str = ""

    def param(self, name: str) -> Param | None:
        return next((p for p in self.params if p.name == name), None)
