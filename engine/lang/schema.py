"""JSON Schema (draft-07) of the procedure file's YAML structure, for editors.

The statements themselves are checked by the grammar (engine/lang/procedure.lark); the schema knows their first
words, the keys of every mapping, and the shape of params, so that an editor with yaml-language-server
completes keys and flags a misspelt one while typing. procedures/tiltlab.schema.json is this schema as
`tiltlab schema` prints it (a test keeps the two equal).
"""

from __future__ import annotations

import json

from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang.calibrate_block import FIT_GROUPS

SCHEMA_FILE = "tiltlab.schema.json"  # beside the shipped procedures

_QUANTITY = r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*\S.*$"
_STATEMENT_WORDS = ("move", "step", "home", "start imu", "stop imu", "rotate", "stop", "wait", "settle", "sample", "set",
                    "log", "assert", "expect")


def _quantity(description: str, example: str) -> dict:
    return {"type": "string", "pattern": _QUANTITY, "description": description, "examples": [example]}


def _expr(description: str) -> dict:
    return {"type": ["string", "number", "boolean"], "description": description}


def procedure_schema() -> dict:
    words = "|".join(w.replace(" ", r"\s+") for w in _STATEMENT_WORDS)
    statement = {
        "type": "string",
        "pattern": rf"^\s*({words})(\s|$)",
        "description": "A statement: move/step FRAME to|by ANGLE[, …] [at RATE] [nowait]; home; start imu; "
                       "stop imu; rotate FRAME at RATE [for T [as NAME]]; stop FRAME; wait T; wait until COND [timeout T]; settle T; sample T [as NAME]; "
                       "set NAME = EXPR; log \"text {expr}\"; assert COND[, \"why\"]; expect COND[, \"why\"]. "
                       "See docs/dsl.md.",
        "examples": ["move middle to 90 deg", "move inner by 2 arcsec, middle by 2 arcsec", "start imu",
                     "rotate outer at 10 deg/s for 30 s", "wait 5 s", "wait until table.in_position timeout 30 s", "sample 60 s as before",
                     "set a = 2 * $step", "log \"middle at {table.middle}\"", "assert imu.alive"],
    }
    steps_ref = {"$ref": "#/definitions/steps"}
    name = {"type": "string", "description": "A name for this step, shown in progress lines and reports."}
    measure = {
        "type": "object",
        "description": "Sample before, move by a small step, settle, sample after; `repeat` times.",
        "required": ["measure", "axes"],
        "additionalProperties": False,
        "properties": {
            "measure": {"type": "string", "description": "The move, relative: `step inner by $step, middle by $step`.",
                        "examples": ["step inner by $step, middle by $step", "step middle by $step"]},
            "axes": {"type": "array", "items": {"enum": list(dsl.AXES)}, "minItems": 1, "uniqueItems": True,
                     "description": "The axes this measurement judges (the others are reported only)."},
            "repeat": {"type": "integer", "minimum": 1, "description": "Repeats; each steps on from the last."},
            "dwell": _quantity("Length of each sampling window (default params.dwell, else 60 s).", "60 s"),
            "settle": _quantity("Settling after the move (default params.settle, else the station's).", "5 s"),
            "return": {"type": "boolean", "description": "Move back after each repeat (default false)."},
            "label": {"type": "string", "description": "A label for reports."},
            "approach": {"type": ["boolean", "string"], "pattern": _QUANTITY,
                         "description": "Before each repeat, an excursion that re-centres the dead band's play, so "
                                        "every repeat is a first step: true (size and rate from the station) or its size.",
                         "examples": [True, "0.5 deg"]},
            "spread": _quantity("An angle over which the repeats' starting points are spread along the step "
                                "(repeat i of n starts (i − 1)/n of it past the first's pose): one LSB of a "
                                "quantised output makes the mean difference unbiased.", "5 urad"),
            "stop_when_decided": {"type": "number", "minimum": 0.5, "exclusiveMaximum": 1,
                                  "description": "End the after window at the first of four looks at which the "
                                                 "verdict is decided at this confidence P (a group-sequential test: "
                                                 "each wrong verdict at most 1 − P).",
                                  "examples": [0.999]},
            "design": {"enum": list(dsl.DESIGNS),
                       "description": "before-after, or before-after-back: a third window after an excursion back "
                                      "to the start pose; the estimate cancels a linear drift. Without it, "
                                      "the station's default: before-after where the noise model of every measured axis declares a drift term, or the measure has return, spread or stop_when_decided; before-after-back where a measured axis's model is white only."},
            "name": name,
        },
    }
    block = lambda key, desc, head, extra: {  # noqa: E731
        "type": "object", "description": desc, "required": [key, *extra], "additionalProperties": False,
        "properties": {key: head, **{k: steps_ref for k in extra}, "name": name},
    }
    repeat = block("repeat", "Run the steps N times.", {"type": ["integer", "string"], "description": "The count."},
                   ["steps"])
    for_ = block("for", "Run the steps once per value.", {"type": "string", "description": "NAME in [v1, v2, …]",
                                                          "examples": ["a in [1 arcsec, 2 arcsec]"]}, ["steps"])
    if_ = {
        "type": "object", "description": "Run `then` when the condition holds, else `else`.",
        "required": ["if", "then"], "additionalProperties": False,
        "properties": {"if": _expr("The condition."), "then": steps_ref, "else": steps_ref, "name": name},
    }
    do = {
        "type": "object", "description": "A named single statement.", "required": ["do"],
        "additionalProperties": False, "properties": {"do": statement, "name": name},
    }
    calibrate = {
        "type": "object",
        "description": "Visit a scheme of orientations, settle and average over a dwell at each, and fit bias, scale "
                       "factor, misalignment and K2 (docs/calibration.md).",
        "required": ["calibrate"],
        "additionalProperties": False,
        "properties": {
            "calibrate": {"type": "string", "pattern": r"^\s*(tumble\s+\S+|dividing\s+\S+\s+\S+|positions)\s*$",
                          "description": "tumble 6|12|24, dividing FRAME N, or positions (the `positions:` list).",
                          "examples": ["tumble 24", "tumble 6", "dividing inner 8", "positions"]},
            "positions": {"type": "array", "minItems": 1, "items": {"type": "string"},
                          "description": "Orientations: `+x up`, `z down`, or frame angles `middle to 90 deg, inner to 45 deg`.",
                          "examples": [["+x up", "x down", "middle to 90 deg, inner to 45 deg"]]},
            "fit": {"type": "array", "minItems": 1, "uniqueItems": True,
                    "items": {"enum": list(FIT_GROUPS)},
                    "description": "Parameter groups to fit (default bias, scale_factor, misalignment, k2); "
                                   "table_tilt and table_non_orthogonality estimate the table's own errors too."},
            "dwell": _quantity("Averaging window at each position (default params.dwell, else 60 s).", "60 s"),
            "settle": _quantity("Settling after each move (default params.settle, else the station's).", "5 s"),
            "label": {"type": "string", "description": "A label for reports."},
            "name": name,
        },
    }
    params = {
        "type": "object",
        "description": "Named values, used as $name. Quantities carry units; quoted values are text.",
        "propertyNames": {"pattern": r"^[A-Za-z_][A-Za-z0-9_]*$"},
        "additionalProperties": {"anyOf": [
            {"type": ["string", "number", "boolean"]},
            {"type": "object", "required": ["solve", "move", "axis", "target"], "additionalProperties": False,
             "description": "A pose by what it must produce: the angle of `solve` at which `move` gives `target` "
                            "on `axis` (docs/dsl.md, \"Poses by target\").",
             "properties": {"solve": {"enum": ["outer", "middle", "inner"]},
                            "move": {"type": "object", "additionalProperties": {"type": "string"}},
                            "axis": {"enum": ["x", "y", "z"]},
                            "target": _quantity("The increment the move must give.", "5 ug"),
                            "at": {"type": "object", "additionalProperties": {"type": "string"}},
                            "near": _quantity("Of the angles that give it, the one nearest this.", "91 deg")}}]},
        "properties": {
            "step": _quantity("The measuring step (an angle).", "2 arcsec"),
            "bound": _quantity("The resolution class the checker judges against (default 1 ug).", "1 ug"),
            "dwell": _quantity("Default sampling window of measure.", "60 s"),
            "settle": _quantity("Default settling of measure.", "5 s"),
        },
    }
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": "tiltlab procedure",
        "description": "A tiltlab procedure file (docs/dsl.md). Check it with `tiltlab check FILE`.",
        "type": "object",
        "required": ["tiltlab", "procedure", "steps"],
        "additionalProperties": False,
        "properties": {
            "tiltlab": {"const": dsl.FORMAT_VERSION, "description": "File format version."},
            "procedure": {"type": "string", "description": "Short name, used in run folder names."},
            "title": {"type": "string"},
            "description": {"type": "string"},
            "station": {"type": "string", "description": "Station file, relative to this file.",
                        "examples": ["stations/paper.yaml"]},
            "params": params,
            "spec": {"type": "object", "additionalProperties": False,
                     "description": "The resolution the unit must meet: PASS / FAIL / UNDECIDED per axis in the reports.",
                     "properties": {"resolution": {"anyOf": [
                         _quantity("One limit for every measured axis.", "12.5 ug"),
                         {"type": "object", "additionalProperties": False, "minProperties": 1,
                          "properties": {a: _quantity(f"The limit of axis {a}.", "12.5 ug") for a in ("x", "y", "z")}}]}}},
            "interlocks": {"type": "array", "items": {"type": "string"},
                           "description": "Conditions that must hold in every step, e.g. \"not table.fault\"."},
            "on_unit_fault": {"enum": ["stop", "continue"], "default": "stop",
                              "description": "On a station with several units (imus:): a unit that fails stops the "
                                             "run (stop) or only its own record (continue)."},
            "steps": steps_ref,
        },
        "definitions": {
            "steps": {"type": "array", "minItems": 1, "items": {"$ref": "#/definitions/step"}},
            "step": {"anyOf": [{"$ref": f"#/definitions/{k}"}
                               for k in ("statement", "measure", "calibrate", "repeat", "for", "if", "do")]},
            "statement": statement, "measure": measure, "calibrate": calibrate, "repeat": repeat, "for": for_,
            "if": if_, "do": do,
        },
    }


def schema_json() -> str:
    return json.dumps(procedure_schema(), indent=2, ensure_ascii=False) + "\n"
