"""Station files: the turntable, the IMU on it, their drivers, limits and the safe state.

A station YAML (procedures/stations/*.yaml, documented in docs/stations.md) is read into a frozen
`Station`. This module checks what every station needs (the gimbal chain, the mounting, the output
convention, travel and rate limits, units everywhere); the `settings` of each driver are kept as the
positioned YAML mapping so that each driver reads and checks its own keys with file:line:col errors
through `Settings`.
"""

from __future__ import annotations

import math
import re
from dataclasses import field, replace
from pathlib import Path

import numpy as np
import yaml

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc
from tiltlab.engine.lang.source_yaml import Span, YMap, YSeq, load_text, read_source
from tiltlab.engine.model import limits
from tiltlab.engine.model.gimbal import (
    AXES,
    AXIS_INDEX,
    FRAMES,
    Geometry,
    output_vector,
)
from tiltlab.engine.model.noise import NoiseModel
from tiltlab.engine.model.noise_section import from_path, read_noise
from tiltlab.engine.model.table_errors.model import TableErrors
from tiltlab.engine.model.table_errors.section import read_table_errors

OUTPUTS = ("specific-force", "gravity-vector")


class Settings:
    """Typed, positioned access to one mapping of a station file.

    Each getter raises a DiagnosticError at the key's (or value's) place. `done()` reports keys that
    nobody asked for, so a misspelt setting is an error and not silently ignored.
    """

    def __init__(self, data: YMap | None, where: str, file: str, parent_loc: Loc | None = None):
        self.data = data if isinstance(data, YMap) else YMap()
        if not hasattr(self.data, "span"):
            self.data.span = Span(file, parent_loc.line if parent_loc else 1, parent_loc.column if parent_loc else 1)
            self.data.key_spans, self.data.value_spans = {}, {}
        self.where = where
        self.file = file
        self.used: set = set()

    @property
    def loc(self) -> Loc:
        return self.data.span.loc

    def has(self, key: str) -> bool:
        return key in self.data

    def loc_of(self, key: str) -> Loc:
        return self.data.value_loc(key) if key in self.data else self.loc

    def error(self, key: str | None, code: str, message: str, hint: str | None = None) -> DiagnosticError:
        loc = self.loc_of(key) if key is not None else self.loc
        return DiagnosticError(Diagnostic.at(loc, "error", code, message, hint))

    def raw(self, key: str, default=None):
        self.used.add(key)
        return self.data.get(key, default)

    def _missing(self, key: str, what: str):
        return DiagnosticError(Diagnostic.at(self.loc, "error", "E202", f"{self.where}: missing '{key}' ({what})"))

    def quantity(self, key: str, dim: u.Dim, default: str | float | None = None, *, required: bool = False) -> float | None:
        """The canonical (SI) value of a quantity setting."""
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self._missing(key, u.dim_name(dim) + ", e.g. " + u.EXAMPLE_UNIT.get(dim, ""))
            if default is None:
                return None
            return u.parse_quantity(default, dim).value
        value = self.data[key]
        try:
            return u.parse_quantity(value, dim, what=f"{self.where}.{key}").value
        except u.UnitError as e:
            span = self.data.value_span(key)
            loc = span.at_offset(e.offset, value if isinstance(value, str) else None)
            raise DiagnosticError(Diagnostic.at(loc, "error", "E203", str(e), e.hint, e.length or 1)) from None

    def ranged(self, key: str, dim: u.Dim, default: str, name: str | None = None) -> float:
        """A quantity setting inside its physical range (engine/model/limits.py), else E206 at the value."""
        return self.within(key, self.quantity(key, dim, default), name)

    def within(self, key: str, value: float, name: str | None = None) -> float:
        """`value` (SI), read from `key`, inside its physical range (engine/model/limits.py `name`, else
        `key`), else E206 at the value."""
        where = limits.outside(name or key, value)
        if where is not None:
            raise self.error(key, "E206", f"{self.where}.{key} must be {where}", "a value a real station can have")
        return value

    def whole(self, key: str, default: int, name: str | None = None) -> int:
        """An integer setting inside its range (engine/model/limits.py INTEGER_RANGES), else E206 at the value."""
        value = self.number(key, default, integer=True)
        lo, hi = limits.INTEGER_RANGES[name or key]
        if not lo <= value <= hi:
            raise self.error(key, "E206", f"{self.where}.{key} must be between {lo} and {hi}")
        return value

    def number(self, key: str, default: float | None = None, *, required: bool = False, integer: bool = False):
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self._missing(key, "a number")
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (integer and not isinstance(value, int)):
            raise self.error(key, "E204", f"{self.where}.{key}: expected {'an integer' if integer else 'a number'}, got {value!r}")
        return value

    def string(self, key: str, default: str | None = None, *, required: bool = False, choices=None) -> str | None:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self._missing(key, "text" if not choices else "one of " + ", ".join(choices))
            return default
        value = self.data[key]
        if not isinstance(value, (str, int)) or isinstance(value, bool):
            raise self.error(key, "E204", f"{self.where}.{key}: expected text, got {value!r}")
        value = str(value)
        if choices is not None and value not in choices:
            raise self.error(key, "E205", f"{self.where}.{key}: {value!r} is not one of {', '.join(map(str, choices))}",
                             u.suggest(value, choices))
        return value

    def boolean(self, key: str, default: bool | None = None) -> bool | None:
        self.used.add(key)
        if key not in self.data:
            return default
        value = self.data[key]
        if not isinstance(value, bool):
            raise self.error(key, "E204", f"{self.where}.{key}: expected true or false, got {value!r}")
        return value

    def section(self, key: str) -> "Settings":
        self.used.add(key)
        value = self.data.get(key)
        if value is not None and not isinstance(value, YMap):
            raise self.error(key, "E204", f"{self.where}.{key}: expected a mapping")
        return Settings(value, f"{self.where}.{key}", self.file, self.loc_of(key))

    def done(self, allowed_extra: tuple[str, ...] = ()) -> None:
        for key in self.data:
            if key not in self.used and key not in allowed_extra:
                known = sorted(self.used | set(allowed_extra))
                raise DiagnosticError(Diagnostic.at(self.data.key_loc(key), "error", "E201",
                                                    f"{self.where}: unknown key {key!r}", u.suggest(str(key), known)))


