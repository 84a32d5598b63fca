"""The simulated drivers' settings, read and checked from a station file without the simulators.

`tiltlab check` validates a simulated station's `table.sim:`, `imu.sim:` and `imu.noise:` sections
(drivers/factory.py) and builds no simulator: these classes are all it needs, so the check does not
import the simulators' physics (drivers/sim/table.py, drivers/sim/imu.py), which read them from here.
Keys and units: docs/stations.md, "Simulated drivers".
"""

from __future__ import annotations

import math
from fractions import Fraction as F

import numpy as np

from tiltlab.drivers.gather import Gather
from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.lang import units as u
from tiltlab.engine.model.gimbal import AXES
from tiltlab.engine.model.noise_section import KEYS as NOISE_KEYS
from tiltlab.engine.model.station import AXIS_INDEX, Settings, Station
from tiltlab.engine.model.table_errors.model import TableErrors
from tiltlab.engine.model.table_errors.section import read_table_errors

G = u.STANDARD_GRAVITY
DRIFT_MODELS = ("none", "random-walk", "gauss-markov")
MISALIGNMENT_KEYS = ("xy", "xz", "yx", "yz", "zx", "zy")


def _dim(length=0, time=0, angle=0, temperature=0):
    return (F(length), F(time), F(angle), F(temperature))


TEMPERATURE_RATE = _dim(temperature=1, time=-1)
PER_ACCELERATION = _dim(length=-1, time=2)  # K2: g/g², written e.g. `20 ug/g^2`
RANDOM_WALK_DIM = _dim(length=1, time=-2.5)


@frozen
class GyroSimParams:
    """`imu.sim.gyro`: the simulated gyro triad's errors, output = (1 + s)·(I + M)·ω + K2∘ω² + b + G∘f
    + white noise, ω the body's inertial rate in IMU axes and f the specific force (docs/gyro.md)."""

    bias: np.ndarray  # (3,) rad/s
    scale_factor: np.ndarray  # (3,) dimensionless error
    misalignment: np.ndarray  # (3, 3) rad, zero diagonal (M[i, j]: axis i's sensitivity to rate along j)
    k2: np.ndarray  # (3,) s/rad, second-order coefficient on each axis's own input rate
    noise: float  # rad/√s, angle random walk (per-sample σ = noise·√rate)
    g_sensitivity: np.ndarray  # (3,) rad/s per g of specific force along the axis itself

    @classmethod
    def read(cls, g: Gather, s: Settings) -> "GyroSimParams":
        bias = g(lambda: _per_axis(s, "bias", u.ANGULAR_RATE), np.zeros(3))
        sf = g(lambda: _per_axis(s, "scale_factor", u.DIMENSIONLESS), np.zeros(3))
        mis = _misalignment(g, s)
        k2 = g(lambda: _per_axis(s, "k2", u.PER_ANGULAR_RATE), np.zeros(3))
        noise = g(lambda: s.quantity("noise", u.ANGLE_RANDOM_WALK, "0 deg/sqrt(h)"), 0.0)
        if noise < 0:
            g.add(s.error("noise", "E206", f"{s.where}.noise must not be negative"))
            noise = 0.0
        gs = g(lambda: _per_axis(s, "g_sensitivity", u.RATE_PER_ACCELERATION), np.zeros(3)) * G
        g(s.done)
        return cls(bias=bias, scale_factor=sf, misalignment=mis, k2=k2, noise=noise, g_sensitivity=gs)


