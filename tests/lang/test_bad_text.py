"""Smaller bad inputs (issue 9, item 19): text that cannot be written, a name too long for a folder,
counts printed as counts, and SCPI templates whose format would allocate gigabytes."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from runtime_helpers import run_cli, write_procedure

from tiltlab.engine.cli.check import run_check
from tiltlab.engine.lang.diagnostics import DiagnosticError

ROOT = Path(__file__).resolve().parents[1].parent
LAB_SCPI = ROOT / "procedures" / "stations" / "lab-scpi.yaml"


def errors_of(path):
    try:
        return run_check(str(path)).errors
    except DiagnosticError as e:
        return e.diagnostics


def test_a_lone_surrogate_in_a_log_is_a_check_error_and_the_run_never_starts(tmp_path):
    p = write_procedure(tmp_path, '  - move inner to 1 deg\n  - "log \\"pose \\ud800\\""\n')
    (d,) = errors_of(p)
    assert (d.code, d.line, d.column) == ("E002", 9, 5) and "lone surrogate (U+D800" in d.message
    r = run_cli(["run", str(p), "--out", str(tmp_path / "runs")], tmp_path)
    assert r.returncode == 1 and "UnicodeEncodeError" not in r.stderr and "Traceback" not in r.stderr
    assert f"{p}:9:5: error[E002]" in r.stderr
    assert not (tmp_path / "runs").exists()  # refused before a folder, a move or a sample


def test_a_procedure_name_is_limited_because_it_names_the_run_folder(tmp_path):
    long = tmp_path / "long.yaml"
    long.write_text(write_procedure(tmp_path, "  - home\n", name="t").read_text(encoding="utf-8")
                    .replace("procedure: t\n", "procedure: " + "n" * 300 + "\n"), encoding="utf-8")
    (d,) = errors_of(long)
    assert (d.code, d.line, d.column) == ("E122", 2, 12) and "300 characters" in d.message
    ok = write_procedure(tmp_path, "  - home\n", name="n" * 100)
    assert errors_of(ok) == []
    r = run_cli(["run", str(ok), "--out", str(tmp_path / "runs")], tmp_path)
    assert r.returncode == 0, r.stderr  # the longest name allowed makes a run folder


def test_nested_loop_counts_are_whole_numbers_with_separators(tmp_path):
    p = write_procedure(tmp_path, "  - repeat: 1000\n    steps:\n      - repeat: 1000\n        steps:\n"
                                  "          - repeat: 1000\n            steps: [wait 1 s]\n")
    (d,) = errors_of(p)
    assert d.code == "E404" and (d.line, d.column) == (8, 5)  # the outermost loop: the product is too large
    assert "would execute 1,001,001,000 statements (1,000 × 1,001,001)" in d.message
    assert "e+" not in d.message and "limit for a procedure is 200,000" in d.message


SCPI_LOAD = textwrap.dedent("""
    import resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))  # a regression fails, it does not swap
    from tiltlab.engine.lang.diagnostics import DiagnosticError
    from tiltlab.engine.model.station import parse_station
    from tiltlab.drivers.factory import validate_station
    text = open({path!r}, encoding="utf-8").read().replace('move_to: ":D:P {{axis}},{{deg:.7f}}"',
                                                           'move_to: ":D:P {{axis}},{{deg:{spec}}}"', 1)
    try:
        validate_station(parse_station(text, "s.yaml"))
    except DiagnosticError as e:
        d = e.diagnostics[0]
        print(d.code, d.line, d.column, d.message)
    else:
        print("accepted")
""")


@pytest.mark.parametrize("spec,why", [
    (">2000000000", "the width 2,000,000,000 of {deg} is above 64"),
    (".999999999f", "the precision 999,999,999 of {deg} is above 17"),
    ("9" * 5000, "the width of 5,000 digits of {deg} is above 64"),
    ("{rate}", "a nested field in the format of {deg}"),
    ("xyz", "is not a number format"),
])
def test_scpi_template_format_specs_are_bounded_at_station_load(spec, why):
    code = SCPI_LOAD.format(path=str(LAB_SCPI), spec=spec)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    line = next(i for i, t in enumerate(LAB_SCPI.read_text(encoding="utf-8").splitlines(), 1) if "move_to:" in t
                and "{deg:.7f}" in t and not t.lstrip().startswith("#"))
    assert p.stdout.startswith(f"E206 {line} "), p.stdout + p.stderr
    assert why in p.stdout, p.stdout


def test_a_reasonable_scpi_format_is_still_accepted():
    code = SCPI_LOAD.format(path=str(LAB_SCPI), spec="+12.6f")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.strip() == "accepted", p.stdout + p.stderr
