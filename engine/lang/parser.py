"""The procedure language: YAML for structure, one lark statement per string (engine/lang/procedure.lark).

`load_procedure(path)` / `parse_procedure(text, file)` turn a procedure file into an `ir.Procedure`
or raise `DiagnosticError` with every problem found at file:line:col (inside statement strings too)
and nothing else. Names are resolved here (frames, axes, signals, functions, units); the meaning of
the program (dimensions of computed values, limits, the model) is the checker's job (engine/core/check/checker.py).
The language reference is docs/dsl.md; the error codes are in docs/checking.md.
"""

from __future__ import annotations

import contextvars
import math
from pathlib import Path

from tiltlab.engine.base import gcpause
from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc
from tiltlab.engine.lang.signals import AXES, FRAMES, SIGNALS  # noqa: F401  (the schema reads parser.FRAMES and AXES)
from tiltlab.engine.lang.source_yaml import MAX_FILE_BYTES, Span, YMap, YSeq, load_text, read_source

FORMAT_VERSION = 1
STATEMENTS = ("move", "step", "home", "start imu", "stop imu", "wait", "wait until", "settle", "sample",
              "set", "log", "assert", "expect", "measure", "repeat", "for", "if", "calibrate")
TOP_KEYS = ("tiltlab", "procedure", "title", "description", "station", "params", "interlocks", "steps")
MEASURE_KEYS = ("measure", "axes", "repeat", "dwell", "settle", "return", "label", "name", "approach", "design")
DESIGNS = ("before-after", "before-after-back")
BLOCK_KEYS = {"repeat": ("repeat", "steps", "name"), "for": ("for", "steps", "name"),
              "if": ("if", "then", "else", "name"), "do": ("do", "name")}
# Parameters whose meaning the checker and the runtime share (engine/core/interpreter.py reads them).
PARAM_DIMS = {"dwell": u.TIME, "settle": u.TIME, "bound": u.ACCELERATION, "step": u.ANGLE}
MAX_NESTING = 32
MAX_STATEMENT_CHARS = 10_000
MAX_NAME_CHARS = 100  # the procedure's name is part of its run folder's name (at most 255 bytes)

_GRAMMAR = Path(__file__).with_name("procedure.lark")
_STARTS = ["statement", "measure_move", "for_header", "expr", "scheme", "orientation"]
_parser = None


def _lark():
    """The LALR parser, built once per process from the analysis cached in the user's cache folder
    (docs/decisions.md, "The parser's cache"): building it from the grammar would be a large share
    of `tiltlab check`'s start-up."""
    global _parser
    if _parser is None:
        from lark import Lark

        grammar = _GRAMMAR.read_text(encoding="utf-8")
        _parser = Lark(grammar, parser="lalr", start=_STARTS, cache=parser_cache_file(grammar) or False,
                       maybe_placeholders=True)
    return _parser


def parser_cache_file(grammar: str) -> str | None:
    """Where lark keeps the parser's tables: $XDG_CACHE_HOME/tiltlab (else ~/.cache/tiltlab), one file
    per grammar, lark and Python version. None (build it in memory every time) when that folder cannot
    be made or written: a read-only home must not stop a check.

    Not lark's own `cache=True`: that is a pickle at a name anyone can predict in the shared temporary
    folder, which another user could plant; this folder is the user's own. lark checks the grammar's
    hash stored inside the file, and rebuilds (and rewrites) a file that is stale or damaged."""
    import hashlib
    import os
    import sys

    from lark import __version__ as lark_version

    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "tiltlab")
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
    except OSError:
        return None
    if not os.access(folder, os.W_OK | os.X_OK):
        return None
    digest = hashlib.sha256(grammar.encode("utf-8")).hexdigest()[:16]
    return os.path.join(folder, f"dsl-{digest}-lark{lark_version}-py{sys.version_info[0]}{sys.version_info[1]}.cache")


# ---------------------------------------------------------------- positions

# the text of the file being parsed, for positions inside plain scalars written over several lines
_SOURCE: contextvars.ContextVar[str | None] = contextvars.ContextVar("tiltlab_dsl_source", default=None)


class _Where:
    """Maps an offset inside one YAML string to a Loc in the file."""

    __slots__ = ("span", "text", "base", "file", "line", "column")

    def __init__(self, span: Span, text: str, base: int = 0):
        self.span, self.text, self.base = span, text, base
        # one line of a plain or quoted scalar (most statements): a column per offset, as at_offset
        # computes it, without its tests on every token
        self.line = 0
        style = span.style
        if style not in ("|", ">") and "\n" not in text and not (style is None and span.end_line > span.line):
            self.file, self.line = span.file, span.line
            self.column = span.column + (1 if style in ("'", '"') else 0) + base

    def __call__(self, offset: int) -> Loc:
        if self.line:
            return Loc(self.file, self.line, self.column + offset)
        span = self.span
        if span.style is None and span.end_line > span.line:
            source = _SOURCE.get()
            if source is not None:
                return _folded_loc(source, span, self.text, self.base + offset)
        return span.at_offset(self.base + offset, self.text)


