"""The earth's rate as a table at a latitude sees it.

The navigation frame of engine/model/gimbal.py has z up (f_n = (0, 0, +g) for a specific-force
output); tiltlab puts its x axis north and so its y axis west (docs/gyro.md, "Sign conventions"): a
station's outer frame at zero then has its x axis pointing north. The earth turns about its axis at
the sidereal rate, which in that frame is Ω·(cos φ, 0, sin φ) at latitude φ (north positive).
"""

from __future__ import annotations

import math

import numpy as np

EARTH_RATE = 7.2921150e-5  # rad/s, sidereal (15.041 °/h): IERS's nominal mean angular velocity


def earth_rate_nav(latitude: float) -> np.ndarray:
    """The earth's angular rate in the navigation frame (x north, y west, z up), rad/s."""
    return EARTH_RATE * np.array([math.cos(latitude), 0.0, math.sin(latitude)])
