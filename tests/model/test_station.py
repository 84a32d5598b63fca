"""Station files: the chain, mounting, output convention, local g and limits, with file:line:col errors."""

import math
from pathlib import Path

import numpy as np
import pytest
from paper_naming import paper_text_geometry

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.station import load_station, parse_station

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "procedures" / "stations" / "paper.yaml"
TEXT_NAMING = Path(__file__).parents[1] / "data" / "stations" / "paper-text-naming.yaml"
# The geometry part of the paper's station, kept here so that edits to the shipped file's driver
# sections do not move the lines these tests point at.
PAPER_TEXT = """\
tiltlab: 1
station: paper
title: the paper's station, geometry only
scan_period: 10 ms
safe_state: [stop, hold]
table:
  driver: sim
  settle: 2 s
  frames:
    outer:  {axis: z, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    middle: {axis: x, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
    inner:  {axis: y, travel: continuous, max_rate: 20 deg/s, max_accel: 20 deg/s^2, resolution: 0.1 arcsec, accuracy: 1 arcsec}
imu:
  driver: sim
  mounting: {x: +x, y: +y, z: +z}
  output: gravity-vector
  local_g: 9.80665 m/s^2
  rate: 200 Hz
  resolution: 10 ug
  noise:
    density: 2 ug/sqrt(Hz)
"""


def error_of(text: str):
    with pytest.raises(DiagnosticError) as e:
        parse_station(text, "s.yaml")
    assert len(e.value.diagnostics) == 1
    return e.value.diagnostics[0]


def edited(old: str, new: str) -> str:
    assert old in PAPER_TEXT, old
    return PAPER_TEXT.replace(old, new, 1)


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_embedded_copy_matches_the_shipped_geometry():
    shipped, here = load_station(PAPER), parse_station(PAPER_TEXT)
    assert shipped.geometry.axes == here.geometry.axes and shipped.geometry.signs == here.geometry.signs
    assert np.array_equal(shipped.geometry.f_n, here.geometry.f_n)


def test_paper_station_is_eq1():
    st = load_station(PAPER)
    assert st.name == "paper" and st.simulated
    assert [g.axis for g in st.gimbals] == ["z", "x", "y"]
    assert st.output == "gravity-vector" and st.local_g == pytest.approx(1.0)
    assert model.is_paper_chain(st.geometry)
    assert np.array_equal(st.geometry.f_n, model.PAPER_GEOMETRY.f_n)
    assert st.imu_resolution == pytest.approx(1e-5)
    assert st.noise.density == pytest.approx(2e-6)
    assert st.scan_period == pytest.approx(0.01)
    assert st.gimbal("inner").resolution == pytest.approx(0.1 * math.pi / 180 / 3600)
    assert st.gimbal("middle").travel is None


def test_text_naming_station_is_not_eq1():
    st = load_station(TEXT_NAMING)
    assert [g.axis for g in st.gimbals] == ["z", "y", "x"]
    assert not model.is_paper_chain(st.geometry)
    assert st.geometry.axes == paper_text_geometry().axes


def test_minimal_station_takes_documented_defaults():
    st = parse_station("tiltlab: 1\nstation: s\ntable:\n  frames:\n    outer: {axis: z}\n    middle: {axis: -x}\n"
                       "    inner: {axis: y}\n")
    assert st.output == "specific-force" and st.local_g == 1.0 and st.imu_rate == 200.0
    assert st.gimbals[1].sign == -1 and st.geometry.signs == (1, -1, 1)
    assert st.safe_state == ("stop", "hold") and st.scan_period == pytest.approx(0.01)
    assert st.safe_state_retry_s == 10.0
    assert np.array_equal(st.mounting, np.eye(3))


def test_travel_limits_and_matrix_mounting():
    text = edited("middle: {axis: x, travel: continuous,", "middle: {axis: x, travel: [-90 deg, 1.5 rad],")
    text = text.replace("mounting: {x: +x, y: +y, z: +z}", "mounting: [[1, 0, 0], [0, 0, -1], [0, 1, 0]]")
    st = parse_station(text)
    assert st.gimbal("middle").travel == pytest.approx((-math.pi / 2, 1.5))
    assert np.array_equal(st.mounting, [[1, 0, 0], [0, 0, -1], [0, 1, 0]])


def test_local_g_scales_the_model():
    st = parse_station(edited("local_g: 9.80665 m/s^2", "local_g: 9.7936 m/s^2"))
    assert st.geometry.f_n[2] == pytest.approx(-9.7936 / 9.80665)