def _folded_loc(source: str, span: Span, value: str, offset: int) -> Loc:
    """A plain scalar written over several lines reaches us folded (line break + indentation become
    one space): walk the source beside the value to find where character `offset` was written."""
    lines = _lines(source)
    line, col = span.line - 1, span.column - 1
    for i, ch in enumerate(value[: offset + 1]):
        while line < len(lines):
            text = lines[line]
            if col >= len(text):
                line, col = line + 1, 0
                continue
            if text[col] == ch or text[col] not in " \t":
                break
            col += 1
        if i == offset or line >= len(lines):
            break
        col += 1
    return Loc(span.file, min(line, len(lines) - 1) + 1, col + 1)


_split: tuple[str, list[str]] = ("", [""])


def _lines(source: str) -> list[str]:
    """The source's lines, split once per file (not once per position asked for: a file of many
    folded scalars would take time quadratic in its length)."""
    global _split
    if _split[0] is not source:
        _split = (source, source.split("\n"))
    return _split[1]


def _err(loc: Loc, code: str, message: str, hint: str | None = None, length: int = 1) -> DiagnosticError:
    return DiagnosticError(Diagnostic.at(loc, "error", code, message, hint, length))


# ---------------------------------------------------------------- tree -> IR

class _Builder:
    """Turns lark trees into IR nodes (a hand-written walk: faster than a Transformer, and it keeps
    each node's Loc at the token that matters for a caret: the operator, the function name…)."""

    def __init__(self, where: _Where):
        self.where = where
        if where.line:  # one line: the column is an offset away (_Where's fast case, without its call)
            file, line, column = where.file, where.line, where.column
            self.loc = lambda tok: Loc(file, line, column + tok.start_pos)

    def loc(self, tok) -> Loc:
        return self.where(tok.start_pos)

    # expressions
    def expr(self, t, dim: u.Dim | None = None) -> ir.Expr:
        """The IR of expression tree t. `dim`: the dimension its place takes (a move's angle, a wait's
        time), for the "did you mean" of a literal there with an unknown unit (`move inner by 10 asec`:
        'arcsec', not 'sec'); a sign keeps it, any other operation drops it."""
        try:
            kind = t.data
        except AttributeError:  # a bare Token (?-rules inline single children): the grammar's bug
            raise AssertionError(f"unexpected token {t!r}") from None
        c = t.children
        if kind == "num":
            return self.quantity(c[0], dim)
        if kind == "string":
            return ir.Str(_unquote(c[0], self.loc(c[0])), self.loc(c[0]))
        if kind == "true":
            return ir.Bool(True, self.loc(c[0]))
        if kind == "false":
            return ir.Bool(False, self.loc(c[0]))
        if kind == "param":
            return ir.Name(str(c[0])[1:], "param", self.loc(c[0]))
        if kind == "signal":
            name = str(c[0])
            if name not in SIGNALS:
                raise _err(self.loc(c[0]), "E303", f"unknown signal {name!r}",
                           u.suggest(name, SIGNALS) or "signals: " + ", ".join(SIGNALS), len(name))
            return ir.Name(name, "signal", self.loc(c[0]))
        if kind == "var":
            name = str(c[0])
            if name in FRAMES or name in ("imu", "table", "clock"):
                hint = f"the live angle is table.{name}" if name in FRAMES else f"signals of {name}: " + ", ".join(
                    s for s in SIGNALS if s.startswith(name + "."))
                raise _err(self.loc(c[0]), "E302", f"{name!r} is not a value here", hint, len(name))
            return ir.Name(name, "var", self.loc(c[0]))
        if kind == "call":
            fname = str(c[0])
            from tiltlab.engine.lang.expressions import FUNCTIONS

            if fname not in FUNCTIONS:
                raise _err(self.loc(c[0]), "E307", f"unknown function {fname!r}",
                           u.suggest(fname, FUNCTIONS) or "functions: " + ", ".join(FUNCTIONS), len(fname))
            args = tuple(self.expr(a) for a in c[2:] if a is not None)
            return ir.Call(fname, args, self.loc(c[0]))
        if kind == "list":
            return ir.ListExpr(tuple(self.expr(a) for a in c[1:] if a is not None), self.loc(c[0]))
        if kind == "binop":
            left, op, right = c
            return ir.Binary("^" if op == "**" else str(op), self.expr(left), self.expr(right), self.loc(op))
        if kind == "unop":
            op, operand = c
            return ir.Unary(str(op), self.expr(operand, dim if str(op) in "+-" else None), self.loc(op))
        raise AssertionError(f"unknown expression rule {kind}")

    def quantity(self, tok, dim: u.Dim | None = None) -> ir.Num:
        text = str(tok)
        loc = self.loc(tok)
        try:
            q = _quantities.get(text)
            if q is None:
                q = u.parse_quantity(text, what="quantity", likely=dim)
                if len(_quantities) < _TREE_CACHE:
                    _quantities[text] = q
        except u.UnitError as e:
            msg = str(e).removeprefix("quantity: ")
            raise _err(self.where(tok.start_pos + e.offset), "E109", msg, e.hint,
                       e.length or max(1, len(text) - e.offset)) from None
        if not math.isfinite(q.value):
            raise _err(loc, "E109", f"{text} is not a finite number", length=len(text))
        return ir.Num(q.value, q.dim, loc, q.unit)

    # statements
    def targets(self, t) -> tuple[ir.FrameTarget, ...]:
        out = []
        seen: dict[str, Loc] = {}
        for target in t.children:
            name_tok, direction, value = target.children
            frame = str(name_tok)
            loc = self.loc(name_tok)
            if frame not in FRAMES:
                raise _err(loc, "E106", f"unknown frame {frame!r}; frames are outer, middle, inner",
                           u.suggest(frame, FRAMES), len(frame))
            if frame in seen:
                raise _err(loc, "E106", f"frame {frame} is given twice in one move",
                           f"first at column {seen[frame].column}", len(frame))
            seen[frame] = loc
            expr = self.expr(value, u.ANGLE)
            _expect_literal(expr, u.ANGLE, f"{frame} {direction}")
            out.append(ir.FrameTarget(frame, expr, str(direction) == "by", loc))
        return tuple(out)

    def move(self, t, loc: Loc) -> ir.Move:
        rate = None
        wait = True
        targets = ()
        for c in t.children:
            if c is None:
                continue
            if getattr(c, "data", None) == "targets":
                targets = self.targets(c)
            elif getattr(c, "data", None) == "rate":
                rate = self.expr(c.children[1], u.ANGULAR_RATE)
                _expect_literal(rate, u.ANGULAR_RATE, "at")
            elif getattr(c, "type", None) == "NOWAIT":
                wait = False
        return ir.Move(targets, loc, rate, wait)

    def statement(self, t) -> ir.Stmt:
        if t.data == "statement":
            t = t.children[0]
        kind = t.data
        c = [x for x in t.children]
        loc = self.loc(c[0])
        if kind == "move":
            return self.move(t, loc)
        if kind == "home":
            return ir.Home(loc)
        if kind == "start_imu":
            return ir.StartImu(loc)
        if kind == "stop_imu":
            return ir.StopImu(loc)
        if kind == "wait":
            d = self.expr(c[1], u.TIME)
            _expect_literal(d, u.TIME, "wait")
            return ir.Wait(d, loc)
        if kind == "wait_until":
            cond = self.expr(c[2])
            timeout = self.expr(c[4], u.TIME) if len(c) > 4 and c[4] is not None else None
            if timeout is not None:
                _expect_literal(timeout, u.TIME, "timeout")
            return ir.WaitUntil(cond, timeout, loc)
        if kind == "settle":
            d = self.expr(c[1], u.TIME)
            _expect_literal(d, u.TIME, "settle")
            return ir.Settle(d, loc)
        if kind == "sample":
            d = self.expr(c[1], u.TIME)
            _expect_literal(d, u.TIME, "sample")
            name = str(c[3]) if len(c) > 3 and c[3] is not None else None
            return ir.Sample(d, name, loc)
        if kind == "set_var":
            name_tok = c[1]
            name = str(name_tok)
            if name in FRAMES or name in ("imu", "table", "clock", "true", "false"):
                raise _err(self.loc(name_tok), "E113", f"{name!r} is a reserved name and cannot be a variable",
                           length=len(name))
            return ir.SetVar(name, self.expr(c[2]), loc)
        if kind == "log":
            return ir.Log(self.log_parts(c[1]), loc)
        if kind in ("assert_", "expect_"):
            message = None
            if len(c) > 2 and c[2] is not None:
                message = _unquote(c[2], self.loc(c[2]))
            return ir.Check(self.expr(c[1]), kind == "assert_", loc, message)
        raise AssertionError(f"unknown statement rule {kind}")

    def log_parts(self, tok) -> tuple[str | ir.Expr, ...]:
        """`"pose {table.middle} at {clock.t}"`: text and expressions; `{{` and `}}` are braces."""
        raw = str(tok)
        body = raw[1:-1]
        base = tok.start_pos + 1
        parts: list[str | ir.Expr] = []
        text = []
        i = 0
        while i < len(body):
            ch = body[i]
            if ch == "{" and body.startswith("{{", i):
                text.append("{")
                i += 2
            elif ch == "}" and body.startswith("}}", i):
                text.append("}")
                i += 2
            elif ch == "{":
                end = body.find("}", i + 1)
                if end < 0:
                    raise _err(self.where(base + i), "E118", "'{' without a closing '}' in log text",
                               "write {{ for a literal brace")
                inner = body[i + 1:end]
                if not inner.strip():
                    raise _err(self.where(base + i), "E118", "empty {} in log text", "put an expression inside, e.g. {table.inner}")
                if text:
                    parts.append("".join(text))
                    text = []
                sub = _Where(self.where.span, self.where.text, self.where.base + base + i + 1)
                parts.append(_parse_expr_text(inner, sub))
                i = end + 1
            elif ch == "}":
                raise _err(self.where(base + i), "E118", "'}' without an opening '{' in log text",
                           "write }} for a literal brace")
            elif ch == "\\" and i + 1 < len(body):
                text.append({"n": "\n", "t": "\t"}.get(body[i + 1], body[i + 1]))
                i += 2
            else:
                text.append(ch)
                i += 1
        if text:
            parts.append("".join(text))
        return tuple(parts)


