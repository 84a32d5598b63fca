"""The procedure language: YAML for structure, one lark statement per string (engine/lang/procedure.lark).

`load_procedure(path)` / `parse_procedure(text, file)` turn a procedure file into an `ir.Procedure`
or raise `DiagnosticError` with every problem found at file:line:col (inside statement strings too)
and nothing else. This module reads the file's YAML structure (top keys, params, interlocks, steps
and blocks); each string in it is parsed by engine/lang/statement_parser.py, a `calibrate:` block by
engine/lang/calibrate_block.py. Names are resolved while parsing (frames, axes, signals, functions,
units); the meaning of the program (dimensions of computed values, limits, the model) is the
checker's job (engine/core/check/checker.py).
The language reference is docs/dsl.md; the error codes are in docs/checking.md.
"""

from __future__ import annotations

import math
from pathlib import Path

from tiltlab.engine.base import gcpause
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.calibrate_block import CALIBRATE_KEYS, parse_calibrate
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc, error
from tiltlab.engine.lang.pose_target import read_pose_target
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.lang.spec import read_spec
from tiltlab.engine.lang.source_yaml import (
    MAX_FILE_BYTES,
    Span,
    YMap,
    YSeq,
    load_text,
    read_source,
    yaml_kind,
)
from tiltlab.engine.lang.statement_parser import (
    TreeBuilder,
    Where,
    expect_literal,
    first_word_pos,
    parse_expression,
    parse_statement,
    parse_tree,
    source_text,
)

FORMAT_VERSION = 1
TOP_KEYS = ("tiltlab", "procedure", "title", "description", "station", "params", "spec", "interlocks",
            "on_unit_fault", "steps")
# what a run does when one unit of a station with several (`imus:`) fails: the run stops and goes to
# the safe state (`stop`, as on a single-unit station), or only that unit's record ends (`continue`)
UNIT_FAULT_CHOICES = ("stop", "continue")
MEASURE_KEYS = ("measure", "axes", "repeat", "dwell", "settle", "return", "label", "name", "approach", "design",
              "spread", "stop_when_decided")
DESIGNS = ("before-after", "before-after-back")
BLOCK_KEYS = {"repeat": ("repeat", "steps", "name"), "for": ("for", "steps", "name"),
              "if": ("if", "then", "else", "name"), "do": ("do", "name")}
# Parameters whose meaning the checker and the runtime share (engine/core/interpreter.py reads them).
PARAM_DIMS = {"dwell": u.TIME, "settle": u.TIME, "bound": u.ACCELERATION, "step": u.ANGLE}
MAX_NESTING = 32
MAX_NAME_CHARS = 100  # the procedure's name is part of its run folder's name (at most 255 bytes)


# ---------------------------------------------------------------- YAML structure -> IR

