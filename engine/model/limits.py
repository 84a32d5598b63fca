"""Physical ranges of station settings, and the station-time limit that check and run share.

A station file with `max_rate: 1e-300 deg/s` describes no table: a move would never end. Each quantity
of a station has a range (RANGES, checked at load with the value's place); a procedure whose estimated
station time is above the station's `max_duration` (default 168 h, 7 days) is a check error (E411), and the
runtime refuses a single wait, window or move longer than that before it starts (`too_long`), so a run
reached without the check still cannot hang. Both call the functions here: one rule, one wording.
"""

from __future__ import annotations

import math

from tiltlab.engine.lang import units as u

DEFAULT_MAX_DURATION = "168 h"  # 7 days (tiltlab has no unit `day`)

# setting -> (dimension, lowest, highest), as written in a station file; a value outside is E206
RANGES: dict[str, tuple[u.Dim, str, str]] = {
    "max_rate": (u.ANGULAR_RATE, "1e-4 deg/s", "1e4 deg/s"),
    "max_accel": (u.ANGULAR_ACCELERATION, "1e-4 deg/s^2", "1e5 deg/s^2"),
    "resolution": (u.ANGLE, "1e-4 arcsec", "1 deg"),
    "accuracy": (u.ANGLE, "0 arcsec", "10 deg"),
    "travel": (u.ANGLE, "-3600 deg", "3600 deg"),
    "settle": (u.TIME, "0 s", "1 h"),
    "max_duration": (u.TIME, "1 s", "8784 h"),  # 366 days
    # how long the safe state retries a command whose link is down: meanwhile only the controller's
    # own communication watchdog protects the table (docs/stations.md)
    "safe_state_retry": (u.TIME, "0 s", "1 h"),
    "noise.density": (u.ACCEL_DENSITY, "0 ug/sqrt(Hz)", "1 g/sqrt(Hz)"),
    "imu.resolution": (u.ACCELERATION, "0 g", "1 g"),
    "imu.lsb": (u.ACCELERATION, "0 g", "1 g"),
    "latitude": (u.ANGLE, "-90 deg", "90 deg"),
    # a gyro triad's declared noise (imu.gyro): from navigation grade to the coarsest MEMS part
    "gyro.arw": (u.ANGLE_RANDOM_WALK, "0 deg/sqrt(h)", "100 deg/sqrt(h)"),
    "gyro.bias_instability": (u.ANGULAR_RATE, "0 deg/h", "1e4 deg/h"),
    # the drivers' waits: a request's timeout, a serial IMU's silence and reconnect period; longer
    # would leave the scan (and the safe state) waiting on a dead link for minutes
    "timeout": (u.TIME, "1 ms", "60 s"),
    "stale_after": (u.TIME, "1 ms", "60 s"),
    "reconnect_every": (u.TIME, "1 ms", "60 s"),
    # the table's own errors (table.errors, table.sim.errors): small angles, the model is exact for any
    "table_errors.angle": (u.ANGLE, "-1 deg", "1 deg"),
    "table_errors.u": (u.ANGLE, "0 arcsec", "1 deg"),
    "table_errors.local_g_uncertainty": (u.ACCELERATION, "0 g", "0.01 g"),
}

# integer settings -> (lowest, highest)
INTEGER_RANGES: dict[str, tuple[int, int]] = {
    "retries": (0, 10),  # each retry may wait a whole timeout: more would hold a dead link for minutes
    "baud": (50, 10_000_000),
    "tcp_port": (1, 65535),
    "harmonic": (1, 360),  # of a frame's angle error (table.errors.angle_error)
}


def bounds(name: str) -> tuple[float, float]:
    """The (lowest, highest) canonical value of a setting of RANGES."""
    dim, lo, hi = RANGES[name]
    return u.parse_quantity(lo, dim).value, u.parse_quantity(hi, dim).value


def outside(name: str, value: float) -> str | None:
    """None when `value` (canonical) is inside the setting's range, else the range as text. NaN and
    infinities are outside every range."""
    lo, hi = bounds(name)
    if lo <= value <= hi:
        return None
    _, lo_text, hi_text = RANGES[name]
    return f"between {lo_text} and {hi_text}"


def too_long(seconds: float, max_duration: float) -> bool:
    """Whether a station time is beyond the limit (an infinite or NaN one always is)."""
    return not seconds <= max_duration


def duration_text(seconds: float) -> str:
    """A station time as a person reads it: `11574 days`, `2.5 h`, `40 s`."""
    if not math.isfinite(seconds):
        return "endless"
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            v = seconds / size
            if v >= 1e6:
                return f"{v:.3g} {unit}"
            return f"{v:,.0f} {unit}" if v >= 1000 else f"{v:.3g} {unit}"
    return f"{seconds:.3g} s"


def too_long_message(what: str, seconds: float, max_duration: float) -> str:
    limit = f"the station's max_duration of {duration_text(max_duration)}"
    if not math.isfinite(seconds):
        return f"{what} would never end (its estimated station time overflows), more than {limit}"
    return f"{what} takes {duration_text(seconds)} of station time, more than {limit}"