def _unquote(tok, loc: Loc) -> str:
    raw = str(tok)[1:-1]
    if "\\" not in raw:
        return raw
    out, i = [], 0
    while i < len(raw):
        if raw[i] == "\\" and i + 1 < len(raw):
            out.append({"n": "\n", "t": "\t"}.get(raw[i + 1], raw[i + 1]))
            i += 2
        else:
            out.append(raw[i])
            i += 1
    return "".join(out)


def _literal_dim(expr: ir.Expr):
    """The dimension of a literal (`2 arcsec`, `-5 deg`), or None when the checker must evaluate it."""
    if isinstance(expr, ir.Num):
        return expr
    if isinstance(expr, ir.Unary) and expr.op in "+-" and isinstance(expr.operand, ir.Num):
        return expr.operand
    return None


def _expect_literal(expr: ir.Expr, dim, what: str) -> None:
    """A literal of the wrong dimension, or a bare number where a unit is needed, fails at parse time."""
    num = _literal_dim(expr)
    if num is None or num.dim == dim:
        return
    if num.dim == u.DIMENSIONLESS and not num.unit:
        raise _err(num.loc, "E110", f"{what}: missing unit; expected {u.dim_name(dim)}",
                   f"write e.g. {u.EXAMPLE_UNIT.get(dim, '')}")
    raise _err(num.loc, "E111", f"{what}: expected {u.dim_name(dim)}, got {u.dim_name(num.dim)} ({num.unit})",
               f"write e.g. {u.EXAMPLE_UNIT.get(dim, '')}")


