"""Building a station's drivers by name, and checking their settings without building them."""

from pathlib import Path

import pytest

from tiltlab.drivers import factory
from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.factory import DriverEntry, make_drivers, validate_station
from tiltlab.drivers.sim.imu import SimImu
from tiltlab.drivers.sim.table import SimTurntable
from tiltlab.engine.core.devices import Imu, Turntable
from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import load_station, parse_station

PAPER = Path(__file__).resolve().parents[2] / "procedures" / "stations" / "paper.yaml"

BASE = """\
tiltlab: 1
station: test
table:
  driver: {table}
  sim: {{settle_tau: 0.2 s}}
  frames:
    outer:  {{axis: z}}
    middle: {{axis: x}}
    inner:  {{axis: y}}
imu:
  driver: {imu}
  resolution: 10 ug
  noise:
    density: 2 ug/sqrt(Hz)
  sim:
    bias: {{x: 1 ug}}
    drift: {{model: random-walk, random_walk: 0.01 ug/sqrt(s)}}
"""


def text(table="sim", imu="sim", **replace):
    t = BASE.format(table=table, imu=imu)
    for old, new in replace.items():
        assert old in t
        t = t.replace(old, new)
    return t


def diag(src: str):
    with pytest.raises(DiagnosticError) as e:
        validate_station(parse_station(src, "st.yaml"))
    return e.value.diagnostics[0]


def test_the_paper_station_builds_simulated_drivers():
    st = load_station(PAPER)
    validate_station(st)
    table, imu = make_drivers(st, VirtualClock(), seed=3)
    assert isinstance(table, SimTurntable) and isinstance(table, Turntable)
    assert isinstance(imu, SimImu) and isinstance(imu, Imu)
    assert imu.seed == 3 and imu.table is table


def errors_of(station):
    with pytest.raises(DiagnosticError) as e:
        validate_station(station)
    return e.value.diagnostics


def test_validation_is_repeatable():
    """`tiltlab run` validates a station in its check and again when it builds the drivers (and a
    station's Settings remember the keys read): each pass on the same station finds what the first
    did, nothing for a good one, the same errors for a bad one."""
    st = parse_station(text(), "st.yaml")
    assert validate_station(st) is None
    assert validate_station(st) is None
    table, imu = make_drivers(st, VirtualClock())  # a third pass
    assert isinstance(table, SimTurntable) and isinstance(imu, SimImu)
    # misspelt keys of the table's and the IMU's own sections, whose Settings live on the station
    bad = parse_station(text(**{"  sim: {settle": "  sims: {settle", "  resolution: 10 ug": "  resolutoin: 10 ug"}),
                        "st.yaml")
    first = errors_of(bad)
    assert [(d.code, d.line, d.column) for d in first] == [("E201", 5, 3), ("E201", 12, 3)]
    assert errors_of(bad) == first
    with pytest.raises(DiagnosticError) as e:
        make_drivers(bad, VirtualClock())
    assert e.value.diagnostics == first


@pytest.mark.parametrize("old, new, line, column, hint", [
    ("settle_tau: 0.2 s", "settle_tua: 0.2 s", 5, 9, "settle_tau"),  # table.sim
    ("  resolution: 10 ug", "  resolutoin: 10 ug", 12, 3, "resolution"),  # imu
    ("density: 2 ug", "densty: 2 ug", 14, 5, "density"),  # imu.noise
    ("bias: {x: 1 ug}", "bias: {x: 1 ug, w: 2 ug}", 16, 21, None),  # imu.sim.bias: no axis w
    ("random_walk: 0.01", "randomwalk: 0.01", 17, 33, "random_walk"),  # imu.sim.drift
    ("  sim: {settle", "  sims: {settle", 5, 3, "sim"),  # table
])
def test_a_misspelt_driver_setting_is_an_error_at_its_place(old, new, line, column, hint):
    d = diag(text(**{old: new}))
    assert d.code == "E201"
    assert (d.file, d.line, d.column) == ("st.yaml", line, column)
    if hint:
        assert hint in d.hint