def at_setpoint(positions, setpoint, tolerances) -> bool:
    """Whether every frame reads within its tolerance of its setpoint, the short way round (rad):
    the runtime's motion-complete rule and the checker's model of it, computed the same way."""
    for p, s, tol in zip(positions, setpoint, tolerances):
        if not abs((float(p) - float(s) + math.pi) % (2 * math.pi) - math.pi) <= tol:
            return False
    return True


TRAVEL_TOL = 1e-12  # rad: a target computed as pose + step may land a rounding beyond the limit
RATE_TOL = 1e-9  # relative: a rate written in deg/s comes back from radians a rounding above max_rate


@frozen
class Gimbal:
    name: str  # outer | middle | inner
    axis: str  # body axis it turns about: x | y | z
    sign: int  # +1 | -1
    travel: tuple[float, float] | None  # rad; None = continuous
    max_rate: float  # rad/s
    max_accel: float  # rad/s^2
    resolution: float  # rad: the smallest step the table can command and resolve
    accuracy: float  # rad

    def within_travel(self, target: float) -> bool:
        """Whether `target` (rad) is inside the frame's travel (always, for a continuous frame): the
        one limit check of the checker (E401), the simulated table and the emulators."""
        return self.travel is None or self.travel[0] - TRAVEL_TOL <= target <= self.travel[1] + TRAVEL_TOL

    def rate_allowed(self, rate: float) -> bool:
        """Whether a commanded rate (rad/s) is positive and within max_rate (checker E403, simulator,
        emulators)."""
        return 0.0 < rate <= self.max_rate * (1.0 + RATE_TOL)

    def setpoint_tolerance(self, distance: float) -> float:
        """How near its setpoint the frame must read for a move of `distance` (rad) to count as made
        when the table never reported motion: half the move, at most the accuracy, at least the
        resolution (the runtime's motion-complete rule, and the checker's estimate of it)."""
        return max(self.resolution, min(self.accuracy, abs(distance) / 2.0))

    def move_time(self, distance: float, rate: float | None = None) -> float:
        """Time of a rest-to-rest move under the rate and acceleration limits (triangular when short).

        The checker's duration estimate and the runtime's motion timeout both use it, so that the two
        cannot disagree on how long a move takes.
        """
        distance = abs(distance)
        v_max = min(rate, self.max_rate) if rate else self.max_rate
        if distance <= 0:
            return 0.0
        if distance <= v_max * v_max / self.max_accel:
            return 2.0 * math.sqrt(distance / self.max_accel)
        return distance / v_max + v_max / self.max_accel