@pytest.mark.parametrize("old,new,needle,code,message", [
    ("middle: {axis: x,", "middle: {axis: w,", "middle: {axis: w", "E208", "unknown axis 'w' for frame middle"),
    ("mounting: {x: +x, y: +y, z: +z}", "mounting: {x: +x, y: +y, z: -z}", "mounting:", "E209", "mounting is not a rotation"),
    ("mounting: {x: +x, y: +y, z: +z}", "mounting: {x: +x, y: +x, z: +z}", "mounting:", "E209", "not orthonormal"),
    ("mounting: {x: +x, y: +y, z: +z}", "mounting: [[1, 0, 0], [0, 1, 0], [0, 0.5, 1]]", "mounting:", "E209", "not orthonormal"),
    ("mounting: {x: +x, y: +y, z: +z}", "mounting: {x: +x, y: +y, z: +q}", "mounting:", "E208", "is not an inner-frame axis"),
    ("mounting: {x: +x, y: +y, z: +z}", "mounting: {x: +x, y: +y, w: +z}", "mounting:", "E208", "unknown IMU axis"),
    ("local_g: 9.80665 m/s^2", "local_g: 9.80665 m/s", "local_g:", "E203", "expected acceleration"),
    ("local_g: 9.80665 m/s^2", "local_g: 9.80665", "local_g:", "E203", "missing unit"),
    ("  rate: 200 Hz", "  rate: 200 Hzz", "  rate: 200 Hzz", "E203", "unknown unit 'Hzz'"),
    ("scan_period: 10 ms", "scan_perod: 10 ms", "scan_perod", "E201", "unknown key 'scan_perod'"),
    ("output: gravity-vector", "output: gravity", "output:", "E205", "'gravity' is not one of"),
    ("tiltlab: 1", "tiltlab: 2", "tiltlab:", "E200", "unsupported station format version 2"),
    ("safe_state: [stop, hold]", "safe_state: [stop, hlod]", "safe_state:", "E205", "unknown action 'hlod'"),
    ("local_g: 9.80665 m/s^2", "local_g: 3 m/s^2", "local_g:", "E206", "not a value of gravity"),
    ("safe_state: [stop, hold]", "safe_state: [stop, hold]\nsafe_state_retry: 2 h", "safe_state_retry:", "E206",
     "between 0 s and 1 h"),
    ("safe_state: [stop, hold]", "safe_state: [stop, hold]\nsafe_state_retry: 2", "safe_state_retry:", "E203",
     "missing unit"),
    ("middle: {axis: x,", "middle: {axis: +-x,", "middle: {axis: +-x", "E208", "unknown axis '+-x'"),
    ("mounting: {x: +x, y: +y, z: +z}", "mounting: {x: +x, y: +y, z: --z}", "mounting:", "E208", "is not an inner-frame axis"),
])
def test_bad_station_points_at_the_place(old, new, needle, code, message):
    text = edited(old, new)
    d = error_of(text)
    assert d.code == code and message in d.message
    assert d.file == "s.yaml" and d.line == line_of(text, needle)
    assert d.column >= 1


def test_unit_error_column_is_inside_the_value():
    text = edited("accuracy: 1 arcsec}\n    middle", "accuracy: 1 arcsecz}\n    middle")
    d = error_of(text)
    line = text.splitlines()[d.line - 1]
    assert line[d.column - 1:].startswith("arcsecz")
    assert d.hint == "did you mean 'arcsec'?"


def test_missing_frame_is_an_error():
    text = "\n".join(line for line in PAPER_TEXT.splitlines() if not line.startswith("    inner:"))
    d = error_of(text)
    assert d.code == "E202" and "missing frame 'inner'" in d.message


def test_unknown_frame_suggests_the_right_one():
    d = error_of(edited("    inner:  {axis: y", "    iner:  {axis: y"))
    assert d.code == "E207" and d.hint == "did you mean 'inner'?"


def test_yaml_that_does_not_parse():
    d = error_of(edited("  settle: 2 s", "  settle: [2 s"))
    assert d.code == "E002" and d.line > 1


@pytest.mark.parametrize("text,code", [("", "E200"), ("- a\n- b\n", "E200"), ("station: s\n", "E202")])
def test_not_a_station(text, code):
    assert error_of(text).code == code


def test_a_misspelt_unit_is_underlined_whole():
    d = error_of(edited("max_rate: 20 deg/s, max_accel", "max_rate: 20 degs/s, max_accel"))
    assert d.code == "E203" and d.length == len("degs")


def test_a_procedure_given_as_a_station_says_so():
    text = Path("procedures/paper-triaxial-8step.yaml").read_text(encoding="utf-8")
    d = error_of(text)
    assert d.code == "E200" and "this is a procedure file, not a station file" in d.message
    assert d.line == line_of(text, "procedure:") and d.column == 1
    d = error_of("tiltlab: 1\nstation: x\nsteps:\n  - home\n")
    assert d.code == "E200" and "(it has `steps:`)" in d.message and d.line == 3


def test_the_noise_section_is_read_once_into_the_model_every_axis_shares():
    """`imu.noise.density` is parsed once, into `Station.noise`; without `from:` every axis's model
    is that very record (no second copy of the density), with its range checked (E206)."""
    st = parse_station(PAPER_TEXT)
    assert st.noise.density == pytest.approx(2e-6)
    assert all(st.noise_models[a] is st.noise for a in "xyz")
    d = error_of(edited("density: 2 ug/sqrt(Hz)", "density: 2 g/sqrt(Hz)"))
    assert d.code == "E206" and "imu.noise.density must be" in d.message
    assert d.line == line_of(PAPER_TEXT, "density: 2 ug/sqrt(Hz)")


def test_the_declared_lsb_is_read_apart_from_the_allan_quantisation_term():
    # imu.lsb is the output's step as the lab declares it (the checker's W466); imu.noise.quantisation
    # is the Allan Q term, another thing
    st = parse_station(edited("  resolution: 10 ug", "  resolution: 10 ug\n  lsb: 5 ug"), "s.yaml")
    assert st.imu_lsb == pytest.approx(5e-6)
    assert parse_station(PAPER_TEXT, "s.yaml").imu_lsb == 0.0
    text = edited("  resolution: 10 ug", "  resolution: 10 ug\n  lsb: -5 ug")
    d = error_of(text)
    assert d.code == "E206" and "imu.lsb" in d.message and d.line == line_of(text, "lsb:")
