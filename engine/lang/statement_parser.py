"""One statement string of a procedure file into IR: the grammar, positions, the tree walk, syntax errors.

Each statement, expression, `for:` header, `calibrate:` scheme and orientation is a YAML string parsed
by the one LALR grammar (engine/lang/procedure.lark) at a start symbol (`STARTS`). `Where` maps an
offset inside the string to a file:line:col; `TreeBuilder` turns lark's tree into `ir` nodes with
those positions; a lark error becomes a diagnostic (E101, E105) at the offending token. The file's
YAML structure (steps, blocks, params) is engine/lang/parser.py's, the `calibrate:` block's
engine/lang/calibrate_block.py's; both parse their strings here.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import math
import os
import sys
from pathlib import Path

from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import DiagnosticError, Loc, error
from tiltlab.engine.lang.expressions import FUNCTIONS
from tiltlab.engine.lang.signals import FRAMES, SIGNALS
from tiltlab.engine.lang.source_yaml import Span

STATEMENTS = ("move", "step", "home", "start imu", "stop imu", "rotate", "stop", "wait", "wait until", "settle", "sample",
              "set", "log", "assert", "expect", "measure", "repeat", "for", "if", "calibrate")
MAX_STATEMENT_CHARS = 10_000
GRAMMAR = Path(__file__).with_name("procedure.lark")
STARTS = ["statement", "measure_move", "for_header", "expr", "scheme", "orientation"]
_parser = None


def lark_parser():
    """The LALR parser, built once per process from the analysis cached in the user's cache folder
    (docs/decisions.md, "The parser's cache"): building it from the grammar is slower."""
    global _parser
    if _parser is None:
        from lark import Lark  # start-up: loaded by the first parse, not by `schema`

        grammar = GRAMMAR.read_text(encoding="utf-8")
        _parser = Lark(grammar, parser="lalr", start=STARTS, cache=parser_cache_file(grammar) or False,
                       maybe_placeholders=True)
    return _parser


def parser_cache_file(grammar: str) -> str | None:
    """Where lark keeps the parser's tables: $XDG_CACHE_HOME/tiltlab (else ~/.cache/tiltlab), one file
    per grammar, lark and Python version. None (build it in memory every time) when that folder cannot
    be made or written: a read-only home must not stop a check.

    Not lark's own `cache=True`: that is a pickle at a name anyone can predict in the shared temporary
    folder, which another user could plant; this folder is the user's own. lark checks the grammar's
    hash stored inside the file, and rebuilds (and rewrites) a file that is stale or damaged."""
    from lark import __version__ as lark_version  # start-up: as in lark_parser()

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


class Where:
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


@contextlib.contextmanager
def source_text(text: str):
    """While a file's text is parsed: the text its folded scalars are located in; its lines are not
    kept past the parse."""
    global _split
    token = _SOURCE.set(text)
    try:
        yield
    finally:
        _SOURCE.reset(token)
        _split = ("", [""])


# ---------------------------------------------------------------- tree -> IR

class TreeBuilder:
    """Turns lark trees into IR nodes (a hand-written walk: faster than a Transformer, and it keeps
    each node's Loc at the token that matters for a caret: the operator, the function name…)."""

    def __init__(self, where: Where):
        self.where = where
        if where.line:  # one line: the column is an offset away (Where's fast case, without its call)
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
                raise error(self.loc(c[0]), "E303", f"unknown signal {name!r}",
                            u.suggest(name, SIGNALS) or "signals: " + ", ".join(SIGNALS), len(name))
            return ir.Name(name, "signal", self.loc(c[0]))
        if kind == "var":
            name = str(c[0])
            if name in FRAMES or name in ("imu", "table", "clock"):
                hint = f"the live angle is table.{name}" if name in FRAMES else f"signals of {name}: " + ", ".join(
                    s for s in SIGNALS if s.startswith(name + "."))
                raise error(self.loc(c[0]), "E302", f"{name!r} is not a value here", hint, len(name))
            return ir.Name(name, "var", self.loc(c[0]))
        if kind == "call":
            fname = str(c[0])
            if fname not in FUNCTIONS:
                raise error(self.loc(c[0]), "E307", f"unknown function {fname!r}",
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
            raise error(self.where(tok.start_pos + e.offset), "E109", msg, e.hint,
                        e.length or max(1, len(text) - e.offset)) from None
        if not math.isfinite(q.value):
            raise error(loc, "E109", f"{text} is not a finite number", length=len(text))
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
                raise error(loc, "E106", f"unknown frame {frame!r}; frames are outer, middle, inner",
                            u.suggest(frame, FRAMES), len(frame))
            if frame in seen:
                raise error(loc, "E106", f"frame {frame} is given twice in one move",
                            f"first at column {seen[frame].column}", len(frame))
            seen[frame] = loc
            expr = self.expr(value, u.ANGLE)
            expect_literal(expr, u.ANGLE, f"{frame} {direction}")
            out.append(ir.FrameTarget(frame, expr, str(direction) == "by", loc))
        return tuple(out)

    def frame(self, tok) -> str:
        """The frame a rate statement names (`rotate inner …`, `stop inner`): E106 for any other name."""
        frame = str(tok)
        if frame not in FRAMES:
            raise error(self.loc(tok), "E106", f"unknown frame {frame!r}; frames are outer, middle, inner",
                        u.suggest(frame, FRAMES), len(frame))
        return frame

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
                expect_literal(rate, u.ANGULAR_RATE, "at")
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
        if kind == "stop_frame":
            return ir.StopFrame(self.frame(c[1]), loc, self.loc(c[1]))
        if kind == "rotate":
            frame = self.frame(c[1])
            rate = self.expr(c[3], u.ANGULAR_RATE)
            expect_literal(rate, u.ANGULAR_RATE, f"rotate {frame} at")
            duration = self.expr(c[5], u.TIME) if len(c) > 5 and c[5] is not None else None
            if duration is not None:
                expect_literal(duration, u.TIME, f"rotate {frame} for")
            name = str(c[7]) if len(c) > 7 and c[7] is not None else None
            return ir.Rotate(frame, rate, duration, loc, self.loc(c[1]), name)
        if kind == "wait":
            d = self.expr(c[1], u.TIME)
            expect_literal(d, u.TIME, "wait")
            return ir.Wait(d, loc)
        if kind == "wait_until":
            cond = self.expr(c[2])
            timeout = self.expr(c[4], u.TIME) if len(c) > 4 and c[4] is not None else None
            if timeout is not None:
                expect_literal(timeout, u.TIME, "timeout")
            return ir.WaitUntil(cond, timeout, loc)
        if kind == "settle":
            d = self.expr(c[1], u.TIME)
            expect_literal(d, u.TIME, "settle")
            return ir.Settle(d, loc)
        if kind == "sample":
            d = self.expr(c[1], u.TIME)
            expect_literal(d, u.TIME, "sample")
            name = str(c[3]) if len(c) > 3 and c[3] is not None else None
            return ir.Sample(d, name, loc)
        if kind == "set_var":
            name_tok = c[1]
            name = str(name_tok)
            if name in FRAMES or name in ("imu", "table", "clock", "true", "false"):
                raise error(self.loc(name_tok), "E113", f"{name!r} is a reserved name and cannot be a variable",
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
                    raise error(self.where(base + i), "E118", "'{' without a closing '}' in log text",
                                "write {{ for a literal brace")
                inner = body[i + 1:end]
                if not inner.strip():
                    raise error(self.where(base + i), "E118", "empty {} in log text", "put an expression inside, e.g. {table.inner}")
                if text:
                    parts.append("".join(text))
                    text = []
                sub = Where(self.where.span, self.where.text, self.where.base + base + i + 1)
                parts.append(_expr_text(inner, sub))
                i = end + 1
            elif ch == "}":
                raise error(self.where(base + i), "E118", "'}' without an opening '{' in log text",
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


def expect_literal(expr: ir.Expr, dim, what: str) -> None:
    """A literal of the wrong dimension, or a bare number where a unit is needed, fails at parse time."""
    num = _literal_dim(expr)
    if num is None or num.dim == dim:
        return
    if num.dim == u.DIMENSIONLESS and not num.unit:
        raise error(num.loc, "E110", f"{what}: missing unit; expected {u.dim_name(dim)}",
                    f"write e.g. {u.EXAMPLE_UNIT.get(dim, '')}")
    raise error(num.loc, "E111", f"{what}: expected {u.dim_name(dim)}, got {u.dim_name(num.dim)} ({num.unit})",
                f"write e.g. {u.EXAMPLE_UNIT.get(dim, '')}")


# ---------------------------------------------------------------- lark errors

_TOKEN_WORDS = {
    "COMMA": "','", "RPAR": "')'", "LPAR": "'('", "RSQB": "']'", "LSQB": "'['", "EQUAL": "'='",
    "QUANTITY": "a number", "NAME": "a name", "PARAM": "a $parameter", "SIGNAL": "a signal",
    "STRING": "a \"text\"", "ADDOP": "'+' or '-'", "MULOP": "'*' or '/'", "POW": "'^'",
    "COMPARE": "a comparison", "TO": "'to'", "BY": "'by'", "AT": "'at'", "AS": "'as'", "IN": "'in'",
    "TIMEOUT": "'timeout'", "UNTIL": "'until'", "IMU": "'imu'", "NOWAIT": "'nowait'", "FOR": "'for'", "ROTATE": "'rotate'", "AND": "'and'",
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


def _syntax_error(e, where: Where, text: str, start: str) -> DiagnosticError:
    from lark.exceptions import (  # start-up: as lark_parser()
        UnexpectedCharacters,
        UnexpectedEOF,
        UnexpectedToken,
    )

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
        if start == "statement" and pos == first_word_pos(text) and tok.type != "$END":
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
        return error(where(pos), "E101", f"syntax error: unexpected {got}; expected {_expected(expected)}", hint,
                     max(1, len(str(tok)) if tok.type != "$END" else 1))
    if isinstance(e, UnexpectedCharacters):
        pos = e.pos_in_stream
        ch = text[pos] if pos < len(text) else ""
        if start == "statement" and pos == first_word_pos(text):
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
        return error(where(pos), "E101", f"syntax error: unexpected character {ch!r}", hint)
    if isinstance(e, UnexpectedEOF):
        return error(where(len(text)), "E101", "syntax error: the statement ends too early")
    return error(where(0), "E101", f"syntax error: {e}")


def first_word_pos(text: str) -> int:
    return len(text) - len(text.lstrip())


def _unknown_statement(text: str, where: Where) -> DiagnosticError:
    pos = first_word_pos(text)
    word = text[pos:].split(None, 1)[0] if text[pos:].split() else text
    head = word.split(":")[0]
    hint = u.suggest(head, [s.split()[0] for s in STATEMENTS])
    if head in ("measure", "calibrate", "repeat", "for", "if"):
        hint = f"'{head}' is a block: write it as a YAML mapping, `- {head}: …` (see docs/dsl.md)"
    if hint is None:
        hint = ("statements: move, step, home, start imu, stop imu, rotate, stop, wait, settle, sample, set, log, "
                "assert, expect")
    return error(where(pos), "E105", f"unknown statement {head!r}", hint, max(1, len(head)))


def parse_tree(text: str, where: Where, start: str):
    if len(text) > MAX_STATEMENT_CHARS:
        raise error(where(0), "E116", f"statement is {len(text)} characters long; the limit is {MAX_STATEMENT_CHARS}",
                    "split it into several statements")
    key = (start, text)
    tree = _trees.get(key)
    if tree is not None:
        return tree
    try:
        tree = lark_parser().parse(text, start=start)
    except RecursionError:
        raise error(where(0), "E116", "expression nested too deeply") from None
    except Exception as e:
        from lark.exceptions import LarkError  # start-up: as lark_parser()

        if not isinstance(e, LarkError):
            raise
        raise _syntax_error(e, where, text, start) from None
    if len(_trees) >= _TREE_CACHE:
        _trees.clear()
    _trees[key] = tree  # trees are read, never changed, by TreeBuilder: the same text parses once
    return tree


# Procedures repeat statements (`wait 5 s`, a measure per rung, unrolled loops written out); parse
# trees depend on the text only, positions are added by TreeBuilder, so identical texts share a tree.
_TREE_CACHE = 4096
_trees: dict = {}
_quantities: dict = {}


def _expr_text(text: str, where: Where, dim: u.Dim | None = None) -> ir.Expr:
    tree = parse_tree(text, where, "expr")
    try:
        return TreeBuilder(where).expr(tree, dim)
    except RecursionError:
        raise error(where(0), "E116", "expression nested too deeply") from None


def parse_statement(text: str, span: Span | None = None) -> ir.Stmt:
    """One statement string (`move inner by 2 arcsec`); positions relative to `span` if given."""
    span = span or Span("<statement>", 1, 1)
    where = Where(span, text)
    tree = parse_tree(text, where, "statement")
    try:
        return TreeBuilder(where).statement(tree)
    except RecursionError:
        raise error(where(0), "E116", "expression nested too deeply") from None


def parse_expression(text: str, span: Span | None = None, dim: u.Dim | None = None) -> ir.Expr:
    """An expression string; `dim` as in TreeBuilder.expr (the dimension its place takes, for hints)."""
    span = span or Span("<expression>", 1, 1)
    return _expr_text(text, Where(span, text), dim)