@frozen
class GyroNoise:
    """A gyro triad's declared noise (`imu.gyro`, docs/gyro.md): what check and the reports take its
    σ from, as `imu.noise` is for the accelerometers."""

    arw: float  # rad/√s, angle random walk: the white rate noise's density (σ of a T-second mean: arw/√T)
    bias_instability: float | None = None  # rad/s, the flicker floor of the Allan deviation


@frozen
class Station:
    name: str
    file: str
    title: str
    gimbals: tuple[Gimbal, Gimbal, Gimbal]
    mounting: np.ndarray = field(repr=False)
    output: str  # specific-force | gravity-vector
    local_g: float  # in units of standard gravity
    imu_rate: float  # Hz
    # imu.noise's own terms (engine/model/noise_section.py); its density (g/√Hz, one-sided white noise)
    # is what the simulator generates
    noise: NoiseModel
    # per axis, for check's and the reports' σ: `noise` itself, or the fit `imu.noise.from:` names
    noise_models: dict[str, NoiseModel] = field(repr=False, compare=False)
    imu_resolution: float  # g, the triad's resolution (dead band of the simulator)
    scan_period: float  # s
    settle_time: float  # s, default settling after a move
    table_driver: str
    imu_driver: str
    table: Settings = field(repr=False, compare=False)  # the table section, for the driver to read
    imu: Settings = field(repr=False, compare=False)  # the imu section, for the driver to read
    safe_state: tuple[str, ...] = ("stop", "hold")
    # s: how long the safe state retries a command whose link is down (reopening it before each try)
    safe_state_retry_s: float = 10.0
    watchdog_overruns: int = 10
    source: str = field(default="", repr=False, compare=False)
    # s: the longest a procedure may keep the station (check: E411; the runtime refuses longer waits)
    max_duration: float = 7 * 86400.0
    imu_lsb: float = 0.0  # g, the output's step (LSB) as declared by `imu.lsb`; 0: not quantised
    unit: str | None = None  # serial number of the unit mounted on the station (docs/history.md)
    database: str | None = None  # the run history's URL or SQLite path (docs/history.md)
    # the file `imu.noise.from:` names, None without one (a run copies it: run_folder.STATION_INPUTS)
    noise_from: str | None = field(default=None, compare=False)
    # the files read instead of those the station names: {"noise_from" | "imu_calibration": path}, a
    # run folder's copies (run_folder.load_run_station)
    copies: dict = field(default_factory=dict, repr=False, compare=False)
    # `table.errors`: the table's own errors as the lab believes them (engine/model/table_errors/model.py);
    # None when the station declares none
    table_errors: TableErrors | None = None
    latitude: float | None = None  # rad, north positive: the earth's rate seen on the table (docs/gyro.md)
    gyro: GyroNoise | None = None  # the unit's gyro triad (`imu.gyro`); None: an accelerometer-only unit
    # `imus:` (several units on the table): each unit's view, the station with that unit as its `imu:`
    # and its serial as `unit` (the checker, the analysis and the reports run on a view unchanged). The
    # station's own imu fields are its first unit's. Empty on a station with one `imu:`.
    units: tuple = field(default=(), repr=False, compare=False)
    unit_name: str | None = None  # the unit's key under `imus:` in a view; None otherwise
    # every unit's noise models, on the station and on each view: what one table motion serves is decided
    # for all of them (a measure's default design, engine/core/interpreter.py); empty with one `imu:`
    unit_noise_models: tuple = field(default=(), repr=False, compare=False)

    @property
    def geometry(self) -> Geometry:
        """The chain the model computes with: the declared table errors composed in."""
        return Geometry(
            axes=tuple(AXIS_INDEX[g.axis] for g in self.gimbals),
            signs=tuple(g.sign for g in self.gimbals),
            mounting=self.mounting,
            f_n=output_vector(self.output, self.local_g),
            errors=self.table_errors,
        )

    @property
    def ideal_geometry(self) -> Geometry:
        """The chain without the declared errors (a simulator composes its own truth into it)."""
        return replace(self.geometry, errors=None)

    @property
    def multi_unit(self) -> bool:
        return bool(self.units)

    def unit_view(self, unit_name: str | None) -> "Station":
        """What a command of one unit computes with: the named unit's view, the first unit's when none is
        named (KeyError for a name the station does not have); a station with one `imu:` is itself."""
        if not self.units:
            if unit_name is not None:
                raise KeyError(unit_name)
            return self
        return self.units[0] if unit_name is None else self.view(unit_name)

    def view(self, unit_name: str) -> "Station":
        """The view of one unit of an `imus:` station (KeyError for a name it does not have)."""
        for v in self.units:
            if v.unit_name == unit_name:
                return v
        raise KeyError(unit_name)

    def gimbal(self, name: str) -> Gimbal:
        return self.gimbals[FRAMES.index(name)]

    @property
    def simulated(self) -> bool:
        return self.table_driver == "sim" and self.imu_driver == "sim"