@frozen
class TableSimParams:
    settle_tau: float  # s, time constant of the decaying oscillation after arrival
    settle_freq: float  # Hz, frequency of that oscillation
    overshoot: float  # fraction of the move's length
    max_overshoot: float  # rad, cap of the overshoot amplitude
    tolerance: float  # rad, in-position window
    dwell: float  # s, time inside the window before in_position is reported
    position_error: bool = False  # simulate each frame's angle-dependent error within its accuracy
    # `table.sim.errors`: the simulated table's own errors, its truth (engine/model/table_errors/model.py)
    errors: TableErrors = TableErrors()

    @classmethod
    def from_station(cls, station: Station) -> "TableSimParams":
        """Read (and check) `table.sim`; unknown keys are errors with file:line:col."""
        g = Gather()
        s = g.section(station.table, "sim")
        defaults = {"settle_tau": "0.2 s", "settle_freq": "4 Hz", "overshoot": "0.1 %", "max_overshoot": "5 arcsec",
                    "tolerance": "0.5 arcsec", "dwell": "0.1 s"}
        dims = {"settle_tau": u.TIME, "settle_freq": u.FREQUENCY, "overshoot": u.DIMENSIONLESS,
                "max_overshoot": u.ANGLE, "tolerance": u.ANGLE, "dwell": u.TIME}
        values = {}
        for key, default in defaults.items():
            fallback = u.parse_quantity(default, dims[key]).value
            values[key] = g(lambda: s.quantity(key, dims[key], default), fallback)
        for key in ("settle_tau", "settle_freq", "tolerance"):
            if values[key] <= 0:
                g.add(s.error(key, "E206", f"{s.where}.{key} must be positive"))
        for key in ("overshoot", "max_overshoot", "dwell"):
            if values[key] < 0:
                g.add(s.error(key, "E206", f"{s.where}.{key} must not be negative"))
        position_error = g(lambda: s.boolean("position_error", False), False)
        errors = TableErrors()
        if s.has("errors"):
            axes = tuple(AXIS_INDEX[gb.axis] for gb in station.gimbals)
            errors = g(lambda: read_table_errors(s.section("errors"), axes, stated=False), errors)
        g(s.done)
        g.done()
        return cls(position_error=position_error, errors=errors, **values)


@frozen
class ImuSimParams:
    rate: float  # Hz
    resolution: float  # g, width of the play
    density: float  # g/sqrt(Hz), one-sided white noise
    breakaway_rate: float  # rad/s
    bias: np.ndarray  # (3,) g
    scale_factor: np.ndarray  # (3,) dimensionless error
    misalignment: np.ndarray  # (3, 3) rad, zero diagonal
    k2: np.ndarray  # (3,) g/g², second-order coefficient on each axis's own input
    bias_tc: np.ndarray  # (3,) g/degC
    drift_model: str
    random_walk: float  # g/sqrt(s)
    drift_sigma: float  # g, Gauss–Markov steady-state σ
    drift_tau: float  # s, Gauss–Markov correlation time
    temp_value: float  # degC at start
    temp_drift: float  # degC/s
    temp_reference: float  # degC, where the temperature coefficient is zero
    temp_resolution: float  # degC, quantum of the reported temperature
    lsb: float  # g, output quantum (0 = none)
    # the gyro triad's errors where the unit has one (station `imu.gyro`), else None: the batch's
    # gyro is then the table's rate alone, a perfect gyro with no earth rate
    gyro: GyroSimParams | None = None

    @classmethod
    def from_station(cls, station: Station) -> "ImuSimParams":
        """Read (and check) `imu.sim` and `imu.noise`; unknown keys are errors with file:line:col."""
        g = Gather()
        noise = g.section(station.imu, "noise")
        density = station.noise.density  # read (and checked) with the station
        g(lambda: noise.done(allowed_extra=NOISE_KEYS))  # the model's terms: read by the station
        s = g.section(station.imu, "sim")
        breakaway = g(lambda: s.quantity("breakaway_rate", u.ANGULAR_RATE, "1 deg/s"), math.radians(1.0))
        bias = g(lambda: _per_axis(s, "bias", u.ACCELERATION), np.zeros(3)) / G
        sf = g(lambda: _per_axis(s, "scale_factor", u.DIMENSIONLESS), np.zeros(3))
        tc = g(lambda: _per_axis(s, "bias_tc", u.ACCEL_PER_TEMPERATURE), np.zeros(3)) / G
        mis = _misalignment(g, s)
        k2 = g(lambda: _per_axis(s, "k2", PER_ACCELERATION), np.zeros(3)) * G
        d = g.section(s, "drift")
        model = g(lambda: d.string("model", "none", choices=DRIFT_MODELS), "none")
        rw = g(lambda: d.quantity("random_walk", RANDOM_WALK_DIM, "0 ug/sqrt(s)"), 0.0) / G
        sigma = g(lambda: d.quantity("sigma", u.ACCELERATION, "0 ug"), 0.0) / G
        tau = g(lambda: d.quantity("tau", u.TIME, "600 s"), 600.0)
        if g(d.done, False) is not False:  # a misspelt key is the likelier cause of a "missing" one
            if model == "random-walk" and not d.has("random_walk"):
                g.add(d.error(None, "E202", f"{d.where}: a random-walk drift needs 'random_walk' (e.g. 0.01 ug/sqrt(s))"))
            if model == "gauss-markov" and not d.has("sigma"):
                g.add(d.error(None, "E202", f"{d.where}: a Gauss-Markov drift needs 'sigma' and 'tau' (e.g. 0.5 ug, 600 s)"))
        if tau <= 0:
            g.add(d.error("tau", "E206", f"{d.where}.tau must be positive"))
            tau = 600.0
        if rw < 0 or sigma < 0:
            g.add(d.error("random_walk" if rw < 0 else "sigma", "E206", f"{d.where}: drift parameters must not be negative"))
        t = g.section(s, "temperature")
        value = g(lambda: t.quantity("value", u.TEMPERATURE, "25 degC"), 25.0)
        temp_drift = g(lambda: t.quantity("drift", TEMPERATURE_RATE, "0 degC/h"), 0.0)
        reference = g(lambda: t.quantity("reference", u.TEMPERATURE, f"{value} degC"), value)
        temp_res = g(lambda: t.quantity("resolution", u.TEMPERATURE, "0.01 degC"), 0.01)
        if temp_res < 0:
            g.add(t.error("resolution", "E206", f"{t.where}.resolution must not be negative"))
        g(t.done)
        lsb = g(lambda: s.quantity("lsb", u.ACCELERATION, "0 g"), 0.0) / G
        if lsb < 0:
            g.add(s.error("lsb", "E206", f"{s.where}.lsb must not be negative"))
        if breakaway <= 0:
            g.add(s.error("breakaway_rate", "E206", f"{s.where}.breakaway_rate must be positive"))
        gyro = None
        if s.has("gyro"):
            gs = g.section(s, "gyro")
            if station.gyro is None:
                g.add(gs.error(None, "E202", f"{gs.where}: the unit has no gyro triad; declare it with imu.gyro "
                                             "(its noise, e.g. gyro: {arw: 0.005 deg/sqrt(h)})"))
            else:
                gyro = GyroSimParams.read(g, gs)
        elif station.gyro is not None:
            gyro = GyroSimParams(bias=np.zeros(3), scale_factor=np.zeros(3), misalignment=np.zeros((3, 3)),
                                 k2=np.zeros(3), noise=0.0, g_sensitivity=np.zeros(3))
        g(s.done)
        g.done()
        return cls(rate=station.imu_rate, resolution=station.imu_resolution, density=density,
                   breakaway_rate=breakaway, bias=bias, scale_factor=sf, misalignment=mis, k2=k2, bias_tc=tc,
                   drift_model=model, random_walk=rw, drift_sigma=sigma, drift_tau=tau,
                   temp_value=value, temp_drift=temp_drift, temp_reference=reference,
                   temp_resolution=temp_res, lsb=lsb, gyro=gyro)


