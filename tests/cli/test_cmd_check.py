"""`tiltlab check` on the command line: tables, JSON, exit codes, --station and --strict."""

import json
from pathlib import Path

from click.testing import CliRunner

from tiltlab.engine.cli.main import main

EIGHT = "procedures/paper-triaxial-8step.yaml"
PAPER = "procedures/stations/paper.yaml"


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
    # the run takes 262.74 s of station time: the estimate counts the in-position time and the scans
    assert "estimated duration 0:04:23 (262.7 s)" in out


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


LOOPED = """tiltlab: 1
procedure: looped
station: {station}
params: {{dwell: 60 s, bound: 24 ug}}
steps:
  - start imu
  - move middle to 95 deg
  - for: a in [2 arcsec, 4 arcsec]
    steps:
      - repeat: 2
        steps:
          - measure: step middle by a   # a comment the header leaves out
            axes: [y]
            return: true
      - {{measure: "step middle by a", axes: [y], return: true}}   # flow style, quoted
  - for: b in [2 arcsec]
    steps:
      - measure: "step middle by b"   # quoted, a comment after it
        axes: [y]
        return: true
      - {{measure: step middle by b, axes: [y], return: true}}
  - stop imu
"""


def test_a_measure_inside_loops_is_shown_with_its_own_text_and_the_loop_values(tmp_path):
    f = tmp_path / "looped.yaml"
    f.write_text(LOOPED.format(station=str(Path(PAPER).resolve())), encoding="utf-8")
    r = check(str(f))
    assert r.exit_code == 0, r.output
    heads = [line for line in r.output.splitlines() if line.startswith("step ")]
    assert heads == [
        "step 3  line 12: measure: step middle by a  (a = 2 arcsec, repeat 1/2)",
        "step 3  line 12: measure: step middle by a  (a = 2 arcsec, repeat 2/2)",
        "step 3  line 15: measure: step middle by a  (a = 2 arcsec)",
        "step 3  line 12: measure: step middle by a  (a = 4 arcsec, repeat 1/2)",
        "step 3  line 12: measure: step middle by a  (a = 4 arcsec, repeat 2/2)",
        "step 3  line 15: measure: step middle by a  (a = 4 arcsec)",
        "step 4  line 18: measure: step middle by b  (b = 2 arcsec)",
        "step 4  line 21: measure: step middle by b  (b = 2 arcsec)",
    ]
    obj = _json_part(check(str(f), "--format", "json").output)
    assert obj["measurements"][4]["loop"] == [{"name": "a", "value": "4 arcsec"}, {"name": "repeat", "value": "2/2"}]
    assert obj["measurements"][4]["text"] == "measure: step middle by a"


def _json_part(output):
    start = output.index("{")
    return json.JSONDecoder().raw_decode(output[start:])[0]


def test_check_loads_no_plotting_terminal_ui_or_hardware_libraries():
    """Start-up: `tiltlab check` needs numpy (the model) and lark, nothing that draws or talks to hardware."""
    import subprocess
    import sys

    code = ("import sys\nfrom tiltlab.engine.cli.main import main\n"
            "try:\n    main(['check', 'procedures/paper-triaxial-8step.yaml'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('matplotlib', 'rich', 'pymodbus', 'serial', 'scipy') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.strip().splitlines()[-1] == "[]", p.stdout + p.stderr