TABLE_DRIVERS = ("sim", "modbus", "scpi", "acutrol")
IMU_DRIVERS = ("sim", "serial")


STATION_SUFFIXES = (".yaml", ".yml")
NOT_A_MAPPING = "a station file is a YAML mapping (tiltlab: 1, station: NAME, table: …, imu: …)"


def is_station_name(path: str | Path) -> bool:
    """A station file is named *.yaml or *.yml; anything else (/etc/shadow, /proc/self/environ) is
    never opened, so that no diagnostic can echo a line of it."""
    return Path(path).suffix.lower() in STATION_SUFFIXES


def load_station(path: str | Path, *, copies: dict | None = None) -> Station:
    name = str(path)
    if not is_station_name(path):
        raise DiagnosticError(Diagnostic.at(Loc(name, 1, 1), "error", "E200",
                                            "not a station file: its name does not end in .yaml or .yml (not read)",
                                            NOT_A_MAPPING, quote=False))
    try:
        text = read_source(path)
    except DiagnosticError as e:  # not UTF-8, too large: its lines are not a station's to show
        raise DiagnosticError([replace(d, quote=False) for d in e.diagnostics]) from None
    return parse_station(text, name, copies=copies)


def parse_station(text: str, file: str = "<station>", *, copies: dict | None = None) -> Station:
    """`copies`: the files to read instead of those the station names relative to `file`,
    {"noise_from": for `imu.noise.from`, "imu_calibration": for `imu.calibration`} (a run folder's
    copies of them, run_folder.STATION_INPUTS)."""
    copies = {k: str(v) for k, v in (copies or {}).items()}
    try:
        doc = load_text(text, file)
    except DiagnosticError:
        if _starts_as_mapping(text):  # a station file with a YAML mistake: show the line
            raise
        raise _not_a_station(file, Loc(file, 1, 1)) from None
    if doc is None:
        raise DiagnosticError(Diagnostic.at(Loc(file, 1, 1), "error", "E200", "station file is empty"))
    if not isinstance(doc, YMap):
        raise _not_a_station(file, getattr(doc, "span", Span(file, 1, 1)).loc)
    if "procedure" in doc or "steps" in doc:  # a common slip: the procedure given where its station belongs
        key = "procedure" if "procedure" in doc else "steps"
        raise DiagnosticError(Diagnostic.at(doc.key_loc(key), "error", "E200",
                                            f"this is a procedure file, not a station file (it has `{key}:`)",
                                            "give the station file, e.g. procedures/stations/paper.yaml; the "
                                            "procedure's own `station:` names it", len(key)))
    if "tiltlab" not in doc and "station" not in doc:  # some other YAML mapping (or /etc/shadow, which parses as one)
        raise _not_a_station(file, doc.span.loc)
    top = Settings(doc, "station", file)
    version = top.number("tiltlab", required=True, integer=True)
    if version != 1:
        raise top.error("tiltlab", "E200", f"unsupported station format version {version}; this tiltlab reads version 1")
    name = top.string("station", required=True)
    title = top.string("title", name)
    scan_period = top.quantity("scan_period", u.TIME, "10 ms")
    if not 1e-4 <= scan_period <= 1.0:
        raise top.error("scan_period", "E206", "scan_period must be between 0.1 ms and 1 s")
    watchdog = top.number("watchdog_overruns", 10, integer=True)
    if not 1 <= watchdog <= 1_000_000:
        raise top.error("watchdog_overruns", "E206", "watchdog_overruns must be between 1 and 1000000")
    max_duration = top.ranged("max_duration", u.TIME, limits.DEFAULT_MAX_DURATION)
    safe_state = _safe_state(top)
    safe_state_retry = top.ranged("safe_state_retry", u.TIME, "10 s")
    unit = top.string("unit")
    database = top.string("database")
    latitude = top.ranged("latitude", u.ANGLE, "0 deg") if top.has("latitude") else None

    table = top.section("table")
    if not table.has("frames"):
        raise table.error(None, "E202", "station.table: missing 'frames' (outer, middle, inner)")
    table_driver = table.string("driver", "sim", choices=TABLE_DRIVERS)
    gimbals = _gimbals(table.section("frames"))
    settle_time = table.ranged("settle", u.TIME, "2 s")

    if top.has("imu") and top.has("imus"):
        raise DiagnosticError(Diagnostic.at(doc.key_loc("imus"), "error", "E213",
                                            "station: `imu:` and `imus:` together; a station has one unit "
                                            "(`imu:`) or several (`imus:`)",
                                            "move the `imu:` section under `imus:` as one more unit", 4))
    first_section = None
    unit_sections: list[tuple[str, Settings]] = []
    if top.has("imus"):
        unit_sections = _unit_sections(top)
        first_section = unit_sections[0][1]
    imu = first_section if first_section is not None else top.section("imu")
    # a unit of `imus:` reads its own files (the run folder's copies are those of a single `imu:`)
    fields = _imu_fields(imu, file, {} if unit_sections else copies, latitude)
    serial = fields.pop("unit_serial", None)
    table_errors = None
    if table.has("errors"):
        declared = read_table_errors(table.section("errors"), tuple(AXIS_INDEX[g.axis] for g in gimbals),
                                     fields["local_g"])
        table_errors = declared if declared.declared else None
    top.done(allowed_extra=())
    station = Station(
        name=name, file=file, title=title, gimbals=gimbals,
        scan_period=scan_period, settle_time=settle_time, table_driver=table_driver,
        table=table, imu=imu, safe_state=safe_state, safe_state_retry_s=safe_state_retry,
        watchdog_overruns=watchdog, source=text,
        max_duration=max_duration,
        unit=unit, database=database, copies=copies,
        table_errors=table_errors,
        latitude=latitude, **fields,
    )
    if not unit_sections:
        return station
    views = [replace(station, unit=serial, unit_name=unit_sections[0][0])]
    for unit_name, section in unit_sections[1:]:
        unit_fields = _imu_fields(section, file, {}, latitude)
        views.append(replace(station, imu=section, unit=unit_fields.pop("unit_serial"), unit_name=unit_name,
                             **unit_fields))
    models = tuple(v.noise_models for v in views)
    return replace(station, units=tuple(replace(v, unit_noise_models=models) for v in views), unit_noise_models=models)