class _Reader:
    def __init__(self, file: str, source: str):
        self.file = file
        self.source = source
        self.errors: list[Diagnostic] = []

    def collect(self, fn, *args):
        """Run one parse step; on error, remember its diagnostics and carry on with the next."""
        try:
            return fn(*args)
        except DiagnosticError as e:
            self.errors.extend(e.diagnostics)
            return None

    # scalars given as YAML values: text to parse, or a YAML number/bool standing for itself
    def expr_value(self, value, span: Span, what: str, dim: u.Dim | None = None) -> ir.Expr:
        if isinstance(value, bool):
            return ir.Bool(value, span.loc)
        if isinstance(value, (int, float)):
            number = _finite(value)
            if number is None:
                raise error(span.loc, "E405" if what == "repeat" else "E109",
                            f"{what}: {_short(value)} is not a finite number",
                            "a repeat count is a whole number, e.g. 3" if what == "repeat" else None)
            return ir.Num(number, u.DIMENSIONLESS, span.loc, "")
        if isinstance(value, str):
            if not value.strip():
                raise error(span.loc, "E108", f"{what}: empty expression")
            return parse_expression(value, span, dim)
        raise error(span.loc, "E108", f"{what}: expected an expression, got {yaml_kind(value)}")

    def statement_list(self, seq, span: Span, where: str, depth: int) -> tuple[ir.Stmt, ...]:
        if seq is None:
            raise error(span.loc, "E108", f"{where}: expected a list of steps, got nothing",
                        "write `- move …` items under it")
        if not isinstance(seq, YSeq):
            raise error(span.loc, "E108", f"{where}: expected a list of steps, got {yaml_kind(seq)}",
                        "write `- move …` items under it")
        out = []
        for i, item in enumerate(seq):
            stmt = self.collect(self.step_item, item, seq.item_span(i), depth)
            if stmt is not None:
                out.append(stmt[0])
        return tuple(out)

    def step_item(self, item, span: Span, depth: int) -> tuple[ir.Stmt, str, str | None]:
        """(statement, source text, name) of one item of a `steps:` list."""
        if depth > MAX_NESTING:
            raise error(span.loc, "E115", f"blocks nested more than {MAX_NESTING} deep")
        if isinstance(item, str):
            if not item.strip():
                raise error(span.loc, "E105", "empty statement")
            return parse_statement(item, span), item.strip(), None
        if isinstance(item, YMap):
            return self.block(item, span, depth)
        if item is None:
            raise error(span.loc, "E105", "empty step", "write a statement after '- '")
        raise error(span.loc, "E105", f"a step is a statement or a block, not {yaml_kind(item)} ({item!r})",
                    "statements are text such as `move inner to 0 deg`")

    def check_keys(self, m: YMap, allowed, what: str) -> None:
        for key in m:
            if key not in allowed:
                raise error(m.key_loc(key), "E102", f"{what}: unknown key {key!r}",
                            u.suggest(str(key), allowed) or "keys: " + ", ".join(allowed), len(str(key)))

    def block(self, m: YMap, span: Span, depth: int):
        kinds = [k for k in ("measure", "calibrate", "repeat", "for", "if", "do") if k in m]
        name = None
        if "name" in m:
            name = m["name"]
            if not isinstance(name, str):
                raise error(m.value_loc("name"), "E108", f"name: expected text, got {yaml_kind(name)}")
        if not kinds:
            first = next(iter(m), None)
            if first is None:
                raise error(span.loc, "E105", "empty step")
            guess = u.suggest(str(first), ("measure", "calibrate", "repeat", "for", "if", "do"))
            raise error(m.key_loc(first), "E105", f"unknown block {first!r}",
                        guess or "blocks are measure:, calibrate:, repeat:, for:, if: (or do: for a named statement)",
                        len(str(first)))
        if "measure" in m and len(kinds) > 1 and kinds[1] == "repeat":
            kinds = ["measure"]  # `repeat:` is a key of measure
        if len(kinds) > 1:
            raise error(m.key_loc(kinds[1]), "E102", f"one step cannot be both {kinds[0]!r} and {kinds[1]!r}",
                        "split it into two list items")
        kind = kinds[0]
        head_loc = m.key_loc(kind)
        text = f"{kind}: {m[kind]}" if not isinstance(m[kind], (dict, list)) else kind
        if kind == "measure":
            self.check_keys(m, MEASURE_KEYS, "measure")
            return self.measure(m, head_loc), text, name
        if kind == "calibrate":  # engine/lang/calibrate_block.py: the scheme, its positions and the fitted groups
            self.check_keys(m, CALIBRATE_KEYS, "calibrate")
            return parse_calibrate(self, m, head_loc), text, name
        self.check_keys(m, BLOCK_KEYS[kind], kind)
        if kind == "do":
            value = m["do"]
            if not isinstance(value, str):
                raise error(m.value_loc("do"), "E108", f"do: expected a statement, got {yaml_kind(value)}")
            return parse_statement(value, m.value_span("do")), value.strip(), name
        if kind == "repeat":
            count = self.expr_value(m["repeat"], m.value_span("repeat"), "repeat")
            body = self.body(m, "steps", depth)
            return ir.Repeat(count, body, head_loc), text, name
        if kind == "for":
            header = m["for"]
            if not isinstance(header, str):
                raise error(m.value_loc("for"), "E108", "for: expected `NAME in [v1, v2, …]`",
                            "e.g. `for: a in [1 arcsec, 2 arcsec]`")
            where = Where(m.value_span("for"), header)
            tree = parse_tree(header, where, "for_header")
            var_tok, _in, values = tree.children
            var = str(var_tok)
            if var in FRAMES or var in ("imu", "table", "clock"):
                raise error(where(var_tok.start_pos), "E113", f"{var!r} is a reserved name and cannot be a loop variable")
            values_expr = TreeBuilder(where).expr(values)
            body = self.body(m, "steps", depth)
            return ir.For(var, values_expr, body, head_loc), text, name
        if kind == "if":
            cond = self.expr_value(m["if"], m.value_span("if"), "if")
            if "then" not in m:
                raise error(head_loc, "E103", "if: missing 'then:' (the steps to run when the condition holds)")
            then = self.body(m, "then", depth)
            otherwise = self.body(m, "else", depth) if "else" in m else ()
            return ir.If(cond, then, otherwise, head_loc), text, name
        raise AssertionError(kind)

    def body(self, m: YMap, key: str, depth: int) -> tuple[ir.Stmt, ...]:
        if key not in m:
            raise error(m.span.loc, "E103", f"missing '{key}:' (the list of steps of this block)")
        return self.statement_list(m[key], m.value_span(key), key, depth + 1)

    def measure(self, m: YMap, loc: Loc) -> ir.Measure:
        value = m["measure"]
        span = m.value_span("measure")
        if not isinstance(value, str) or not value.strip():
            raise error(span.loc, "E108", "measure: expected a move such as `step inner by $step, middle by $step`")
        where = Where(span, value)
        tree = parse_tree(value, where, "measure_move")
        b = TreeBuilder(where)
        move = b.move(tree, where(first_word_pos(value)))
        for t in move.targets:
            if not t.relative:
                raise error(t.loc, "E117", f"measure: {t.frame} 'to' an angle; a measurement moves BY a small step",
                            f"write `{t.frame} by $step`, and reach the pose with a `move … to …` step before")
        if "axes" not in m:
            raise error(loc, "E103", "measure: missing 'axes:' (the axes this measurement judges)", "e.g. axes: [x, y]")
        axes_raw = m["axes"]
        axes_span = m.value_span("axes")
        if isinstance(axes_raw, str):
            axes_list, spans = [a.strip() for a in axes_raw.split(",")], None
        elif isinstance(axes_raw, YSeq):
            axes_list, spans = list(axes_raw), axes_raw
        else:
            raise error(axes_span.loc, "E108", f"axes: expected a list such as [x, y], got {yaml_kind(axes_raw)}")
        if not axes_list:
            raise error(axes_span.loc, "E107", "axes: the list is empty", "name at least one axis: x, y or z")
        axes: list[str] = []
        for i, a in enumerate(axes_list):
            aloc = spans.item_loc(i) if spans is not None else axes_span.loc
            if not isinstance(a, str) or a not in AXES:
                raise error(aloc, "E107", f"unknown axis {a!r}; axes are x, y, z", u.suggest(str(a), AXES))
            if a in axes:
                raise error(aloc, "E107", f"axis {a} is listed twice")
            axes.append(a)
        repeat = 1
        if "repeat" in m:
            r = m["repeat"]
            if isinstance(r, float) and not math.isfinite(r):
                raise error(m.value_loc("repeat"), "E405", f"measure repeat: {r} is not a count",
                            "a repeat count is a whole number, e.g. 3")
            if isinstance(r, bool) or not isinstance(r, int):
                raise error(m.value_loc("repeat"), "E114", f"measure repeat: expected a whole number, got {r!r}")
            if r < 1:
                raise error(m.value_loc("repeat"), "E114", f"measure repeat: {r} is not a positive count")
            repeat = r
        dwell = self.time_key(m, "dwell")
        settle = self.time_key(m, "settle")
        return_after = False
        if "return" in m:
            if not isinstance(m["return"], bool):
                raise error(m.value_loc("return"), "E108", "return: expected true or false")
            return_after = m["return"]
        label = self.label(m)
        approach = self._approach(m)
        design = None
        if "design" in m:
            d = m["design"]
            if d not in DESIGNS:
                raise error(m.value_loc("design"), "E108", f"design: expected one of {', '.join(DESIGNS)}, got {d!r}",
                            u.suggest(str(d), DESIGNS))
            design = d
            if design == "before-after-back" and return_after:
                raise error(m.value_loc("return"), "E121", "return: the before-after-back design already ends at "
                            "the pose it started from", "leave out `return: true`")
        spread = self._spread(m, repeat, design)
        return ir.Measure(move, tuple(axes), repeat, dwell, settle, loc, return_after, label, axes_span.loc,
                          approach, design, spread, self._stop_confidence(m, design))

    def _stop_confidence(self, m: YMap, design: str) -> float | None:
        """`stop_when_decided: P`, a confidence in [0.5, 1) (docs/dsl.md); the sequential test looks into
        the after window, so the before-after-back design (whose back window weighs on the estimate) has none."""
        if "stop_when_decided" not in m:
            return None
        loc = m.value_loc("stop_when_decided")
        v = m["stop_when_decided"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.5 <= v < 1.0):
            raise error(loc, "E128", f"stop_when_decided: expected a confidence between 0.5 and 1, got {v!r}",
                        "e.g. `stop_when_decided: 0.999`: each wrong verdict then has a probability of at most 0.001")
        if design == "before-after-back":
            raise error(loc, "E128", "stop_when_decided: the before-after-back design's back window follows the "
                        "after window, which cannot end early", "leave it out, or use the before-after design")
        return float(v)

    def _spread(self, m: YMap, repeat: int, design: str):
        """`spread: ANGLE`: the repeats' starting points spread over it (docs/dsl.md); it needs repeats
        to spread, and the before-after-back design's repeats start where the last one's back window was."""
        if "spread" not in m:
            return None
        loc = m.value_loc("spread")
        if repeat < 2:
            raise error(loc, "E127", "spread needs repeats: with one repeat there is no starting point to spread",
                        "`repeat: 5` (or more) with the spread")
        if design == "before-after-back":
            raise error(loc, "E127", "spread: the before-after-back design starts each repeat where the last one's "
                        "back window was", "leave out the spread, or use the before-after design")
        expr = self.expr_value(m["spread"], m.value_span("spread"), "spread", u.ANGLE)
        expect_literal(expr, u.ANGLE, "spread")
        return expr

    def _approach(self, m: YMap):
        """`approach: true|false` or `approach: ANGLE` (the excursion's size)."""
        if "approach" not in m:
            return None
        v = m["approach"]
        if isinstance(v, bool):
            return True if v else None
        if not isinstance(v, str):
            raise error(m.value_loc("approach"), "E108", "approach: expected true, false or an angle such as 0.5 deg")
        return self.expr_value(v, m.value_span("approach"), "approach", u.ANGLE)

    def label(self, m: YMap) -> str | None:
        """A block's `label:` (text), None without one."""
        if "label" not in m:
            return None
        if not isinstance(m["label"], str):
            raise error(m.value_loc("label"), "E108", "label: expected text")
        return m["label"]

    def time_key(self, m: YMap, key: str) -> ir.Expr | None:
        if key not in m:
            return None
        expr = self.expr_value(m[key], m.value_span(key), key, u.TIME)
        expect_literal(expr, u.TIME, key)
        return expr

    # top level
    def params(self, raw, span: Span) -> tuple[ir.Param, ...]:
        if raw is None:
            return ()
        if not isinstance(raw, YMap):
            raise error(span.loc, "E108", f"params: expected a mapping such as {{step: 2 arcsec}}, got {yaml_kind(raw)}")
        out = []
        for key, value in raw.items():
            kloc = raw.key_loc(key)
            if not isinstance(key, str) or not key.isidentifier():
                self.errors.append(Diagnostic.at(kloc, "error", "E113", f"params: {key!r} is not a valid parameter name",
                                                 "names are letters, digits and _, starting with a letter"))
                continue
            p = self.collect(self.param, key, value, raw.value_span(key), kloc)
            if p is not None:
                out.append(p)
        return tuple(out)

    def param(self, key: str, value, vspan: Span, kloc: Loc) -> ir.Param:
        if isinstance(value, bool):
            pv: u.Quantity | bool | str = value
        elif isinstance(value, (int, float)):
            number = _finite(value)
            if number is None:
                raise error(vspan.loc, "E109", f"params.{key}: {_short(value)} is not a finite number")
            pv = u.Quantity(number)
        elif isinstance(value, str) and vspan.style in ("'", '"'):
            pv = value  # quoted: text
        elif isinstance(value, str):
            try:
                pv = u.parse_quantity(value, what=f"params.{key}", likely=PARAM_DIMS.get(key))
            except u.UnitError as e:
                raise error(vspan.at_offset(e.offset, value), "E109", str(e), e.hint or
                            "a parameter is a quantity such as 2 arcsec; quote it to make it text",
                            e.length or 1) from None
        elif isinstance(value, YMap) and key not in PARAM_DIMS:  # a pose by what it must produce
            return ir.Param(key, read_pose_target(key, value, vspan), kloc)
        elif isinstance(value, YSeq):  # a staircase is the obvious wish; the list belongs in the loop
            raise error(vspan.loc, "E108", f"params.{key}: a parameter cannot be a list; write the list in the "
                        f"`for:` itself", "e.g. `for: s in [1 arcsec, 3 arcsec]` (a parameter is a quantity, "
                        "a number, true/false or quoted text)")
        else:
            raise error(vspan.loc, "E108", f"params.{key}: expected a quantity, got {yaml_kind(value)}")
        if key in PARAM_DIMS and isinstance(pv, u.Quantity) and pv.dim != PARAM_DIMS[key]:
            dim = PARAM_DIMS[key]
            if pv.dim == u.DIMENSIONLESS and not pv.unit:
                raise error(vspan.loc, "E110", f"params.{key}: missing unit; expected {u.dim_name(dim)}",
                            f"write e.g. {key}: {u.EXAMPLE_UNIT.get(dim, '')}")
            raise error(vspan.loc, "E111", f"params.{key}: expected {u.dim_name(dim)}, got {u.dim_name(pv.dim)}",
                        f"write e.g. {key}: {u.EXAMPLE_UNIT.get(dim, '')}")
        if key in PARAM_DIMS and not isinstance(pv, u.Quantity):
            raise error(vspan.loc, "E111", f"params.{key}: expected {u.dim_name(PARAM_DIMS[key])}, got {yaml_kind(value)}")
        if key in ("dwell", "bound", "step") and isinstance(pv, u.Quantity) and pv.value <= 0:
            raise error(vspan.loc, "E119", f"params.{key} must be positive")
        if key == "settle" and isinstance(pv, u.Quantity) and pv.value < 0:
            raise error(vspan.loc, "E119", "params.settle must not be negative")
        return ir.Param(key, pv, kloc)

    def interlocks(self, raw, span: Span) -> tuple[ir.Expr, ...]:
        if raw is None:
            return ()
        if isinstance(raw, str):
            raw_list, spans = [raw], None
        elif isinstance(raw, YSeq):
            raw_list, spans = list(raw), raw
        else:
            raise error(span.loc, "E108", f"interlocks: expected a list of conditions, got {yaml_kind(raw)}")
        out = []
        for i, item in enumerate(raw_list):
            ispan = spans.item_span(i) if spans is not None else span
            e = self.collect(self.expr_value, item, ispan, "interlock")
            if e is not None:
                out.append(e)
        return tuple(out)