def validate_sim_section(station: Station, kind: str) -> None:
    """A hardware station's `table.sim:` or `imu.sim:` (`kind`), the physics its emulator runs
    (docs/stations.md), checked as the simulator reads it, by that part's driver; a section the
    station does not have is not looked for."""
    if kind == "table" and station.table.has("sim"):
        TableSimParams.from_station(station)
    if kind == "imu" and station.imu.has("sim"):
        ImuSimParams.from_station(station)


def _misalignment(g: Gather, s: Settings) -> np.ndarray:
    """`misalignment: {xy: 50 urad, …}` (MISALIGNMENT_KEYS, missing ones 0) as M, rad."""
    mis = np.zeros((3, 3))
    m = g.section(s, "misalignment")
    for key in MISALIGNMENT_KEYS:
        mis[AXES.index(key[0]), AXES.index(key[1])] = g(lambda: m.quantity(key, u.ANGLE, "0 rad"), 0.0)
    g(m.done)
    return mis


def _per_axis(s: Settings, key: str, dim) -> np.ndarray:
    """`key: 5 ug` (all axes) or `key: {x: 5 ug, y: -3 ug}` (missing axes 0), canonical SI."""
    if not s.has(key):
        s.used.add(key)
        return np.zeros(3)
    if isinstance(s.data[key], dict):
        sub = s.section(key)
        zero = {u.ACCELERATION: "0 g", u.ACCEL_PER_TEMPERATURE: "0 g/degC", PER_ACCELERATION: "0 1/g",
                u.ANGULAR_RATE: "0 rad/s", u.PER_ANGULAR_RATE: "0 s/rad",
                u.RATE_PER_ACCELERATION: "0 rad/s/g"}.get(dim, "0")
        out = np.array([sub.quantity(a, dim, zero) for a in AXES])
        sub.done()
        return out
    return np.full(3, s.quantity(key, dim))
