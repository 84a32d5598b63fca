"""`tiltlab region`: effective-angle ranges and the inverse from the command line."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tiltlab.engine.cli.main import main
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model import region

ROOT = Path(__file__).resolve().parents[2]
PAPER = str(ROOT / "procedures" / "stations" / "paper.yaml")
TEXT_NAMING = str(Path(__file__).parents[1] / "data" / "stations" / "paper-text-naming.yaml")
STEP = 2 * math.pi / 180 / 3600
MOVE = "inner=2arcsec,middle=2arcsec"


def run(*args):
    result = CliRunner().invoke(main, ["region", *args])
    assert "Traceback" not in result.output
    return result


def test_text_output_shows_exact_and_paper_ranges():
    r = run("--station", PAPER, "--move", MOVE, "--axis", "x", "--axis", "y", "--bound", "1ug",
            "--over", "middle", "--at", "middle=90deg")
    assert r.exit_code == 0, r.output
    out = r.output
    assert "eq. (1) chain" in out
    assert "[84.080145, 95.919021]" in out  # exact, deg
    assert "[1.467475370, 1.674102739]" in out  # exact, rad
    assert "k = bound/(g·Δθ) = 0.10313" in out
    assert "k = 0.1 (as the paper)" in out
    assert "printed eq. (17)" in out and "[1.470600000, 1.671000000]" in out
    assert "inside" in out
    assert "x, y below 1% of the bound here" in out  # the centre of the range is degenerate


def test_z_range_and_eq18():
    r = run("--station", PAPER, "--move", MOVE, "--axis", "z", "--over", "middle")
    assert r.exit_code == 0, r.output
    assert "printed eq. (18)" in r.output and "[-0.102000000, 0.102000000]" in r.output
    assert "(across ±180°)" in r.output  # the range around α = π is one interval across the seam


def test_json_matches_the_library():
    r = run("--station", PAPER, "--move", MOVE, "--axis", "x", "--axis", "y", "--format", "json")
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert data["paper_chain"] is True and data["axes"] == ["x", "y"] and data["bound_g"] == pytest.approx(1e-6)
    frames = {f["frame"]: f for f in data["frames"]}
    assert set(frames) == {"outer", "middle", "inner"}
    expected = region.effective_intervals(model.PAPER_GEOMETRY, [0, 0, 0], [0, STEP, STEP], "xy", 1e-6, "middle")
    assert np.allclose(frames["middle"]["intervals_rad"], expected, atol=1e-12)
    assert frames["middle"]["paper"]["k_exact"] == pytest.approx(0.10313, abs=5e-6)
    assert frames["outer"]["paper"] is None


def test_target_prints_the_inverse():
    r = run("--station", PAPER, "--move", "middle=2arcsec", "--axis", "z", "--over", "middle",
            "--target", "0.5ug", "--format", "json")
    assert r.exit_code == 0, r.output
    (sol,) = json.loads(r.output)["solutions"]
    expected = model.angle_for_increment(model.PAPER_GEOMETRY, [0, 0, 0], [0, STEP, 0], "z", 0.5e-6, "middle")
    assert np.allclose(sol["angles_rad"], expected, atol=1e-12)
    for a in sol["angles_rad"]:
        assert model.increment(model.PAPER_GEOMETRY, [0, a, 0], [0, STEP, 0])[2] == pytest.approx(0.5e-6, rel=1e-9)
    text = run("--station", PAPER, "--move", "middle=2arcsec", "--axis", "z", "--over", "middle", "--target", "0.5ug")
    assert "target increment: 5e-07 g" in text.output and "°" in text.output


def test_target_out_of_reach_says_so():
    r = run("--station", PAPER, "--move", "middle=2arcsec", "--axis", "z", "--over", "middle", "--target", "20ug")
    assert r.exit_code == 0 and "no angle of this frame gives it" in r.output


def test_text_naming_station_is_not_compared_with_the_paper():
    r = run("--station", TEXT_NAMING, "--move", MOVE, "--axis", "x", "--axis", "y", "--over", "inner",
            "--at", "inner=1.5708rad")
    assert r.exit_code == 0, r.output
    assert "not the paper's chain" in r.output and "printed eq." not in r.output
    assert "exact          deg: none" in r.output


@pytest.mark.parametrize("suffix", [".svg", ".png"])
def test_plot(tmp_path, suffix):
    path = tmp_path / f"map{suffix}"
    r = run("--station", PAPER, "--move", MOVE, "--axis", "x", "--axis", "y", "--over", "middle",
            "--plot", str(path), "--grid", "91")
    assert r.exit_code == 0, r.output
    assert path.stat().st_size > 1000 and "map over middle × inner" in r.output


BAD_STATIONS = {
    "unknown-axis": (("middle: {axis: x,", "middle: {axis: w,"), "E208"),
    "mounting-not-rotation": (("mounting: {x: +x, y: +y, z: +z}", "mounting: {x: +x, y: +y, z: -z}"), "E209"),
    "missing-frame": (("    inner:  {axis: y,", "    #inner:  {axis: y,"), "E202"),
    "wrong-unit": (("local_g: 9.80665 m/s^2", "local_g: 9.80665 deg"), "E203"),
    "missing-unit": (("resolution: 10 ug", "resolution: 10"), "E203"),
    "yaml-does-not-parse": (("  settle: 2 s", "  settle: [2 s"), "E002"),
}


@pytest.mark.parametrize("name", list(BAD_STATIONS))
def test_bad_station_is_one_error_line_exit_1(tmp_path, name):
    (old, new), code = BAD_STATIONS[name]
    text = Path(PAPER).read_text()
    assert old in text
    bad = tmp_path / f"{name}.yaml"
    bad.write_text(text.replace(old, new, 1))
    r = run("--station", str(bad), "--move", MOVE, "--axis", "x")
    assert r.exit_code == 1
    errors = [line for line in r.output.splitlines() if ": error[" in line]
    assert len(errors) == 1
    place, _, rest = errors[0].partition(": error[")
    file, line, col = place.rsplit(":", 2)
    assert file == str(bad) and int(line) >= 1 and int(col) >= 1 and rest.startswith(code)


def test_bad_station_through_the_real_command(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(Path(PAPER).read_text().replace("middle: {axis: x,", "middle: {axis: xx,", 1))
    p = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", "region", "--station", str(bad), "--move", MOVE,
                        "--axis", "x"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 1
    assert "Traceback" not in p.stderr + p.stdout
    first = p.stderr.splitlines()[0]
    assert first.startswith(f"{bad}:") and "error[E208]: unknown axis 'xx'" in first


@pytest.mark.parametrize("args,message", [
    (["--move", "iner=2arcsec", "--axis", "x"], "did you mean 'inner'"),
    (["--move", "inner=2", "--axis", "x"], "missing unit"),
    (["--move", "inner=2arcsec", "--axis", "x", "--bound", "1 deg"], "expected acceleration"),
    (["--move", "inner=2arcsec"], "at least one --axis"),
    (["--move", "inner=0deg", "--axis", "x"], "turns no frame"),
    (["--move", "inner=2arcsec", "--axis", "x", "--plot", "map.pdf"], ".svg or .png"),
])
def test_bad_arguments_are_usage_errors(args, message):
    r = run("--station", PAPER, *args)
    assert r.exit_code == 2 and message in r.output


def test_importing_the_command_does_not_load_numpy_or_matplotlib():
    code = ("import sys, tiltlab.engine.cli.main, tiltlab.engine.cli.region; "
            "print('numpy' in sys.modules, 'matplotlib' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.split() == ["False", "False"]


def test_travel_limits_are_shown(tmp_path):
    limited = tmp_path / "limited.yaml"
    limited.write_text(Path(PAPER).read_text().replace("    middle: {axis: x, travel: continuous,",
                                                       "    middle: {axis: x, travel: [-90 deg, 120 deg],", 1))
    r = run("--station", str(limited), "--move", MOVE, "--axis", "z", "--over", "middle", "--format", "json")
    assert r.exit_code == 0, r.output
    (frame,) = json.loads(r.output)["frames"]
    assert len(frame["intervals_rad"]) == 2 and len(frame["reachable_rad"]) == 1  # the one around 180° is out
    assert frame["travel_rad"] == pytest.approx([-math.pi / 2, math.radians(120)])


def test_unwritable_plot_is_an_error_not_a_traceback(tmp_path):
    r = run("--station", PAPER, "--move", MOVE, "--axis", "x", "--over", "middle", "--grid", "32",
            "--plot", str(tmp_path / "no" / "such" / "dir" / "map.svg"))
    assert r.exit_code == 1 and "cannot write the plot" in r.output


def test_a_station_with_broken_driver_sections_still_gives_ranges_with_a_warning(tmp_path):
    bad = tmp_path / "st1.yaml"
    text = Path(PAPER).read_text()
    text = text.replace("settle_tau: 0.2 s", "settle_tua: 0.2 s").replace("breakaway_rate: 1 deg/s", "breakaway_rate: 1 deg")
    bad.write_text(text)
    p = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", "region", "--station", str(bad), "--move", MOVE,
                        "--axis", "x", "--over", "middle"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "exact          deg:" in p.stdout
    (warning,) = [line for line in p.stderr.splitlines() if line.startswith("warning:")]
    assert f"{bad}: 2 errors in the driver sections" in warning and "check and run refuse" in warning
    assert f"{bad}:" in warning.split("(first: ", 1)[1]


def test_a_sound_station_gives_no_warning():
    r = CliRunner().invoke(main, ["region", "--station", PAPER, "--move", MOVE, "--axis", "x", "--over", "middle"])
    assert r.exit_code == 0 and "warning:" not in r.output


def test_target_angles_are_in_the_half_open_turn_the_help_promises():
    """--target's angles in [-180°, 180°), as the intervals are (it printed 271.18°)."""
    r = run("--station", PAPER, "--move", "middle=2arcsec", "--axis", "y", "--over", "middle",
            "--target", "5ug", "--format", "json")
    assert r.exit_code == 0, r.output
    (sol,) = json.loads(r.output)["solutions"]
    assert sol["angles_deg"] and all(-180 <= d < 180 for d in sol["angles_deg"])
    assert sol["angles_deg"] == sorted(sol["angles_deg"])
    assert any(d < 0 for d in sol["angles_deg"])  # the ones past 180° come back as negative angles
    text = run("--station", PAPER, "--move", "middle=2arcsec", "--axis", "y", "--over", "middle", "--target", "5ug")
    degs = [float(w.rstrip("°,")) for w in text.output.split() if w.endswith(("°", "°,")) and w[0] in "-0123456789"]
    assert degs and all(-180 <= d < 180 for d in degs if abs(d) != 0.0), text.output