def _finite(value) -> float | None:
    """A YAML number as a float, or None when it is not finite (or too large for a float)."""
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def _short(value) -> str:
    text = str(value) if not isinstance(value, int) or value.bit_length() < 200 else "a number of %d digits" % len(str(value))
    return text


def parse_procedure(text: str, file: str = "<procedure>") -> ir.Procedure:
    """Parse a procedure file's text; every error found is raised at once as one DiagnosticError."""
    with source_text(text), gcpause.paused():  # engine/base/gcpause.py: a node per statement, expression and position
        return _parse_procedure(text, file)


def _parse_procedure(text: str, file: str) -> ir.Procedure:
    doc = load_text(text, file)
    if doc is None:
        raise error(Loc(file, 1, 1), "E100", "procedure file is empty",
                    "a procedure starts with `tiltlab: 1`, `procedure: NAME`, `steps:` (see docs/dsl.md)")
    if not isinstance(doc, YMap):
        loc = getattr(doc, "span", Span(file, 1, 1)).loc
        raise error(loc, "E100", f"a procedure file is a YAML mapping, not {yaml_kind(doc)}",
                    "it starts with `tiltlab: 1`, `procedure: NAME`, `steps:` (see docs/dsl.md)")
    if "steps" not in doc and ("table" in doc or "imu" in doc):
        raise error(doc.span.loc, "E100", "this is a station file, not a procedure",
                    "check a procedure (procedures/*.yaml); give the station with --station FILE")
    r = _Reader(file, text)
    for key in doc:
        if key not in TOP_KEYS:
            r.errors.append(Diagnostic.at(doc.key_loc(key), "error", "E102", f"unknown key {key!r}",
                                          u.suggest(str(key), TOP_KEYS) or "keys: " + ", ".join(TOP_KEYS),
                                          len(str(key))))
    top = doc.span.loc
    if "tiltlab" not in doc:
        r.errors.append(Diagnostic.at(top, "error", "E103", "missing 'tiltlab: 1' (the file format version)"))
    elif doc["tiltlab"] != FORMAT_VERSION or isinstance(doc["tiltlab"], bool):
        r.errors.append(Diagnostic.at(doc.value_loc("tiltlab"), "error", "E104",
                                      f"unsupported procedure format version {doc['tiltlab']!r}; this tiltlab reads {FORMAT_VERSION}"))
    name = doc.get("procedure")
    if "procedure" not in doc:
        r.errors.append(Diagnostic.at(top, "error", "E103", "missing 'procedure: NAME'"))
        name = Path(file).stem
    elif not isinstance(name, (str, int)) or isinstance(name, bool) or not str(name).strip():
        r.errors.append(Diagnostic.at(doc.value_loc("procedure"), "error", "E108", "procedure: expected a name"))
        name = Path(file).stem
    elif len(str(name)) > MAX_NAME_CHARS:
        r.errors.append(Diagnostic.at(doc.value_loc("procedure"), "error", "E122",
                                      f"procedure: the name is {len(str(name)):,} characters long; the limit is "
                                      f"{MAX_NAME_CHARS} (it names the run folders)",
                                      "a short name, e.g. `procedure: xy-resolution`; the long text belongs in title:"))
    name = str(name)
    strings = {}
    for key in ("title", "description", "station"):
        v = doc.get(key)
        if v is not None and not isinstance(v, str):
            r.errors.append(Diagnostic.at(doc.value_loc(key), "error", "E108", f"{key}: expected text, got {yaml_kind(v)}"))
            v = None
        strings[key] = v
    params = r.collect(r.params, doc.get("params"), doc.value_span("params")) or ()
    interlocks = r.collect(r.interlocks, doc.get("interlocks"), doc.value_span("interlocks")) or ()
    spec_g = r.collect(read_spec, doc.get("spec"), doc.value_span("spec")) or ()
    on_unit_fault = doc.get("on_unit_fault", "stop")
    if on_unit_fault not in UNIT_FAULT_CHOICES:
        r.errors.append(Diagnostic.at(doc.value_loc("on_unit_fault"), "error", "E108",
                                      f"on_unit_fault: expected stop or continue, got {on_unit_fault!r}",
                                      "`continue`: a unit that fails ends only its own record (a station with imus:)"))
        on_unit_fault = "stop"
    steps: list[ir.Step] = []
    if "steps" not in doc:
        r.errors.append(Diagnostic.at(top, "error", "E103", "missing 'steps:' (the list of steps)"))
    else:
        seq = doc["steps"]
        sspan = doc.value_span("steps")
        if not isinstance(seq, YSeq) or not seq:
            what = "an empty list" if isinstance(seq, YSeq) else yaml_kind(seq)
            r.errors.append(Diagnostic.at(sspan.loc if seq is not None else doc.key_loc("steps"), "error", "E108",
                                          f"steps: expected a list of steps, got {what}",
                                          "write `- move …` items under it"))
        else:
            for i, item in enumerate(seq):
                got = r.collect(r.step_item, item, seq.item_span(i), 0)
                if got is not None:
                    stmt, stext, sname = got
                    steps.append(ir.Step(i + 1, stmt, stext, seq.item_loc(i), sname))
    if r.errors:
        raise DiagnosticError(r.errors)
    return ir.Procedure(name=name, title=strings["title"] or name, file=file, station=strings["station"],
                        params=tuple(params), interlocks=tuple(interlocks), steps=tuple(steps), source=text,
                        description=strings["description"] or "", spec_resolution_g=spec_g,
                        on_unit_fault=on_unit_fault)