def test_a_setting_of_the_wrong_dimension_is_an_error_at_its_value():
    d = diag(text(**{"settle_tau: 0.2 s": "settle_tau: 0.2 deg"}))
    assert d.code == "E203" and d.line == 5 and "time" in d.message


def test_a_drift_model_without_its_parameter_is_an_error():
    d = diag(text(**{"drift: {model: random-walk, random_walk: 0.01 ug/sqrt(s)}": "drift: {model: gauss-markov}"}))
    assert d.code == "E202" and "sigma" in d.message and d.line == 17


def test_every_mistake_of_the_driver_sections_is_reported_in_one_pass():
    src = text(**{"settle_tau: 0.2 s": "settle_tua: 0.2 s",  # table.sim
                  "bias: {x: 1 ug}": "bias: {x: 1 ug}\n    breakaway_rate: 1 deg\n    lsb: -1 ug",  # imu.sim
                  "model: random-walk": "model: random-wlak"})  # imu.sim.drift, not a model
    with pytest.raises(DiagnosticError) as e:
        validate_station(parse_station(src, "st.yaml"))
    got = [(d.code, d.line) for d in e.value.diagnostics]
    # breakaway_rate of the wrong dimension, the drift model, the negative lsb, in reading order
    assert got == [("E201", 5), ("E203", 17), ("E205", 19), ("E206", 18)]


def test_the_sim_imu_needs_the_sim_table(monkeypatch):
    monkeypatch.setitem(factory._TABLE, "scpi", DriverEntry("scpi", lambda st, clock, seed: None, lambda st: None))
    src = text(table="scpi", **{"  sim: {settle_tau: 0.2 s}\n": ""})
    d = diag(src)
    assert d.code == "E205" and "sim table" in d.message and d.line == 10


def test_registered_drivers_are_built_and_validated(monkeypatch):
    seen = []

    class FakeTable:
        def __init__(self, station, clock, seed):
            self.station, self.clock, self.seed = station, clock, seed

    class FakeImu:
        def __init__(self, station, table, clock, seed):
            self.table = table

    def check_table(st):
        seen.append("table")
        st.table.raw("sim")  # a real driver reads its own keys here

    def check_imu(st):
        seen.append("imu")
        st.imu.raw("sim")

    monkeypatch.setitem(factory._TABLE, "modbus", DriverEntry("modbus", FakeTable, check_table))
    monkeypatch.setitem(factory._IMU, "serial", DriverEntry("serial", FakeImu, check_imu))
    st = parse_station(text(table="modbus", imu="serial"), "st.yaml")
    clock = VirtualClock()
    table, imu = make_drivers(st, clock, seed=9)
    assert isinstance(table, FakeTable) and table.seed == 9 and imu.table is table
    assert seen == ["table", "imu"]


def test_a_key_no_driver_reads_is_reported_for_registered_drivers_too(monkeypatch):
    monkeypatch.setitem(factory._TABLE, "modbus", DriverEntry("modbus", None, lambda st: None))
    monkeypatch.setitem(factory._IMU, "serial", DriverEntry("serial", None, lambda st: st.imu.raw("sim")))
    d = diag(text(table="modbus", imu="serial"))
    assert d.code == "E201" and "sim" in d.message and d.line == 5  # the modbus driver has no 'sim'


def test_register_functions_fill_the_registry(monkeypatch):
    monkeypatch.setattr(factory, "_TABLE", dict(factory._TABLE))
    monkeypatch.setattr(factory, "_IMU", dict(factory._IMU))
    factory.register_table_driver("scpi", SimTurntable, lambda st: None)
    factory.register_imu_driver("serial", SimImu, lambda st: None)
    assert factory._TABLE["scpi"].factory is SimTurntable
    assert factory._IMU["serial"].factory is SimImu


LAB = {"modbus": "procedures/stations/lab-modbus.yaml", "scpi": "procedures/stations/lab-scpi.yaml"}