UNIT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def _unit_sections(top: Settings) -> list[tuple[str, Settings]]:
    """`imus: {NAME: {unit: SERIAL, ...an imu section}}`: each unit's name (a folder name: it names
    the unit's samples in the run folder) and section, in the file's order; two units with one serial
    are an error at the second."""
    raw = top.raw("imus")
    if not isinstance(raw, YMap) or not raw:
        raise top.error("imus", "E204", "station.imus: expected a mapping of units, NAME: {unit: SERIAL, ...}")
    out, serials = [], {}
    for key in raw:
        if not isinstance(key, str) or not UNIT_NAME.fullmatch(key):
            raise DiagnosticError(Diagnostic.at(raw.key_loc(key), "error", "E205",
                                                f"station.imus: {key!r} is not a unit name",
                                                "letters, digits, '_', '-' and '.', starting with a letter or "
                                                "a digit (it names the unit's folder in the run folder)"))
        if not isinstance(raw[key], YMap):
            raise DiagnosticError(Diagnostic.at(raw.value_loc(key), "error", "E204",
                                                f"station.imus.{key}: expected an imu section with its `unit:`"))
        s = Settings(raw[key], f"station.imus.{key}", top.file, raw.key_loc(key))
        serial = s.string("unit", required=True)
        if serial in serials:
            raise s.error("unit", "E213", f"station.imus.{key}: unit {serial} is also unit {serials[serial]!r}",
                          "each unit on the table has its own serial number")
        serials[serial] = key
        out.append((key, s))
    return out


