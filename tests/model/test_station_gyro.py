"""A station's gyro triad: `latitude` and `imu.gyro` (the declared noise), with file:line:col errors."""

import math

import pytest

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import parse_station

DEG = math.pi / 180
HOUR = 3600.0


def text(top: str = "latitude: 48.1 deg", gyro: str = "gyro: {arw: 0.005 deg/sqrt(h), bias_instability: 0.01 deg/h}"):
    return f"""\
tiltlab: 1
station: rate
{top}
table:
  frames:
    outer:  {{axis: z, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    middle: {{axis: x, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
    inner:  {{axis: y, max_rate: 20 deg/s, max_accel: 20 deg/s^2}}
imu:
  rate: 200 Hz
  noise: {{density: 2 ug/sqrt(Hz)}}
  {gyro}
"""


def error_of(source: str):
    with pytest.raises(DiagnosticError) as e:
        parse_station(source, "rate.yaml")
    return e.value.diagnostics[0]


def test_latitude_and_the_declared_gyro_noise_are_read_in_si():
    st = parse_station(text(), "rate.yaml")
    assert st.latitude == pytest.approx(48.1 * DEG)
    assert st.gyro.arw == pytest.approx(0.005 * DEG / math.sqrt(HOUR))
    assert st.gyro.bias_instability == pytest.approx(0.01 * DEG / HOUR)


def test_a_station_without_a_gyro_has_none_and_needs_no_latitude():
    st = parse_station(text(top="", gyro=""), "rate.yaml")
    assert st.gyro is None and st.latitude is None


def test_bias_instability_is_optional():
    st = parse_station(text(gyro="gyro: {arw: 0.1 deg/sqrt(h)}"), "rate.yaml")
    assert st.gyro.bias_instability is None


def test_a_gyro_without_latitude_is_an_error_at_the_gyro():
    d = error_of(text(top=""))
    assert (d.code, d.line) == ("E202", 12) and "latitude" in d.message


@pytest.mark.parametrize("top, gyro, code, line, words", [
    ("latitude: 95 deg", None, "E206", 3, "latitude"),
    ("latitude: 45 m", None, "E203", 3, "angle"),
    (None, "gyro: {arw: 0.1 deg/h}", "E203", 12, "arw"),
    (None, "gyro: {arw: -0.1 deg/sqrt(h)}", "E206", 12, "arw"),
    (None, "gyro: {arw: 0.1 deg/sqrt(h), bias_instabilty: 0.1 deg/h}", "E201", 12, "bias_instabilty"),
    (None, "gyro: {bias_instability: 0.1 deg/h}", "E202", 12, "arw"),
])
def test_bad_gyro_settings_point_at_their_place(top, gyro, code, line, words):
    kw = {k: v for k, v in (("top", top), ("gyro", gyro)) if v is not None}
    d = error_of(text(**kw))
    assert (d.code, d.line) == (code, line) and words in d.message, d