# ---------------------------------------------------------------- lark errors

_TOKEN_WORDS = {
    "COMMA": "','", "RPAR": "')'", "LPAR": "'('", "RSQB": "']'", "LSQB": "'['", "EQUAL": "'='",
    "QUANTITY": "a number", "NAME": "a name", "PARAM": "a $parameter", "SIGNAL": "a signal",
    "STRING": "a \"text\"", "ADDOP": "'+' or '-'", "MULOP": "'*' or '/'", "POW": "'^'",
    "COMPARE": "a comparison", "TO": "'to'", "BY": "'by'", "AT": "'at'", "AS": "'as'", "IN": "'in'",
    "TIMEOUT": "'timeout'", "UNTIL": "'until'", "IMU": "'imu'", "NOWAIT": "'nowait'", "AND": "'and'",
    "OR": "'or'", "NOT": "'not'", "TRUE": "true", "FALSE": "false", "$END": "the end of the statement",
    "<end-of-file>": "the end of the statement",
}


def _near(word: str, candidates) -> str | None:
    """'did you mean' that also catches one-letter slips in short keywords (`tp` for `to`)."""
    hint = u.suggest(word, candidates)
    if hint:
        return hint
    for c in candidates:
        if len(c) == len(word) and sum(a != b for a, b in zip(c, word)) == 1:
            return f"did you mean {c!r}?"
        if abs(len(c) - len(word)) == 1:
            short, long_ = sorted((c, word), key=len)
            if any(long_[:i] + long_[i + 1:] == short for i in range(len(long_))):
                return f"did you mean {c!r}?"
    return None


def _expected(tokens) -> str:
    words = sorted({_TOKEN_WORDS.get(t, t.lower()) for t in tokens})
    if len(words) > 6:
        words = words[:6] + ["…"]
    return ", ".join(words)