def _imu_fields(imu: Settings, file: str, copies: dict, latitude: float | None) -> dict:
    """The Station fields one imu section gives (`imu:`, or one unit of `imus:`)."""
    imu_driver = imu.string("driver", "sim", choices=IMU_DRIVERS)
    mounting = _mounting(imu, "mounting")
    output = imu.string("output", "specific-force", choices=OUTPUTS)
    local_g = imu.quantity("local_g", u.ACCELERATION, "9.80665 m/s^2") / u.STANDARD_GRAVITY
    if not 0.5 < local_g < 1.5:
        raise imu.error("local_g", "E206", f"local_g of {local_g:.4f} g is not a value of gravity on Earth")
    rate = imu.quantity("rate", u.FREQUENCY, "200 Hz")
    if not 0.1 <= rate <= 100_000:
        raise imu.error("rate", "E206", f"{imu.where.removeprefix('station.')}.rate must be between 0.1 Hz and 100 kHz")
    noise = imu.section("noise")
    noise_model, noise_models = read_noise(noise, file, copies.get("noise_from"))
    ref = noise.raw("from")
    resolution = imu.ranged("resolution", u.ACCELERATION, "0 g", "imu.resolution") / u.STANDARD_GRAVITY
    # the output's step as the lab declares it (not imu.noise.quantisation, the Allan Q term)
    lsb = imu.ranged("lsb", u.ACCELERATION, "0 g", "imu.lsb") / u.STANDARD_GRAVITY
    gyro = _gyro(imu, latitude)
    out = dict(imu_driver=imu_driver, mounting=mounting, output=output, local_g=local_g, imu_rate=rate,
               noise=noise_model, noise_models=noise_models, imu_resolution=resolution, imu_lsb=lsb,
               noise_from=str(from_path(str(ref), file)) if ref is not None else None, gyro=gyro)
    if imu.where.startswith("station.imus."):  # read (and checked) by _unit_sections
        out["unit_serial"] = imu.string("unit")
    return out


def _gyro(imu: Settings, latitude: float | None) -> GyroNoise | None:
    """`imu.gyro: {arw: 0.005 deg/sqrt(h), bias_instability: 0.01 deg/h}`, None where the unit has no
    gyro. A gyro on a table always sees the earth's rate, so its station must say where it is."""
    if not imu.has("gyro"):
        return None
    s = imu.section("gyro")
    if latitude is None:
        raise s.error(None, "E202", "station: a unit with a gyro (imu.gyro) needs the station's 'latitude' "
                                    "(the earth's rate it sees), e.g. latitude: 48.1 deg")
    arw = s.within("arw", s.quantity("arw", u.ANGLE_RANDOM_WALK, required=True), "gyro.arw")
    bi = s.quantity("bias_instability", u.ANGULAR_RATE)
    if bi is not None:
        s.within("bias_instability", bi, "gyro.bias_instability")
    s.done()
    return GyroNoise(arw=arw, bias_instability=bi)