def test_the_plot_draws_only_the_axes_asked_for_and_the_travel_limits(tmp_path):
    limited = tmp_path / "limited.yaml"
    limited.write_text(Path(PAPER).read_text().replace("    middle: {axis: x, travel: continuous,",
                                                       "    middle: {axis: x, travel: [-90 deg, 120 deg],", 1))
    path = tmp_path / "map.svg"
    r = run("--station", str(limited), "--move", MOVE, "--axis", "y", "--over", "middle", "--plot", str(path),
            "--grid", "61")
    assert r.exit_code == 0, r.output
    svg = path.read_text(encoding="utf-8")
    assert "f_y|" in svg and "f_x|" not in svg and "f_z|" not in svg
    assert "travel of middle" in svg


def test_a_station_with_declared_table_errors_also_gives_the_range_at_three_sigma():
    errors = str(Path(__file__).parents[1] / "data" / "stations" / "table-errors.yaml")
    args = ("--move", "inner=2arcsec", "--axis", "x", "--over", "inner", "--bound", "5ug", "--format", "json")
    frame = json.loads(run("--station", errors, *args).output)["frames"][0]
    sure, exact = frame["confident_intervals_rad"], frame["intervals_rad"]
    assert len(sure) == len(exact) == 2 and all(e[0] < s[0] < s[1] < e[1] for s, e in zip(sure, exact))
    assert "confident_intervals_rad" not in json.loads(run("--station", PAPER, *args).output)["frames"][0]
    assert "at 3σ (table)  deg:" in run("--station", errors, *args[:-2]).output


TWO_UNITS = str(Path(__file__).parents[1] / "data" / "stations" / "two-units.yaml")


def test_a_station_with_several_units_maps_the_unit_asked_for():
    # the units are mounted differently: one move gives each its own increments (docs/stations.md)
    args = ("--station", TWO_UNITS, "--move", "middle=10arcsec", "--axis", "y", "--over", "middle",
            "--target", "5ug", "--format", "json")
    first, right = run(*args), run(*args, "--unit", "right")
    assert first.exit_code == 0 and right.exit_code == 0, (first.output, right.output)
    a, b = json.loads(first.output), json.loads(right.output)
    assert (a["unit"], a["serial"], a["units"]) == ("left", "SN-L1", ["left", "right"])
    assert (b["unit"], b["serial"]) == ("right", "SN-R2")
    assert a == json.loads(run(*args, "--unit", "left").output)  # the first unit is the default
    assert a["solutions"][0]["angles_deg"] != b["solutions"][0]["angles_deg"]
    assert "unit left (SN-L1), one of left, right" in run(*args[:-2]).output
    bad = run(*args, "--unit", "nope")
    assert bad.exit_code == 2 and "no unit 'nope'" in bad.output and "Traceback" not in bad.output