@pytest.mark.parametrize("station, old, new, key", [
    ("modbus", "  timeout: 0.25 s\n", "  timeout: 0 s\n", "timeout"),
    ("modbus", "  timeout: 0.25 s\n", "  timeout: 1 h\n", "timeout"),  # a dead link would hold the scan an hour
    ("modbus", "  retries: 2\n", "  retries: 1000\n", "retries"),
    ("modbus", "  retries: 2\n", "  retries: -1\n", "retries"),
    ("modbus", "  port: 5020\n", "  port: 70000\n", "port"),
    ("modbus", "  baud: 921600\n", "  baud: 0\n", "baud"),  # the serial IMU's
    ("modbus", "  stale_after: 0.5 s\n", "  stale_after: 0 s\n", "stale_after"),
    ("modbus", "  stale_after: 0.5 s\n", "  stale_after: 0.5 s\n  reconnect_every: 0 s\n", "reconnect_every"),
    ("scpi", "  timeout: 0.5 s\n", "  timeout: 1000 s\n", "timeout"),
    ("scpi", "  retries: 1\n", "  retries: 11\n", "retries"),
])
def test_the_drivers_waits_and_counts_have_ranges(station, old, new, key):
    """A timeout, retry count, port or baud rate outside what a link can have is E206 at its value,
    before anything is opened: a timeout of an hour or a thousand retries would hold the scan (and the
    safe state) on a dead link for as long."""
    src = open(LAB[station], encoding="utf-8").read()
    assert src.count(old) == 1, old
    src = src.replace(old, new)
    with pytest.raises(DiagnosticError) as e:
        validate_station(parse_station(src, "st.yaml"))
    (d,) = e.value.diagnostics
    line = next(i for i, l in enumerate(src.splitlines(), 1) if l.strip().startswith(f"{key}:"))
    assert d.code == "E206" and d.line == line and f".{key}" in d.message, d


@pytest.mark.parametrize("station", ["modbus", "scpi"])
def test_a_mistake_in_the_emulated_imus_physics_is_said_once(station):
    """A hardware station's `imu.sim:` (the physics its IMU emulator runs) is the IMU driver's to
    check: the table's driver checks its own `table.sim:` only, so one mistake is one diagnostic."""
    src = open(LAB[station], encoding="utf-8").read()
    imu = src.index("\nimu:")
    at = src.index("\n  sim:\n", imu) + len("\n  sim:\n")
    src = src[:at] + "    bogus_key: 1\n" + src[at:]
    with pytest.raises(DiagnosticError) as e:
        validate_station(parse_station(src, "st.yaml"))
    assert [d.message for d in e.value.diagnostics] == ["station.imu.sim: unknown key 'bogus_key'"]


@pytest.mark.parametrize("path, axes, message", [
    ("procedures/stations/lab-scpi.yaml", "{outer: 1, middle: 1, inner: 3}", "each frame needs its own axis number"),
    ("procedures/stations/lab-acutrol.yaml", "{outer: 1, middle: 1, inner: 3}",
     "each frame needs its own axis number, 1 to 6"),
    ("procedures/stations/lab-acutrol.yaml", "{outer: 1, middle: 2, inner: 7}",
     "each frame needs its own axis number, 1 to 6"),  # an ACUTROL has six axes at the most
])
def test_a_controller_axis_given_twice_or_past_the_last_is_an_error_at_the_axes(path, axes, message):
    src = (PAPER.parents[2] / path).read_text(encoding="utf-8").replace("axes: {outer: 1, middle: 2, inner: 3}",
                                                                    f"axes: {axes}")
    with pytest.raises(DiagnosticError) as e:
        validate_station(parse_station(src, "st.yaml"))
    (d,) = e.value.diagnostics
    assert d.code == "E206" and d.message.endswith(message), d
    assert d.line == next(i for i, line in enumerate(src.splitlines(), 1) if line.strip().startswith("axes:"))
