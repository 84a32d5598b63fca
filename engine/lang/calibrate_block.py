"""Parsing of the `calibrate:` block (docs/calibration.md) into `ir.Calibrate`.

    - calibrate: tumble 24            # or tumble 6 | tumble 12 | dividing inner 8 | positions
      positions: ["+x up", "x down", "middle to 90 deg, inner to 45 deg"]   # with `positions`
      fit: [bias, scale_factor, misalignment, k2]                           # default: these four
                                      # and the table's: table_tilt, table_non_orthogonality
      dwell: 60 s                     # per position; default params.dwell, else 60 s
      settle: 5 s                     # after each move; default params.settle, else the station's

The scheme and each orientation are parsed by the one grammar (engine/lang/procedure.lark, start symbols
`scheme` and `orientation`); the words are checked here, with file:line:col diagnostics (E130-E133).
"""

from __future__ import annotations

import math

from tiltlab.engine.lang import ir
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import error
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.lang.source_yaml import YSeq, yaml_kind
from tiltlab.engine.lang.statement_parser import TreeBuilder, Where, parse_tree

CALIBRATE_KEYS = ("calibrate", "positions", "fit", "dwell", "settle", "label", "name")
SCHEMES = ("tumble", "dividing", "positions")
# the words the block accepts; the model builds what they name (engine/model/orientation_schemes.py,
# engine/model/calibration_fit.py) from these same tuples
TUMBLES = (6, 12, 24)  # `tumble N`: the shipped tumbles
GROUPS = ("bias", "scale_factor", "misalignment", "k2")  # `fit:`: the unit's parameter groups (the default)
# the table's own errors a fit may estimate with the unit's (engine/model/calibration_table.py), named as
# the station's `table.errors` names them: tilt {x, y}, non_orthogonality {outer_middle, middle_inner}
TABLE_GROUPS = ("table_tilt", "table_non_orthogonality")
FIT_GROUPS = GROUPS + TABLE_GROUPS
MAX_POSITIONS = 1000


