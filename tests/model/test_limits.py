"""Extreme values (issue 9, item 18): station quantities have physical ranges, a procedure longer than
the station's max_duration is an error with its estimate, the runtime refuses such a wait or move
before it starts (even without the check), arithmetic never overflows to infinity, and the check's
JSON is strict."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner
from runtime_helpers import PAPER_STATION, station_variant, write_procedure

from tiltlab.engine.cli.check import run_check
from tiltlab.engine.cli.main import main
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import limits
from tiltlab.engine.model.station import load_station

TESTS = Path(__file__).parents[1]


def station_error(tmp_path, old: str, new: str):
    path = station_variant(tmp_path, "s", {old: new})
    with pytest.raises(DiagnosticError) as e:
        load_station(path)
    d = e.value.diagnostics[0]
    line = next(i for i, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if new in text)
    return d, line, path.read_text(encoding="utf-8").splitlines()[line - 1]


@pytest.mark.parametrize("old,new", [
    ("max_rate: 20 deg/s", "max_rate: 1e-300 deg/s"),
    ("max_rate: 20 deg/s", "max_rate: 1e300 deg/s"),
    ("max_accel: 20 deg/s^2", "max_accel: 0 deg/s^2"),
    ("resolution: 0.1 arcsec", "resolution: 1e-30 arcsec"),
    ("accuracy: 1 arcsec", "accuracy: -1 arcsec"),
])
def test_a_frame_quantity_outside_its_physical_range_is_e206_at_the_value(tmp_path, old, new):
    text = PAPER_STATION.read_text(encoding="utf-8")
    first = next(line for line in text.splitlines() if old in line)
    path = tmp_path / "s.yaml"
    path.write_text(text.replace(first, first.replace(old, new), 1), encoding="utf-8")
    with pytest.raises(DiagnosticError) as e:
        load_station(path)
    d = e.value.diagnostics[0]
    line = first.replace(old, new)
    assert d.code == "E206" and "must be between" in d.message, d.message
    assert d.line == text.splitlines().index(first) + 1
    assert d.column == line.index(new) + new.index(": ") + 3  # the value's first character


@pytest.mark.parametrize("key,bad", [("settle", "1e9 s"), ("max_duration", "0.5 s"), ("max_duration", "1e9 h")])
def test_station_times_have_ranges(tmp_path, key, bad):
    text = PAPER_STATION.read_text(encoding="utf-8")
    if key == "settle":
        assert "  settle: " in text
        text = "\n".join(f"  settle: {bad}" if line.startswith("  settle: ") else line for line in text.splitlines())
    else:
        text = text.replace("\ntable:", f"\nmax_duration: {bad}\ntable:", 1)
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(DiagnosticError) as e:
        load_station(path)
    d = e.value.diagnostics[0]
    assert d.code == "E206" and key in d.message
    assert text.splitlines()[d.line - 1].index(bad) + 1 == d.column


def test_travel_and_imu_quantities_have_ranges(tmp_path):
    for old, new in [("travel: continuous", "travel: [-1e300 deg, 90 deg]")]:
        text = PAPER_STATION.read_text(encoding="utf-8").replace(old, new, 1)
        path = tmp_path / "t.yaml"
        path.write_text(text, encoding="utf-8")
        with pytest.raises(DiagnosticError) as e:
            load_station(path)
        assert e.value.diagnostics[0].code == "E206" and "travel" in e.value.diagnostics[0].message
    assert limits.outside("noise.density", 2 * 9.80665) and limits.outside("imu.resolution", float("nan"))
    assert limits.outside("max_rate", float("inf")) and not limits.outside("max_rate", 0.35)


def check_errors(path):
    try:
        return run_check(str(path)).errors
    except DiagnosticError as e:
        return e.diagnostics


def test_a_procedure_longer_than_max_duration_is_e411_with_its_estimate(tmp_path):
    p = write_procedure(tmp_path, "  - wait 1 h\n  - repeat: 200\n    steps:\n      - wait 1 h\n  - home\n")
    errors = check_errors(p)
    assert [d.code for d in errors] == ["E411"]
    d = errors[0]
    # 201 h in all; past 168 h after the first wait and 168 repeats
    assert "the procedure takes 8.38 days of station time, more than the station's max_duration of 7 days" in d.message
    assert "passes it here (7.04 days)" in d.message
    assert (d.line, d.column) == (11, 9)  # the `wait 1 h` inside the repeat


def test_the_limit_is_the_station_setting(tmp_path):
    station = station_variant(tmp_path, "short", {"\ntable:": "\nmax_duration: 30 min\ntable:"})
    ok = write_procedure(tmp_path, "  - wait 29 min\n", name="ok", station=station)
    too_long = write_procedure(tmp_path, "  - wait 31 min\n", name="long", station=station)
    assert check_errors(ok) == []
    (d,) = check_errors(too_long)
    assert d.code == "E411" and "31 min of station time" in d.message and "max_duration of 30 min" in d.message
    assert load_station(PAPER_STATION).max_duration == 7 * 86400


def test_overflow_is_a_diagnostic_not_a_traceback(tmp_path):
    p = write_procedure(tmp_path, "  - set a = round(1e308 * 10)\n  - move middle to 1e308 deg * 10 * 10\n")
    result = CliRunner().invoke(main, ["check", str(p)])
    assert result.exit_code == 1 and result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in result.output and "OverflowError" not in result.output
    assert f"{p}:8:25: error[E306]: '*' overflows" in result.output
    assert f"{p}:9:5: error[E411]: the procedure would never end" in result.output


def test_json_output_is_strict_json(tmp_path):
    p = write_procedure(tmp_path, "  - move middle to 1e308 deg * 10 * 10\n")
    result = CliRunner().invoke(main, ["check", str(p), "--format", "json"])
    out = result.stdout if hasattr(result, "stdout") else result.output

    def refuse(name):
        raise AssertionError(f"not JSON: {name}")

    doc = json.loads(out[:out.rindex("}") + 1], parse_constant=refuse)
    assert doc["ok"] is False and doc["duration_s"] is None
    assert [d["code"] for d in doc["diagnostics"]] == ["E411"]


RUN_WITHOUT_CHECK = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {tests!r})
    from pathlib import Path
    from runtime_helpers import run, write_procedure
    tmp = Path({tmp!r})
    p = write_procedure(tmp, {steps!r})
    t0 = time.perf_counter()
    result, table, imu, clock = run(p, tmp / "runs")
    print(result.status, result.source, round(time.perf_counter() - t0, 1))
    print(result.reason)
    print(" ".join(f"{{x:.9f}}" for x in table.true_pose()))
""")