def parse_param_value(name: str, text: str, file: str) -> ir.Param:
    """One parameter's value written as in `params:` (`40 arcsec`), checked by the same rules; the
    diagnostics name `file` (`--param`: engine/lang/param_override.py)."""
    source = f"{name}: {text}\n"
    doc = load_text(source, file)
    if not isinstance(doc, YMap) or name not in doc:
        raise error(Loc(file, 1, 1), "E123", f"--param {name}={text}: expected NAME=VALUE with one value")
    return _Reader(file, source).param(name, doc[name], doc.value_span(name), doc.key_loc(name))


def load_procedure(path: str | Path) -> ir.Procedure:
    """Read and parse a procedure file; raises DiagnosticError (and nothing else) for a bad file.
    A file not named *.yaml or *.yml is not read (E100): a file given by mistake (/etc/shadow, a
    credentials file) must not have a line or a key of it echoed by a diagnostic."""
    _procedure_name(path)
    return _parse_file_text(read_source(path), str(path))


def load_procedure_text(path: str | Path, text: str) -> ir.Procedure:
    """Parse `text` as the procedure file `path` would be read (an editor's unsaved buffer, engine/app/lsp):
    the same name rule, size limit and byte-order mark as load_procedure, without reading the file."""
    _procedure_name(path)
    if len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise error(Loc(str(path), 1, 1), "E002", f"file is over {MAX_FILE_BYTES} bytes, the limit for tiltlab files")
    return _parse_file_text(text.removeprefix("\ufeff"), str(path))


def _procedure_name(path: str | Path) -> None:
    if not str(path).lower().endswith((".yaml", ".yml")):
        raise DiagnosticError(Diagnostic.at(Loc(str(path), 1, 1), "error", "E100",
                                            "not a procedure file: its name does not end in .yaml or .yml (not read)",
                                            "procedures are YAML files, e.g. procedures/paper-triaxial-8step.yaml",
                                            quote=False))


def _parse_file_text(text: str, path: str) -> ir.Procedure:
    try:
        return parse_procedure(text, path)
    except DiagnosticError:
        raise
    except RecursionError:
        raise error(Loc(str(path), 1, 1), "E116", "the file is nested too deeply") from None
