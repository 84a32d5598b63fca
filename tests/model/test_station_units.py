"""Stations with several units on one table (`imus:`): each unit a view of the station with its own
`imu` section and serial; `imu:` and `imus:` together is an error at its place."""

import numpy as np
import pytest
from test_station import PAPER_TEXT, error_of, line_of

from tiltlab.engine.model.station import parse_station

HEAD, IMU = PAPER_TEXT.split("imu:\n", 1)

TWO_UNITS = HEAD + """\
imus:
  left:
    unit: SN-0001
    mounting: {x: +x, y: +y, z: +z}
    output: gravity-vector
    rate: 200 Hz
    resolution: 10 ug
    noise: {density: 2 ug/sqrt(Hz)}
  right:
    unit: SN-0002
    mounting: {x: +y, y: -x, z: +z}
    output: specific-force
    rate: 100 Hz
    resolution: 5 ug
    noise: {density: 1 ug/sqrt(Hz)}
"""


def test_two_units_each_have_their_own_imu_section_and_serial():
    st = parse_station(TWO_UNITS, "s.yaml")
    assert [v.unit_name for v in st.units] == ["left", "right"]
    left, right = st.units
    assert (left.unit, right.unit) == ("SN-0001", "SN-0002")
    assert left.output == "gravity-vector" and right.output == "specific-force"
    assert (left.imu_rate, right.imu_rate) == (200.0, 100.0)
    assert left.imu_resolution == pytest.approx(10e-6) and right.imu_resolution == pytest.approx(5e-6)
    assert right.noise.density == pytest.approx(1e-6)
    np.testing.assert_array_equal(right.mounting, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    # a view is the station with that unit as its `imu:`: the table is the same
    assert left.gimbals == right.gimbals == st.gimbals
    assert left.units == () and st.multi_unit and not left.multi_unit
    assert st.view("right") is right


def test_a_single_unit_station_has_no_units():
    st = parse_station(PAPER_TEXT, "s.yaml")
    assert st.units == () and not st.multi_unit and st.unit_name is None


def test_imu_and_imus_together_is_an_error_at_imus():
    text = TWO_UNITS + "imu:\n" + IMU
    d = error_of(text)
    assert d.code == "E213" and "imu" in d.message and "imus" in d.message
    assert d.line == line_of(text, "imus:")


def test_a_unit_needs_its_serial():
    text = TWO_UNITS.replace("    unit: SN-0002\n", "")
    d = error_of(text)
    assert d.code == "E202" and "unit" in d.message and d.line == line_of(text, "  right:") + 1  # the section's first key


def test_two_units_with_one_serial_is_an_error():
    text = TWO_UNITS.replace("SN-0002", "SN-0001")
    d = error_of(text)
    assert d.code == "E213" and "SN-0001" in d.message
    assert d.line == line_of(text, "SN-0001") + 7


def test_a_unit_name_must_be_a_folder_name():
    text = TWO_UNITS.replace("  right:", "  ri/ght:")
    d = error_of(text)
    assert d.code == "E205" and d.line == line_of(text, "ri/ght")


def test_an_empty_imus_is_an_error():
    d = error_of(HEAD + "imus: {}\n")
    assert d.code == "E204"


def test_a_unit_key_is_checked_in_its_own_section():
    text = TWO_UNITS.replace("    rate: 100 Hz", "    rate: 100 deg")
    d = error_of(text)
    assert d.code == "E203" and d.line == line_of(text, "100 deg")
