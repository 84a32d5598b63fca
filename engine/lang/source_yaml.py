"""Safe YAML loading that remembers where every key and value came from.

Procedure and station files are YAML; errors must point at file, line and column, also inside a
statement string. `load` composes the document with yaml.SafeLoader (no tags, no arbitrary objects)
and builds plain dicts/lists subclasses that carry the position of each key and value.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

import yaml

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc

MAX_FILE_BYTES = 4 * 1024 * 1024  # a procedure is text written by a person; larger is a mistake


@frozen
class Span:
    """Where a YAML node sits, and how to map an offset inside a string value to line:column."""

    file: str
    line: int  # 1-based
    column: int  # 1-based, of the node's first character (a quote, for quoted scalars)
    style: str | None = None  # None (plain), "'", '"', "|", ">"
    end_line: int = 0
    end_column: int = 0
    indent: int = 0  # block scalars (| and >): 1-based column where the content lines start

    @property
    def loc(self) -> Loc:
        return Loc(self.file, self.line, self.column)

    def at_offset(self, offset: int, text: str | None = None) -> Loc:
        """The place of character `offset` of the scalar's value.

        Exact for single-line plain and quoted scalars (escapes aside) and for literal blocks; for
        folded or multi-line flow scalars it falls back to counting lines in the value.
        """
        if self.style in ("|", ">") and text is not None:
            before = text[:offset]
            n = before.count("\n")
            col_in_line = len(before) - (before.rfind("\n") + 1)
            indent = self.indent or (self.column + 1 if self.column > 0 else 1)
            return Loc(self.file, self.line + 1 + n, indent + col_in_line)
        lead = 1 if self.style in ("'", '"') else 0
        if text is not None and "\n" in text[:offset]:
            before = text[:offset]
            n = before.count("\n")
            return Loc(self.file, self.line + n, len(before) - before.rfind("\n"))
        return Loc(self.file, self.line, self.column + lead + offset)


class YMap(dict):
    """A mapping that knows the span of each key and each value."""

    span: Span
    key_spans: dict
    value_spans: dict

    def key_loc(self, key) -> Loc:
        return self.key_spans.get(key, self.span).loc

    def value_span(self, key) -> Span:
        return self.value_spans.get(key, self.span)

    def value_loc(self, key) -> Loc:
        return self.value_span(key).loc


class YSeq(list):
    """A sequence that knows the span of each item."""

    span: Span
    item_spans: list

    def item_span(self, i: int) -> Span:
        return self.item_spans[i] if 0 <= i < len(self.item_spans) else self.span

    def item_loc(self, i: int) -> Loc:
        return self.item_span(i).loc


def _span(file: str, node: yaml.Node) -> Span:
    style = getattr(node, "style", None) or None  # libyaml gives '' for plain scalars, PyYAML None
    indent = _block_indent(node.start_mark) if style in ("|", ">") else 0
    return Span(file, node.start_mark.line + 1, node.start_mark.column + 1, style,
                node.end_mark.line + 1, node.end_mark.column + 1, indent)


def _block_indent(mark) -> int:
    """Where a block scalar's content starts: its first non-blank line's indentation (not derivable
    from the indicator's own column, which depends on whether it follows `key:` or `- `)."""
    buf = getattr(mark, "buffer", None)
    if not buf:
        return 0
    pos = buf.find("\n", mark.pointer)
    while 0 <= pos < len(buf):
        end = buf.find("\n", pos + 1)
        line = buf[pos + 1: end if end >= 0 else len(buf)].rstrip("\x00")
        if line.strip():
            return len(line) - len(line.lstrip(" ")) + 1
        if end < 0:
            break
        pos = end
    return 0


_STR = "tag:yaml.org,2002:str"
_SCALARS = ("int", "float", "bool", "null")
_INT = "tag:yaml.org,2002:int"


def _int_digits_limit() -> int:
    return sys.get_int_max_str_digits() if hasattr(sys, "get_int_max_str_digits") else 4300


class _Builder:
    def __init__(self, file: str):
        self.file = file
        self.constructor = yaml.SafeLoader("")  # only for safe scalar resolution (int, float, bool…)
        # SafeConstructor's own function per tag, called as construct_object calls it (a scalar is
        # built once: construct_object's cache and recursion guard are for collections and aliases)
        c = self.constructor
        self.scalar = {f"tag:yaml.org,2002:{k}": (lambda node, f=c.yaml_constructors[f"tag:yaml.org,2002:{k}"]: f(c, node))
                       for k in _SCALARS}

    def build(self, node: yaml.Node):
        if isinstance(node, yaml.MappingNode):
            out = YMap()
            out.span = _span(self.file, node)
            out.key_spans, out.value_spans = {}, {}
            for knode, vnode in node.value:
                if knode.tag == "tag:yaml.org,2002:merge":
                    raise self._err(knode, "E001", "YAML merge keys ('<<') are not supported in tiltlab files")
                key = self.build(knode)
                if isinstance(key, (dict, list)):
                    raise self._err(knode, "E001", "a mapping key must be a plain value")
                if key in out:
                    raise self._err(knode, "E003", f"duplicate key {key!r}",
                                    hint=f"first given at line {out.key_spans[key].line}")
                out[key] = self.build(vnode)
                out.key_spans[key] = _span(self.file, knode)
                out.value_spans[key] = _span(self.file, vnode)
            return out
        if isinstance(node, yaml.SequenceNode):
            seq = YSeq(self.build(n) for n in node.value)
            seq.span = _span(self.file, node)
            seq.item_spans = [_span(self.file, n) for n in node.value]
            return seq
        tag = node.tag
        if tag == _STR:  # most of a procedure: SafeConstructor's str is the scalar's value
            value = node.value
            if not value.isascii():
                _refuse_surrogates(node, self)
            return value
        scalar = self.scalar.get(tag)
        if scalar is not None:
            try:
                return scalar(node)
            except ValueError:  # int(): more decimal digits than Python reads (sys.get_int_max_str_digits)
                if tag != _INT:
                    raise
                digits = sum(ch.isdigit() for ch in node.value)
                raise self._err(node, "E002", f"an integer of {digits} digits: more than the {_int_digits_limit()} "
                                "digits a number may have") from None
        if tag.startswith("tag:yaml.org,2002:"):
            kind = tag.rsplit(":", 1)[1]
            if kind in ("timestamp", "binary", "set", "omap", "pairs"):
                return node.value if isinstance(node.value, str) else str(node.value)
        raise self._err(node, "E001", f"unsupported YAML tag {node.tag!r}")

    def _err(self, node, code, message, hint=None):
        return DiagnosticError(Diagnostic.at(_span(self.file, node).loc, "error", code, message, hint))


def _refuse_surrogates(node, builder: "_Builder") -> None:
    """A lone surrogate ("\\ud800" in a double-quoted string) is no character: it cannot be written as
    UTF-8, so a `log` of it would fault the run when the journal is written. E002 at its scalar."""
    for i, ch in enumerate(node.value):
        if "\ud800" <= ch <= "\udfff":
            raise builder._err(node, "E002", f"text with a lone surrogate (U+{ord(ch):04X}, character {i + 1} of "
                                             "the value): it is not a character and cannot be written as UTF-8",
                               "remove the \\u escape, or give the character itself")


_FAST_LOADER = getattr(yaml, "CSafeLoader", None)  # libyaml, when PyYAML was built with it
MAX_DEPTH = 100  # YAML nesting levels; the deepest procedure (32 nested blocks, E115) needs about 70


def _compose(text: str, file: str):
    """Compose with libyaml (C, so long procedures load fast; same nodes and marks); on any error, again
    with the Python parser, whose messages and marks the diagnostics are written for, unless the error
    is nesting too deep (the Python parser would take seconds to say so).

    Returns (node, fast): `fast` when libyaml composed it (its marks carry no buffer)."""
    if _FAST_LOADER is not None:
        try:
            node = yaml.compose(text, Loader=_FAST_LOADER)
        except (yaml.YAMLError, RecursionError, UnicodeError) as e:  # UnicodeError: lone surrogates
            mark = getattr(e, "problem_mark", None)
            if mark is not None and "nesting depth" in str(getattr(e, "problem", "")):
                # libyaml stops at 1000 levels, before emitting any event; the text up to there has
                # them, and the first node too deep among them
                deep = _first_too_deep(text[:mark.index], file, _FAST_LOADER)
                if deep is not None:
                    raise _too_deep(text, file, deep) from None
        else:
            return node, True
    return yaml.compose(text, Loader=yaml.SafeLoader), False


def _walk(root, text: str, file: str, fast: bool) -> None:
    """One pass over the composed nodes before anything is built from them.

    The composer turns an alias into the anchored node itself, so the "tree" is a graph: a recursive
    alias (`x: &a [*a]`) is a cycle, and a "billion laughs" file a DAG whose expansion is exponential.
    tiltlab files have no use for aliases (every value has one place in the file, which diagnostics
    and reports point at), so the first node met twice stops the load, with an error at its alias
    (_alias_error). Each node is visited once, so the walk ends in time linear in the file's size.
    It also bounds the nesting depth (_too_deep) and, for libyaml's nodes, gives
    block scalars the text their marks lack (_block_indent reads it).
    """
    if root is None:
        return
    starts = None
    seen: set[int] = set()
    stack = [(root, 1)]
    while stack:
        node, depth = stack.pop()
        if id(node) in seen:
            raise _alias_error(text, file)
        seen.add(id(node))
        if depth > MAX_DEPTH:
            raise _too_deep(text, file)
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                stack += ((k, depth + 1), (v, depth + 1))
        elif isinstance(node, yaml.SequenceNode):
            stack += ((n, depth + 1) for n in node.value)
        elif fast and getattr(node, "style", None) in ("|", ">"):
            if starts is None:
                starts = [0] + [i + 1 for i, ch in enumerate(text) if ch == "\n"]
            m = node.start_mark
            pointer = starts[m.line] + m.column if m.line < len(starts) else len(text)
            node.start_mark = yaml.error.Mark(m.name, m.index, m.line, m.column, text + "\0", pointer)


_NODE_EVENTS = (yaml.MappingStartEvent, yaml.SequenceStartEvent, yaml.ScalarEvent, yaml.AliasEvent)


def _alias_error(text: str, file: str) -> DiagnosticError:
    """The file's first alias (or a merge key before it) as an E001 at its place.

    Taken from the parser's events, because a composed node keeps only its anchor's place. Neither
    parser recurses, and the events of a "billion laughs" file are as few as its lines."""
    anchors: dict[str, tuple[int, int]] = {}
    open_anchors: list[str | None] = []  # the anchors of the collections being parsed, innermost last
    at_key: list[bool | None] = []  # per open collection: for a mapping, whether the next node is a key
    for ev in yaml.parse(text, Loader=_FAST_LOADER or yaml.SafeLoader):
        is_key = False
        if isinstance(ev, _NODE_EVENTS) and at_key and at_key[-1] is not None:
            is_key = at_key[-1]
            at_key[-1] = not is_key
        m = ev.start_mark
        loc = Loc(file, m.line + 1, m.column + 1)
        if isinstance(ev, yaml.AliasEvent):
            name = ev.anchor
            where = anchors.get(name)
            at = f"line {where[0]}, column {where[1]}" if where else "earlier in the file"
            if name in open_anchors:
                return DiagnosticError(Diagnostic.at(
                    loc, "error", "E001", f"recursive YAML alias *{name}: it refers to the value that contains it",
                    f"the anchor &{name} is at {at}; tiltlab files do not use anchors and aliases", len(name) + 1))
            return DiagnosticError(Diagnostic.at(
                loc, "error", "E001", f"YAML aliases (*{name}) are not supported in tiltlab files",
                f"the anchor &{name} is at {at}; write the value out where it is used (params, `repeat:` "
                "and `for:` share values and steps)", len(name) + 1))
        anchor = getattr(ev, "anchor", None)
        if anchor is not None:
            anchors[anchor] = (loc.line, loc.column)
        if isinstance(ev, yaml.ScalarEvent) and is_key and ev.value == "<<" and ev.implicit[0]:
            return DiagnosticError(Diagnostic.at(loc, "error", "E001",
                                                 "YAML merge keys ('<<') are not supported in tiltlab files"))
        if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            open_anchors.append(anchor)
            at_key.append(True if isinstance(ev, yaml.MappingStartEvent) else None)
        elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            open_anchors.pop()
            at_key.pop()
    # not reached: a node met twice is an alias, and the events have every alias
    return DiagnosticError(Diagnostic.at(Loc(file, 1, 1), "error", "E001",
                                         "YAML aliases are not supported in tiltlab files"))


def _first_too_deep(text: str, file: str, loader) -> Loc | None:
    """The first node (in the file's order) deeper than MAX_DEPTH, a scalar counting one level below
    its collection as the walk does; None when there is none before the end or a syntax error."""
    depth = 0
    try:
        for ev in yaml.parse(text, Loader=loader):
            if isinstance(ev, _NODE_EVENTS) and depth + 1 > MAX_DEPTH:
                return Loc(file, ev.start_mark.line + 1, ev.start_mark.column + 1)
            if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
            elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
    except yaml.YAMLError:
        pass
    return None


def _too_deep(text: str, file: str, loc: Loc | None = None) -> DiagnosticError:
    """E002 at the first node deeper than MAX_DEPTH (libyaml's events first: its parser is linear, and
    stops at 1000 levels; Python's has no such stop, but is quadratic in the depth of flow nesting)."""
    for loader in (_FAST_LOADER, yaml.SafeLoader):
        if loc is None and loader is not None:
            loc = _first_too_deep(text, file, loader)
    return DiagnosticError(Diagnostic.at(loc or Loc(file, 1, 1), "error", "E002",
                                         f"YAML nested too deeply (more than {MAX_DEPTH} levels)"))


def load_text(text: str, file: str = "<string>"):
    """Parse YAML text into YMap/YSeq/scalars; a syntax error is a DiagnosticError at its place."""
    if "\x00" in text:
        line = text[: text.index("\x00")].count("\n") + 1
        # not quoted: a binary file's line is nobody's to read on a terminal (/proc/self/environ
        # holds the environment's secrets)
        raise DiagnosticError(Diagnostic.at(Loc(file, line, 1), "error", "E002",
                                            "file contains NUL bytes: this is not a text file", quote=False))
    try:
        node, fast = _compose(text, file)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        msg = (e.problem or e.context or "invalid YAML").strip()
        ctx = f" ({e.context})" if e.context and e.problem else ""
        # The problem mark is where the parser gave up; an unclosed bracket or quote opened earlier.
        hint = None
        cm = e.context_mark
        if cm is not None and mark is not None and (cm.line, cm.column) != (mark.line, mark.column):
            hint = f"{e.context or 'it'} started at line {cm.line + 1}, column {cm.column + 1}"
        raise DiagnosticError(Diagnostic.at(Loc(file, line, col), "error", "E002", f"YAML syntax error: {msg}{ctx}", hint)) from None
    except yaml.YAMLError as e:
        raise DiagnosticError(Diagnostic.at(Loc(file, 1, 1), "error", "E002", f"YAML error: {e}")) from None
    except RecursionError:
        raise _too_deep(text, file) from None
    if node is None:
        return None
    _walk(node, text, file, fast)
    try:
        return _Builder(file).build(node)
    except RecursionError:  # not expected below MAX_DEPTH; still never a traceback
        raise _too_deep(text, file) from None


def read_source(path: str | Path) -> str:
    """Read a file as UTF-8 text, or fail with a diagnostic (missing, too large, not text)."""
    p = Path(path)
    name = str(path)
    try:
        # a FIFO or a device (/dev/zero) would block or never end: only regular files are opened
        mode = os.stat(p).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError
        if not stat.S_ISREG(mode):
            raise DiagnosticError(Diagnostic.at(Loc(name, 1, 1), "error", "E004",
                                                "not a regular file (a device or a pipe?)", quote=False))
        with open(p, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise DiagnosticError(Diagnostic.at(Loc(name, 1, 1), "error", "E004", "file not found")) from None
    except IsADirectoryError:
        raise DiagnosticError(Diagnostic.at(Loc(name, 1, 1), "error", "E004", "is a directory, not a file")) from None
    except OSError as e:
        raise DiagnosticError(Diagnostic.at(Loc(name, 1, 1), "error", "E004", f"cannot read: {e.strerror}")) from None
    if len(data) > MAX_FILE_BYTES:
        raise DiagnosticError(Diagnostic.at(Loc(name, 1, 1), "error", "E002",
                                            f"file is over {MAX_FILE_BYTES} bytes, the limit for tiltlab files"))
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        col = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise DiagnosticError(Diagnostic.at(Loc(name, line, col), "error", "E002",
                                            "file is not UTF-8 text (binary data?)")) from None


def load_file(path: str | Path):
    return load_text(read_source(path), str(path))


def yaml_kind(v) -> str:
    """What a loaded YAML value is, in a diagnostic's words (`expected text, got a list`)."""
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
