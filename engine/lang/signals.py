"""The names a procedure speaks of, declared once: frames, axes and live signals.

The parser accepts exactly these names, the checker's symbolic station and the runtime's process
image serve exactly these signals, and the model, the drivers and the reports order poses and
readings by FRAMES and AXES. Kept free of numpy so that the parser stays light.
"""

from __future__ import annotations

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.lang import units as u

FRAMES = ("outer", "middle", "inner")  # the order of every pose: (outer, middle, inner)
AXES = ("x", "y", "z")


@frozen
class Signal:
    """A live signal: the process-image attribute that holds it and its dimension (None: a boolean)."""

    attr: str
    dim: tuple | None


SIGNALS: dict[str, Signal] = {
    "table.outer": Signal("outer", u.ANGLE),
    "table.middle": Signal("middle", u.ANGLE),
    "table.inner": Signal("inner", u.ANGLE),
    "table.fault": Signal("fault", None),
    "table.in_position": Signal("in_position", None),
    "imu.x": Signal("ax", u.ACCELERATION),
    "imu.y": Signal("ay", u.ACCELERATION),
    "imu.z": Signal("az", u.ACCELERATION),
    "imu.temp": Signal("temp", u.TEMPERATURE),
    "imu.alive": Signal("alive", None),
    "imu.dropped": Signal("dropped", u.DIMENSIONLESS),
    "clock.t": Signal("t", u.TIME),
}

# Accelerations are kept in g in the process image (as journalled) and scaled to the canonical
# m/s^2 when an expression reads them.
SCALE = {"ax": u.STANDARD_GRAVITY, "ay": u.STANDARD_GRAVITY, "az": u.STANDARD_GRAVITY}


def value(name: str, raw) -> bool | u.Quantity:
    """The value an expression sees for signal `name` whose process-image attribute holds `raw`
    (the runtime's image, or the checker's stand-in). KeyError for an unknown name."""
    sig = SIGNALS[name]
    if sig.dim is None:
        return bool(raw)
    return u.Quantity(float(raw) * SCALE.get(sig.attr, 1.0), sig.dim)
