"""`tiltlab check` on the command line: tables, JSON, exit codes, --station and --strict."""

import json

from click.testing import CliRunner

from tiltlab.engine.cli import main

EIGHT = "procedures/paper-triaxial-8step.yaml"


def check(*args):
    return CliRunner().invoke(main, ["check", *args])


def test_text_table_has_every_increment_and_the_warnings():
    r = check(EIGHT)
    assert r.exit_code == 0
    out = r.output
    assert "step 5  line 23: measure: step inner by $step, middle by $step" in out
    assert "x     -9.401772e-11 g" in out and "y     +4.700886e-11 g" in out and "z     +9.696274e-06 g" in out
    assert "DEGENERATE" in out and "(not measured)" in out
    assert out.count("warning[W451]") == 2 and "check ok: 0 errors, 2 warnings" in out
    assert "estimated duration 0:04:21" in out


def test_json_is_one_object_with_the_contract_fields():
    r = CliRunner().invoke(main, ["check", EIGHT, "--format", "json"])
    assert r.exit_code == 0
    start = r.output.index("{")
    obj, _ = json.JSONDecoder().raw_decode(r.output[start:])
    assert obj["ok"] is True and len(obj["measurements"]) == 2 and obj["duration_s"] > 0
    assert [d["code"] for d in obj["diagnostics"]] == ["W451", "W451"]


def test_strict_fails_on_warnings():
    r = check(EIGHT, "--strict")
    assert r.exit_code == 1 and "error[W451]" in r.output and "[--strict]" in r.output


def test_station_override():
    r = check(EIGHT, "--station", "tests/data/stations/paper-text-naming.yaml")
    assert r.exit_code == 0 and "warning[W458]" in r.output and "leaves the paper's eq. (17)" in r.output


def test_missing_file_is_a_diagnostic_not_a_traceback():
    r = check("procedures/nope.yaml")
    assert r.exit_code == 1 and "error[E004]" in r.output and "Traceback" not in r.output


def test_bad_options_are_usage_errors():
    assert check(EIGHT, "--floor", "2").exit_code == 2
    assert check(EIGHT, "--format", "yaml").exit_code == 2