@pytest.mark.parametrize("steps,what", [
    ("  - wait 1e12 s\n", "step 1: wait takes 31,688 years of station time"),
    ("  - start imu\n  - measure: step inner by $step\n    axes: [z]\n    dwell: 1e12 s\n",
     "line 9: the before window takes 31,688 years"),
    ("  - move inner to 10 deg at 1e-300 deg/s\n", "step 1: move takes 3.17e+293 years"),
])
def test_the_runtime_refuses_what_the_check_would_have_refused(tmp_path, steps, what):
    """Reached without `tiltlab check` (the library's run), such a step faults before it starts, in a
    subprocess so that a regression times out instead of hanging the suite; the table never moved."""
    code = RUN_WITHOUT_CHECK.format(tests=str(TESTS), tmp=str(tmp_path), steps=steps)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    lines = p.stdout.splitlines()
    assert p.returncode == 0 and len(lines) == 3, p.stdout + p.stderr
    status, source, _ = lines[0].split()
    assert (status, source) == ("faulted", "timeout")
    assert what in lines[1] and "more than the station's max_duration of 7 days" in lines[1], lines[1]
    assert all(abs(float(x)) < 1e-6 for x in lines[2].split()), lines[2]


def test_strict_json_writes_non_finite_numbers_as_null():
    from tiltlab.engine.base import strict_json as jsonout

    text = jsonout.dumps({"a": [float("inf"), float("nan"), 1.5], "b": (float("-inf"),), "c": "x"})
    assert json.loads(text, parse_constant=lambda name: pytest.fail(name)) == {"a": [None, None, 1.5], "b": [None], "c": "x"}