def parse_calibrate(reader, m, loc) -> ir.Calibrate:
    value = m["calibrate"]
    span = m.value_span("calibrate")
    if not isinstance(value, str) or not value.strip():
        raise error(span.loc, "E108", "calibrate: expected a scheme such as `tumble 24`, `dividing inner 8` or "
                    "`positions`")
    where = Where(span, value)
    tree = parse_tree(value, where, "scheme")
    c = tree.children
    word = str(c[0])
    wloc = where(c[0].start_pos)
    count, frame = 0, None
    if word not in SCHEMES:
        raise error(wloc, "E130", f"calibrate: unknown scheme {word!r}",
                    u.suggest(word, SCHEMES) or f"schemes: tumble {'|'.join(map(str, TUMBLES))}, dividing FRAME N, "
                    "positions", len(word))
    if tree.data == "scheme_count":
        if word != "tumble":
            raise error(wloc, "E130", f"calibrate: {word} takes no count here",
                        "write `tumble N`, `dividing FRAME N` or `positions`", len(word))
        count = _count(c[1], where)
        if count not in TUMBLES:
            raise error(where(c[1].start_pos), "E130", f"calibrate: there is no tumble {count}",
                        f"the shipped tumbles are {', '.join(map(str, TUMBLES))}; list other positions "
                        "with `calibrate: positions`", len(str(c[1])))
    elif tree.data == "scheme_dividing":
        frame = str(c[1])
        if word != "dividing":
            raise error(wloc, "E130", f"calibrate: `{word} {frame} …` is not a scheme",
                        "a dividing head is `dividing FRAME N`, e.g. `dividing inner 8`", len(word))
        if frame not in FRAMES:
            raise error(where(c[1].start_pos), "E106", f"unknown frame {frame!r}; frames are outer, middle, inner",
                        u.suggest(frame, FRAMES), len(frame))
        count = _count(c[2], where)
        if count < 2:
            raise error(where(c[2].start_pos), "E130", f"calibrate: a dividing head of {count} point(s)",
                        "at least 2 points")
    else:
        if word != "positions":
            raise error(wloc, "E130", f"calibrate: {word} needs a count", f"e.g. `{word} 24`"
                        if word == "tumble" else "e.g. `dividing inner 8`", len(word))
    positions: list[ir.Orientation] = []
    if word == "positions":
        if "positions" not in m:
            raise error(loc, "E103", "calibrate: positions: missing 'positions:' (the list of orientations)",
                        'e.g. positions: ["+x up", "x down", "middle to 90 deg"]')
        raw = m["positions"]
        pspan = m.value_span("positions")
        if not isinstance(raw, YSeq) or not raw:
            raise error(pspan.loc, "E108", f"positions: expected a list of orientations, got "
                        f"{'an empty list' if isinstance(raw, YSeq) else yaml_kind(raw)}",
                        'e.g. ["+x up", "x down", "middle to 90 deg, inner to 45 deg"]')
        if len(raw) > MAX_POSITIONS:
            raise error(pspan.loc, "E130", f"positions: {len(raw)} positions; the limit is {MAX_POSITIONS}")
        for i, item in enumerate(raw):
            ispan = raw.item_span(i)
            if not isinstance(item, str) or not item.strip():
                raise error(ispan.loc, "E108", f"positions: expected an orientation such as `+x up`, got "
                            f"{yaml_kind(item)}")
            positions.append(reader.collect(_orientation, item, ispan))
        positions = [p for p in positions if p is not None]
    elif "positions" in m:
        raise error(m.key_loc("positions"), "E131", f"calibrate: {value.strip()} has its own positions",
                    "give `positions:` with `calibrate: positions`", len("positions"))
    fit, fit_loc = GROUPS, None
    if "fit" in m:
        fit_loc = m.value_loc("fit")
        raw = m["fit"]
        items = [s.strip() for s in raw.split(",")] if isinstance(raw, str) else (list(raw) if isinstance(raw, YSeq) else None)
        if not items:
            raise error(fit_loc, "E108", "fit: expected a list such as [bias, scale_factor, misalignment, k2]")
        chosen = []
        for i, g in enumerate(items):
            gl = raw.item_loc(i) if isinstance(raw, YSeq) else fit_loc
            if not isinstance(g, str) or g not in FIT_GROUPS:
                raise error(gl, "E132", f"fit: unknown parameter group {g!r}",
                            u.suggest(str(g), FIT_GROUPS) or "groups: " + ", ".join(FIT_GROUPS))
            if g in chosen:
                raise error(gl, "E132", f"fit: {g} is listed twice")
            chosen.append(g)
        fit = tuple(g for g in FIT_GROUPS if g in chosen)
    dwell = reader.time_key(m, "dwell")
    settle = reader.time_key(m, "settle")
    label = reader.label(m)
    return ir.Calibrate(word, count, frame, tuple(positions), tuple(fit), dwell, settle, loc, label, fit_loc, span.loc)


def _count(tok, where) -> int:
    text = str(tok)
    try:
        q = u.parse_quantity(text, what="count")
    except u.UnitError:
        q = None
    if q is None or q.dim != u.DIMENSIONLESS or q.unit or not math.isfinite(q.value) or q.value != int(q.value):
        raise error(where(tok.start_pos), "E130", f"calibrate: {text!r} is not a whole number of positions",
                    length=len(text))
    return int(q.value)


def _orientation(text: str, span) -> ir.Orientation:
    where = Where(span, text)
    tree = parse_tree(text, where, "orientation")
    loc = where(len(text) - len(text.lstrip()))
    if tree.data == "orient_axis":
        sign_tok, axis_tok, word_tok = tree.children
        axis = str(axis_tok)
        word = str(word_tok)
        if axis not in AXES:
            raise error(where(axis_tok.start_pos), "E133", f"orientation: unknown axis {axis!r}; axes are x, y, z",
                        u.suggest(axis, AXES), len(axis))
        if word not in ("up", "down"):
            raise error(where(word_tok.start_pos), "E133", f"orientation: {word!r}: an axis points up or down",
                        u.suggest(word, ("up", "down")) or "e.g. `+x up`, `z down`", len(word))
        sign = -1.0 if sign_tok is not None and str(sign_tok) == "-" else 1.0
        if word == "down":
            sign = -sign
        up = [0.0, 0.0, 0.0]
        up[AXES.index(axis)] = sign
        return ir.Orientation(text.strip(), loc, up=tuple(up))
    targets = TreeBuilder(where).targets(tree.children[0])
    for t in targets:
        if t.relative:
            raise error(t.loc, "E117", f"orientation: {t.frame} 'by' an angle; a position gives frame angles",
                      f"write `{t.frame} to …` (frames not named are at 0 deg)")
    return ir.Orientation(text.strip(), loc, targets=targets)