def _syntax_error(e, where: _Where, text: str, start: str) -> DiagnosticError:
    from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedToken

    if isinstance(e, UnexpectedToken):
        tok = e.token
        pos = tok.start_pos if tok.type != "$END" else len(text)
        pos = len(text) if pos is None else pos
        got = "end of the statement" if tok.type == "$END" else repr(str(tok))
        expected = set(e.expected or ())
        try:  # the exact set: LALR's default reductions make e.expected too wide
            exact = e.interactive_parser.accepts() if e.interactive_parser is not None else None
        except Exception:  # noqa: BLE001 - only the wording of the message depends on it
            exact = None
        if exact:
            expected = set(exact)
        if start == "statement" and pos == _first_word_pos(text) and tok.type != "$END":
            return _unknown_statement(text, where)
        hint = None
        if tok.type == "NAME":
            words = {t: _TOKEN_WORDS.get(t, "").strip("'") for t in expected}
            hint = _near(str(tok), [w for w in words.values() if w.isalpha()])
        if hint:
            pass
        elif expected & {"TO", "BY"} and not expected - {"TO", "BY", "COMMA"}:
            hint = "a frame target is `FRAME to ANGLE` (absolute) or `FRAME by ANGLE` (relative)"
        elif tok.type == "QUANTITY" and ("COMMA" in expected or "$END" in expected):
            hint = "separate frame targets with ','"
        return _err(where(pos), "E101", f"syntax error: unexpected {got}; expected {_expected(expected)}", hint,
                    max(1, len(str(tok)) if tok.type != "$END" else 1))
    if isinstance(e, UnexpectedCharacters):
        pos = e.pos_in_stream
        ch = text[pos] if pos < len(text) else ""
        if start == "statement" and pos == _first_word_pos(text):
            return _unknown_statement(text, where)
        hint = None
        if ch in "\"'":
            hint = "a text has a closing quote on the same line"
        elif ch == "=":
            hint = "compare with '==', assign with `set NAME = …`"
        elif ch == "&" or ch == "|":
            hint = "write 'and' / 'or'"
        elif ch == "!":
            hint = "write 'not' (or '!=' to compare)"
        return _err(where(pos), "E101", f"syntax error: unexpected character {ch!r}", hint)
    if isinstance(e, UnexpectedEOF):
        return _err(where(len(text)), "E101", "syntax error: the statement ends too early")
    return _err(where(0), "E101", f"syntax error: {e}")


def _first_word_pos(text: str) -> int:
    return len(text) - len(text.lstrip())


def _unknown_statement(text: str, where: _Where) -> DiagnosticError:
    pos = _first_word_pos(text)
    word = text[pos:].split(None, 1)[0] if text[pos:].split() else text
    head = word.split(":")[0]
    hint = u.suggest(head, [s.split()[0] for s in STATEMENTS])
    if head in ("measure", "calibrate", "repeat", "for", "if"):
        hint = f"'{head}' is a block: write it as a YAML mapping, `- {head}: …` (see docs/dsl.md)"
    if hint is None:
        hint = "statements: move, step, home, start imu, stop imu, wait, settle, sample, set, log, assert, expect"
    return _err(where(pos), "E105", f"unknown statement {head!r}", hint, max(1, len(head)))


def _parse(text: str, where: _Where, start: str):
    if len(text) > MAX_STATEMENT_CHARS:
        raise _err(where(0), "E116", f"statement is {len(text)} characters long; the limit is {MAX_STATEMENT_CHARS}",
                   "split it into several statements")
    key = (start, text)
    tree = _trees.get(key)
    if tree is not None:
        return tree
    try:
        tree = _lark().parse(text, start=start)
    except RecursionError:
        raise _err(where(0), "E116", "expression nested too deeply") from None
    except Exception as e:
        from lark.exceptions import (
            LarkError,  # here, not on each of a file's thousands of parses
        )

        if not isinstance(e, LarkError):
            raise
        raise _syntax_error(e, where, text, start) from None
    if len(_trees) >= _TREE_CACHE:
        _trees.clear()
    _trees[key] = tree  # trees are read, never changed, by _Builder: the same text parses once
    return tree


# Procedures repeat statements (`wait 5 s`, a measure per rung, unrolled loops written out); parse
# trees depend on the text only, positions are added by _Builder, so identical texts share a tree.
_TREE_CACHE = 4096
_trees: dict = {}
_quantities: dict = {}


def _parse_expr_text(text: str, where: _Where, dim: u.Dim | None = None) -> ir.Expr:
    tree = _parse(text, where, "expr")
    try:
        return _Builder(where).expr(tree, dim)
    except RecursionError:
        raise _err(where(0), "E116", "expression nested too deeply") from None


def parse_statement(text: str, span: Span | None = None) -> ir.Stmt:
    """One statement string (`move inner by 2 arcsec`); positions relative to `span` if given."""
    span = span or Span("<statement>", 1, 1)
    where = _Where(span, text)
    tree = _parse(text, where, "statement")
    try:
        return _Builder(where).statement(tree)
    except RecursionError:
        raise _err(where(0), "E116", "expression nested too deeply") from None