def _not_a_station(file: str, loc: Loc) -> DiagnosticError:
    """A file that is no YAML mapping is not a station file, whatever its name: said without a word of
    its contents (neither its lines nor the YAML parser's message, which may quote a token)."""
    return DiagnosticError(Diagnostic.at(loc, "error", "E200", f"not a station file: {NOT_A_MAPPING}",
                                         quote=False))


def _starts_as_mapping(text: str) -> bool:
    """Whether the YAML document's first node is a mapping (the parser's events, up to that node)."""
    try:
        for ev in yaml.parse(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
            if isinstance(ev, (yaml.ScalarEvent, yaml.SequenceStartEvent, yaml.AliasEvent)):
                return False
            if isinstance(ev, yaml.MappingStartEvent):
                return True
    except yaml.YAMLError:
        return False
    return False


SAFE_ACTIONS = ("stop", "hold", "disable", "home", "stop imu")


def _safe_state(top: Settings) -> tuple[str, ...]:
    raw = top.raw("safe_state", None)
    if raw is None:
        return ("stop", "hold")
    if not isinstance(raw, YSeq) or not all(isinstance(x, str) for x in raw):
        raise top.error("safe_state", "E204", "safe_state: expected a list of actions such as [stop, hold]")
    for i, action in enumerate(raw):
        if action not in SAFE_ACTIONS:
            raise DiagnosticError(Diagnostic.at(raw.item_loc(i), "error", "E205",
                                                f"safe_state: unknown action {action!r} (one of {', '.join(SAFE_ACTIONS)})",
                                                u.suggest(action, SAFE_ACTIONS)))
    return tuple(raw)


def _gimbals(frames: Settings) -> tuple[Gimbal, Gimbal, Gimbal]:
    for key in frames.data:
        if key not in FRAMES:
            raise DiagnosticError(Diagnostic.at(frames.data.key_loc(key), "error", "E207",
                                                f"unknown frame {key!r}; frames are outer, middle, inner",
                                                u.suggest(str(key), FRAMES)))
    out = []
    for name in FRAMES:
        if name not in frames.data:
            raise frames.error(None, "E202", f"station.table.frames: missing frame '{name}'")
        s = frames.section(name)
        axis_spec = s.string("axis", required=True)
        sign = -1 if axis_spec.startswith("-") else 1
        axis = axis_spec[1:] if axis_spec[:1] in ("+", "-") else axis_spec  # one sign at most: "+-y" is a typo
        if axis not in AXES:
            raise s.error("axis", "E208", f"unknown axis {axis_spec!r} for frame {name}; use x, y or z (optionally signed, e.g. -y)",
                          u.suggest(axis, AXES))
        travel = _travel(s)
        out.append(Gimbal(
            name=name, axis=axis, sign=sign, travel=travel,
            max_rate=s.ranged("max_rate", u.ANGULAR_RATE, "20 deg/s"),
            max_accel=s.ranged("max_accel", u.ANGULAR_ACCELERATION, "20 deg/s^2"),
            resolution=s.ranged("resolution", u.ANGLE, "0.1 arcsec"),
            accuracy=s.ranged("accuracy", u.ANGLE, "1 arcsec"),
        ))
        s.done()
    return tuple(out)  # type: ignore[return-value]


def _travel(s: Settings) -> tuple[float, float] | None:
    raw = s.raw("travel", "continuous")
    if raw == "continuous":
        return None
    if not isinstance(raw, YSeq) or len(raw) != 2:
        raise s.error("travel", "E204", f"{s.where}.travel: expected 'continuous' or [min, max] with units, e.g. [-90 deg, 90 deg]")
    lo_hi = []
    for i, item in enumerate(raw):
        try:
            lo_hi.append(u.parse_quantity(item, u.ANGLE, what=f"{s.where}.travel").value)
        except u.UnitError as e:
            raise DiagnosticError(Diagnostic.at(raw.item_loc(i), "error", "E203", str(e), e.hint)) from None
        where = limits.outside("travel", lo_hi[-1])
        if where is not None:
            raise DiagnosticError(Diagnostic.at(raw.item_loc(i), "error", "E206",
                                                f"{s.where}.travel: each end must be {where}"))
    if lo_hi[0] >= lo_hi[1]:
        raise s.error("travel", "E206", f"{s.where}.travel: minimum must be below maximum")
    return (lo_hi[0], lo_hi[1])


# A mounting matrix is a rotation when every element of M·Mᵀ − I and det M − 1 are within this
# (docs/stations.md says so): 7 decimals of cos 45° pass, 5 do not.
MOUNTING_TOL = 1e-6


def _mounting(imu: Settings, key: str) -> np.ndarray:
    """IMU axes in inner-frame axes: `{x: +x, y: -z, z: +y}` or a 3x3 matrix (rows = IMU axes)."""
    raw = imu.raw(key, None)
    loc = imu.loc_of(key)
    if raw is None:
        return np.eye(3)
    if isinstance(raw, YMap):
        m = np.zeros((3, 3))
        for k in raw:
            if k not in AXES:
                raise DiagnosticError(Diagnostic.at(raw.key_loc(k), "error", "E208",
                                                    f"mounting: unknown IMU axis {k!r}; use x, y, z", u.suggest(str(k), AXES)))
        for i, axis in enumerate(AXES):
            if axis not in raw:
                raise DiagnosticError(Diagnostic.at(loc, "error", "E202", f"mounting: missing IMU axis '{axis}'"))
            spec = str(raw[axis]).strip()
            sign = -1.0 if spec.startswith("-") else 1.0
            name = spec[1:] if spec[:1] in ("+", "-") else spec
            if name not in AXES:
                raise DiagnosticError(Diagnostic.at(raw.value_loc(axis), "error", "E208",
                                                    f"mounting: {spec!r} is not an inner-frame axis (+x, -y, …)",
                                                    u.suggest(name, AXES)))
            m[i, AXIS_INDEX[name]] = sign
    elif isinstance(raw, YSeq):
        try:
            m = np.array([[float(v) for v in row] for row in raw], dtype=float)
        except (TypeError, ValueError):
            raise DiagnosticError(Diagnostic.at(loc, "error", "E204", "mounting: a matrix is three rows of three numbers")) from None
        if m.shape != (3, 3):
            raise DiagnosticError(Diagnostic.at(loc, "error", "E204", "mounting: a matrix is three rows of three numbers"))
    else:
        raise DiagnosticError(Diagnostic.at(loc, "error", "E204", "mounting: expected an axis map {x: +x, y: +y, z: +z} or a 3x3 matrix"))
    off = float(np.max(np.abs(m @ m.T - np.eye(3))))
    det = float(np.linalg.det(m))
    if not (off <= MOUNTING_TOL and abs(det - 1.0) <= MOUNTING_TOL):
        if math.isclose(det, -1.0, abs_tol=MOUNTING_TOL) and off <= MOUNTING_TOL:
            why, hint = "it mirrors the axes (det = -1)", "a right-handed IMU needs det(M) = +1; flip the sign of one axis"
        else:
            why = f"it is not orthonormal (the largest element of M·Mᵀ − I is {off:.2g}, det M = {det:.7g})"
            hint = ((f"every element of M·Mᵀ − I must be within {MOUNTING_TOL:g}: write the entries to 7 decimals "
                     "(cos 45° = 0.7071068; 0.70711 is off by 1.4e-5)") if off < 1e-3 else
                    "the rows must be unit vectors at right angles to each other (no axis repeated)")
        raise DiagnosticError(Diagnostic.at(loc, "error", "E209", f"mounting is not a rotation: {why}", hint))
    return m
