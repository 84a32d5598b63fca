"""`tiltlab schema`: the JSON Schema editors use. A small draft-07 subset validator below checks that
the shipped procedures conform and that typical mistakes do not (no jsonschema dependency)."""

import json
import re
from pathlib import Path

import yaml
from click.testing import CliRunner

from tiltlab.engine.cli.main import main
from tiltlab.engine.lang.schema import procedure_schema, schema_json


def validate(value, schema, root):
    """Errors of `value` against the draft-07 keywords the tiltlab schema uses."""
    if "$ref" in schema:
        node = root
        for part in schema["$ref"].lstrip("#/").split("/"):
            node = node[part]
        return validate(value, node, root)
    errs = []
    if "anyOf" in schema:
        if all(validate(value, s, root) for s in schema["anyOf"]):
            errs.append(f"{value!r} matches none of anyOf")
        return errs
    types = schema.get("type")
    if types:
        types = [types] if isinstance(types, str) else types
        kinds = {"object": dict, "array": list, "string": str, "integer": int, "number": (int, float), "boolean": bool}
        ok = any(isinstance(value, kinds[t]) and not (t in ("integer", "number") and isinstance(value, bool))
                 for t in types)
        if not ok:
            return [f"{value!r} is not {types}"]
    if "const" in schema and value != schema["const"]:
        errs.append(f"{value!r} != {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        errs.append(f"{value!r} not in {schema['enum']}")
    if isinstance(value, str) and "pattern" in schema and not re.search(schema["pattern"], value):
        errs.append(f"{value!r} does not match {schema['pattern']}")
    if isinstance(value, (int, float)) and "minimum" in schema and value < schema["minimum"]:
        errs.append(f"{value} < {schema['minimum']}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0):
            errs.append("too few items")
        for item in value:
            errs += validate(item, schema.get("items", {}), root)
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for key in schema.get("required", []):
            if key not in value:
                errs.append(f"missing {key}")
        for key, v in value.items():
            if key in props:
                errs += validate(v, props[key], root)
            elif schema.get("additionalProperties") is False:
                errs.append(f"unknown key {key}")
            elif isinstance(schema.get("additionalProperties"), dict):
                errs += validate(v, schema["additionalProperties"], root)
    return errs


SCHEMA = procedure_schema()


def test_tiltlab_schema_prints_the_schema_as_json():
    result = CliRunner().invoke(main, ["schema"])
    assert result.exit_code == 0 and json.loads(result.output) == SCHEMA
    assert result.output == schema_json()


def test_shipped_procedures_conform():
    for path in Path("procedures").glob("*.yaml"):
        assert validate(yaml.safe_load(path.read_text()), SCHEMA, SCHEMA) == [], path


def test_typical_mistakes_are_flagged_by_the_schema():
    base = yaml.safe_load(Path("procedures/paper-triaxial-8step.yaml").read_text())
    bad_key = dict(base, setps=[])
    assert "unknown key setps" in validate(bad_key, SCHEMA, SCHEMA)
    bad_axis = json.loads(json.dumps(base))
    bad_axis["steps"][4]["axes"] = ["w"]
    assert validate(bad_axis, SCHEMA, SCHEMA)
    bad_statement = dict(base, steps=["spin inner to 5 deg"])
    assert validate(bad_statement, SCHEMA, SCHEMA)
    assert validate(dict(base, tiltlab=2), SCHEMA, SCHEMA)


def test_schema_to_a_file(tmp_path):
    out = tmp_path / "s.json"
    result = CliRunner().invoke(main, ["schema", "-o", str(out)])
    assert result.exit_code == 0 and out.read_text(encoding="utf-8") == schema_json()


def test_schema_to_an_unwritable_place_is_one_line_naming_it_not_a_traceback(tmp_path):
    target = tmp_path / "no" / "such" / "dir" / "s.json"
    result = CliRunner().invoke(main, ["schema", "-o", str(target)])
    assert result.exit_code == 1 and isinstance(result.exception, SystemExit)
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and str(target) in lines[0] and "No such file or directory" in lines[0]
    assert "Traceback" not in result.output


def test_the_calibrate_blocks_fit_groups_are_the_parsers():
    from tiltlab.engine.lang.calibrate_block import FIT_GROUPS

    calibrate = next(s for s in SCHEMA["definitions"].values() if isinstance(s, dict) and "calibrate" in
                     s.get("properties", {}))
    assert calibrate["properties"]["fit"]["items"]["enum"] == list(FIT_GROUPS)