def parse_expression(text: str, span: Span | None = None, dim: u.Dim | None = None) -> ir.Expr:
    """An expression string; `dim` as in _Builder.expr (the dimension its place takes, for hints)."""
    span = span or Span("<expression>", 1, 1)
    return _parse_expr_text(text, _Where(span, text), dim)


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
                raise _err(span.loc, "E405" if what == "repeat" else "E109",
                           f"{what}: {_short(value)} is not a finite number",
                           "a repeat count is a whole number, e.g. 3" if what == "repeat" else None)
            return ir.Num(number, u.DIMENSIONLESS, span.loc, "")
        if isinstance(value, str):
            if not value.strip():
                raise _err(span.loc, "E108", f"{what}: empty expression")
            return parse_expression(value, span, dim)
        raise _err(span.loc, "E108", f"{what}: expected an expression, got {_yaml_kind(value)}")

    def statement_list(self, seq, span: Span, where: str, depth: int) -> tuple[ir.Stmt, ...]:
        if seq is None:
            raise _err(span.loc, "E108", f"{where}: expected a list of steps, got nothing",
                       "write `- move …` items under it")
        if not isinstance(seq, YSeq):
            raise _err(span.loc, "E108", f"{where}: expected a list of steps, got {_yaml_kind(seq)}",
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
            raise _err(span.loc, "E115", f"blocks nested more than {MAX_NESTING} deep")
        if isinstance(item, str):
            if not item.strip():
                raise _err(span.loc, "E105", "empty statement")
            return parse_statement(item, span), item.strip(), None
        if isinstance(item, YMap):
            return self.block(item, span, depth)
        if item is None:
            raise _err(span.loc, "E105", "empty step", "write a statement after '- '")
        raise _err(span.loc, "E105", f"a step is a statement or a block, not {_yaml_kind(item)} ({item!r})",
                   "statements are text such as `move inner to 0 deg`")

    def check_keys(self, m: YMap, allowed, what: str) -> None:
        for key in m:
            if key not in allowed:
                raise _err(m.key_loc(key), "E102", f"{what}: unknown key {key!r}",
                           u.suggest(str(key), allowed) or "keys: " + ", ".join(allowed), len(str(key)))

    def block(self, m: YMap, span: Span, depth: int):
        kinds = [k for k in ("measure", "calibrate", "repeat", "for", "if", "do") if k in m]
        name = None
        if "name" in m:
            name = m["name"]
            if not isinstance(name, str):
                raise _err(m.value_loc("name"), "E108", f"name: expected text, got {_yaml_kind(name)}")
        if not kinds:
            first = next(iter(m), None)
            if first is None:
                raise _err(span.loc, "E105", "empty step")
            guess = u.suggest(str(first), ("measure", "calibrate", "repeat", "for", "if", "do"))
            raise _err(m.key_loc(first), "E105", f"unknown block {first!r}",
                       guess or "blocks are measure:, calibrate:, repeat:, for:, if: (or do: for a named statement)",
                       len(str(first)))
        if "measure" in m and len(kinds) > 1 and kinds[1] == "repeat":
            kinds = ["measure"]  # `repeat:` is a key of measure
        if len(kinds) > 1:
            raise _err(m.key_loc(kinds[1]), "E102", f"one step cannot be both {kinds[0]!r} and {kinds[1]!r}",
                       "split it into two list items")
        kind = kinds[0]
        head_loc = m.key_loc(kind)
        text = f"{kind}: {m[kind]}" if not isinstance(m[kind], (dict, list)) else kind
        if kind == "measure":
            self.check_keys(m, MEASURE_KEYS, "measure")
            return self.measure(m, head_loc), text, name
        if kind == "calibrate":  # engine/lang/calibrate_block.py: the scheme, its positions and the fitted groups
            from tiltlab.engine.lang.calibrate_block import (
                CALIBRATE_KEYS,
                parse_calibrate,
            )

            self.check_keys(m, CALIBRATE_KEYS, "calibrate")
            return parse_calibrate(self, m, head_loc), text, name
        self.check_keys(m, BLOCK_KEYS[kind], kind)
        if kind == "do":
            value = m["do"]
            if not isinstance(value, str):
                raise _err(m.value_loc("do"), "E108", f"do: expected a statement, got {_yaml_kind(value)}")
            return parse_statement(value, m.value_span("do")), value.strip(), name
        if kind == "repeat":
            count = self.expr_value(m["repeat"], m.value_span("repeat"), "repeat")
            body = self.body(m, "steps", depth)
            return ir.Repeat(count, body, head_loc), text, name
        if kind == "for":
            header = m["for"]
            if not isinstance(header, str):
                raise _err(m.value_loc("for"), "E108", "for: expected `NAME in [v1, v2, …]`",
                           "e.g. `for: a in [1 arcsec, 2 arcsec]`")
            where = _Where(m.value_span("for"), header)
            tree = _parse(header, where, "for_header")
            var_tok, _in, values = tree.children
            var = str(var_tok)
            if var in FRAMES or var in ("imu", "table", "clock"):
                raise _err(where(var_tok.start_pos), "E113", f"{var!r} is a reserved name and cannot be a loop variable")
            values_expr = _Builder(where).expr(values)
            body = self.body(m, "steps", depth)
            return ir.For(var, values_expr, body, head_loc), text, name
        if kind == "if":
            cond = self.expr_value(m["if"], m.value_span("if"), "if")
            if "then" not in m:
                raise _err(head_loc, "E103", "if: missing 'then:' (the steps to run when the condition holds)")
            then = self.body(m, "then", depth)
            otherwise = self.body(m, "else", depth) if "else" in m else ()
            return ir.If(cond, then, otherwise, head_loc), text, name
        raise AssertionError(kind)

    def body(self, m: YMap, key: str, depth: int) -> tuple[ir.Stmt, ...]:
        if key not in m:
            raise _err(m.span.loc, "E103", f"missing '{key}:' (the list of steps of this block)")
        return self.statement_list(m[key], m.value_span(key), key, depth + 1)

    def measure(self, m: YMap, loc: Loc) -> ir.Measure:
        value = m["measure"]
        span = m.value_span("measure")
        if not isinstance(value, str) or not value.strip():
            raise _err(span.loc, "E108", "measure: expected a move such as `step inner by $step, middle by $step`")
        where = _Where(span, value)
        tree = _parse(value, where, "measure_move")
        b = _Builder(where)
        move = b.move(tree, where(_first_word_pos(value)))
        for t in move.targets:
            if not t.relative:
                raise _err(t.loc, "E117", f"measure: {t.frame} 'to' an angle; a measurement moves BY a small step",
                           f"write `{t.frame} by $step`, and reach the pose with a `move … to …` step before")
        if "axes" not in m:
            raise _err(loc, "E103", "measure: missing 'axes:' (the axes this measurement judges)", "e.g. axes: [x, y]")
        axes_raw = m["axes"]
        axes_span = m.value_span("axes")
        if isinstance(axes_raw, str):
            axes_list, spans = [a.strip() for a in axes_raw.split(",")], None
        elif isinstance(axes_raw, YSeq):
            axes_list, spans = list(axes_raw), axes_raw
        else:
            raise _err(axes_span.loc, "E108", f"axes: expected a list such as [x, y], got {_yaml_kind(axes_raw)}")
        if not axes_list:
            raise _err(axes_span.loc, "E107", "axes: the list is empty", "name at least one axis: x, y or z")
        axes: list[str] = []
        for i, a in enumerate(axes_list):
            aloc = spans.item_loc(i) if spans is not None else axes_span.loc
            if not isinstance(a, str) or a not in AXES:
                raise _err(aloc, "E107", f"unknown axis {a!r}; axes are x, y, z", u.suggest(str(a), AXES))
            if a in axes:
                raise _err(aloc, "E107", f"axis {a} is listed twice")
            axes.append(a)
        repeat = 1
        if "repeat" in m:
            r = m["repeat"]
            if isinstance(r, float) and not math.isfinite(r):
                raise _err(m.value_loc("repeat"), "E405", f"measure repeat: {r} is not a count",
                           "a repeat count is a whole number, e.g. 3")
            if isinstance(r, bool) or not isinstance(r, int):
                raise _err(m.value_loc("repeat"), "E114", f"measure repeat: expected a whole number, got {r!r}")
            if r < 1:
                raise _err(m.value_loc("repeat"), "E114", f"measure repeat: {r} is not a positive count")
            repeat = r
        dwell = self._time_key(m, "dwell")
        settle = self._time_key(m, "settle")
        return_after = False
        if "return" in m:
            if not isinstance(m["return"], bool):
                raise _err(m.value_loc("return"), "E108", "return: expected true or false")
            return_after = m["return"]
        label = None
        if "label" in m:
            if not isinstance(m["label"], str):
                raise _err(m.value_loc("label"), "E108", "label: expected text")
            label = m["label"]
        approach = self._approach(m)
        design = "before-after"
        if "design" in m:
            d = m["design"]
            if d not in DESIGNS:
                raise _err(m.value_loc("design"), "E108", f"design: expected one of {', '.join(DESIGNS)}, got {d!r}",
                           u.suggest(str(d), DESIGNS))
            design = d
            if design == "before-after-back" and return_after:
                raise _err(m.value_loc("return"), "E121", "return: the before-after-back design already ends at "
                           "the pose it started from", "leave out `return: true`")
        return ir.Measure(move, tuple(axes), repeat, dwell, settle, loc, return_after, label, axes_span.loc,
                          approach, design)

    def _approach(self, m: YMap):
        """`approach: true|false` or `approach: ANGLE` (the excursion's size)."""
        if "approach" not in m:
            return None
        v = m["approach"]
        if isinstance(v, bool):
            return True if v else None
        if not isinstance(v, str):
            raise _err(m.value_loc("approach"), "E108", "approach: expected true, false or an angle such as 0.5 deg")
        return self.expr_value(v, m.value_span("approach"), "approach", u.ANGLE)

    def _time_key(self, m: YMap, key: str) -> ir.Expr | None:
        if key not in m:
            return None
        expr = self.expr_value(m[key], m.value_span(key), key, u.TIME)
        _expect_literal(expr, u.TIME, key)
        return expr

    # top level
    def params(self, raw, span: Span) -> tuple[ir.Param, ...]:
        if raw is None:
            return ()
        if not isinstance(raw, YMap):
            raise _err(span.loc, "E108", f"params: expected a mapping such as {{step: 2 arcsec}}, got {_yaml_kind(raw)}")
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
                raise _err(vspan.loc, "E109", f"params.{key}: {_short(value)} is not a finite number")
            pv = u.Quantity(number)
        elif isinstance(value, str) and vspan.style in ("'", '"'):
            pv = value  # quoted: text
        elif isinstance(value, str):
            try:
                pv = u.parse_quantity(value, what=f"params.{key}", likely=PARAM_DIMS.get(key))
            except u.UnitError as e:
                raise _err(vspan.at_offset(e.offset, value), "E109", str(e), e.hint or
                           "a parameter is a quantity such as 2 arcsec; quote it to make it text",
                           e.length or 1) from None
        elif isinstance(value, YSeq):  # a staircase is the obvious wish; the list belongs in the loop
            raise _err(vspan.loc, "E108", f"params.{key}: a parameter cannot be a list; write the list in the "
                       f"`for:` itself", "e.g. `for: s in [1 arcsec, 3 arcsec]` (a parameter is a quantity, "
                       "a number, true/false or quoted text)")
        else:
            raise _err(vspan.loc, "E108", f"params.{key}: expected a quantity, got {_yaml_kind(value)}")
        if key in PARAM_DIMS and isinstance(pv, u.Quantity) and pv.dim != PARAM_DIMS[key]:
            dim = PARAM_DIMS[key]
            if pv.dim == u.DIMENSIONLESS and not pv.unit:
                raise _err(vspan.loc, "E110", f"params.{key}: missing unit; expected {u.dim_name(dim)}",
                           f"write e.g. {key}: {u.EXAMPLE_UNIT.get(dim, '')}")
            raise _err(vspan.loc, "E111", f"params.{key}: expected {u.dim_name(dim)}, got {u.dim_name(pv.dim)}",
                       f"write e.g. {key}: {u.EXAMPLE_UNIT.get(dim, '')}")
        if key in PARAM_DIMS and not isinstance(pv, u.Quantity):
            raise _err(vspan.loc, "E111", f"params.{key}: expected {u.dim_name(PARAM_DIMS[key])}, got {_yaml_kind(value)}")
        if key in ("dwell", "bound", "step") and isinstance(pv, u.Quantity) and pv.value <= 0:
            raise _err(vspan.loc, "E119", f"params.{key} must be positive")
        if key == "settle" and isinstance(pv, u.Quantity) and pv.value < 0:
            raise _err(vspan.loc, "E119", "params.settle must not be negative")
        return ir.Param(key, pv, kloc)

    def interlocks(self, raw, span: Span) -> tuple[ir.Expr, ...]:
        if raw is None:
            return ()
        if isinstance(raw, str):
            raw_list, spans = [raw], None
        elif isinstance(raw, YSeq):
            raw_list, spans = list(raw), raw
        else:
            raise _err(span.loc, "E108", f"interlocks: expected a list of conditions, got {_yaml_kind(raw)}")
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


def _yaml_kind(v) -> str:
    if v is None:
        return "nothing"
    if isinstance(v, bool):
        return "true/false"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "text"
    if isinstance(v, dict):
        return "a mapping"
    if isinstance(v, list):
        return "a list"
    return type(v).__name__


def parse_procedure(text: str, file: str = "<procedure>") -> ir.Procedure:
    """Parse a procedure file's text; every error found is raised at once as one DiagnosticError."""
    token = _SOURCE.set(text)
    try:
        with gcpause.paused():  # engine/base/gcpause.py: a node per statement, expression and position
            return _parse_procedure(text, file)
    finally:
        _SOURCE.reset(token)
        global _split
        _split = ("", [""])  # the file's lines are not kept past its parse


def _parse_procedure(text: str, file: str) -> ir.Procedure:
    doc = load_text(text, file)
    if doc is None:
        raise _err(Loc(file, 1, 1), "E100", "procedure file is empty",
                   "a procedure starts with `tiltlab: 1`, `procedure: NAME`, `steps:` (see docs/dsl.md)")
    if not isinstance(doc, YMap):
        loc = getattr(doc, "span", Span(file, 1, 1)).loc
        raise _err(loc, "E100", f"a procedure file is a YAML mapping, not {_yaml_kind(doc)}",
                   "it starts with `tiltlab: 1`, `procedure: NAME`, `steps:` (see docs/dsl.md)")
    if "steps" not in doc and ("table" in doc or "imu" in doc):
        raise _err(doc.span.loc, "E100", "this is a station file, not a procedure",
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
            r.errors.append(Diagnostic.at(doc.value_loc(key), "error", "E108", f"{key}: expected text, got {_yaml_kind(v)}"))
            v = None
        strings[key] = v
    params = r.collect(r.params, doc.get("params"), doc.value_span("params")) or ()
    interlocks = r.collect(r.interlocks, doc.get("interlocks"), doc.value_span("interlocks")) or ()
    steps: list[ir.Step] = []
    if "steps" not in doc:
        r.errors.append(Diagnostic.at(top, "error", "E103", "missing 'steps:' (the list of steps)"))
    else:
        seq = doc["steps"]
        sspan = doc.value_span("steps")
        if not isinstance(seq, YSeq) or not seq:
            what = "an empty list" if isinstance(seq, YSeq) else _yaml_kind(seq)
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
                        description=strings["description"] or "")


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
        raise _err(Loc(str(path), 1, 1), "E002", f"file is over {MAX_FILE_BYTES} bytes, the limit for tiltlab files")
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
        raise _err(Loc(path, 1, 1), "E116", "the file is nested too deeply") from None
