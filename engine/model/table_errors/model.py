"""The turntable's own errors: base tilt, non-orthogonality of consecutive axes, angle-position error
as harmonics of each frame's angle, step repeatability and the uncertainty of local g.

One record serves both sides of a station (docs/stations.md, "The table's errors"): `table.errors`,
what the lab believes, each term with its stated 1σ uncertainty (the expected increments and their
budget, engine/model/table_errors/budget.py), and `table.sim.errors`, the simulator's truth (the same terms, no
uncertainties). The gimbal kinematics compose them exactly (engine/model/gimbal.py, docs/model.md):

    C_n^b = M · R_inner(ai) · N_mi · R_middle(am) · N_om · R_outer(ao) · R_x(tilt_x) · R_y(tilt_y)

with a_k = s_k·(θ_k + e_k(θ_k)) the true angle of frame k (θ_k commanded, s_k its sense), N the small
rotations about the axis normal to two consecutive frames' axes, and e_k(θ) = Σ_h S_h sin(hθ) + C_h
cos(hθ) the frame's angle error. A record whose kinematic terms are all zero changes nothing: the
model then takes its ideal path, bit for bit.

Pure numpy; angles in rad, g in units of standard gravity.
"""

from __future__ import annotations

import numpy as np

from tiltlab.engine.base.frozen import frozen


@frozen
class Harmonic:
    """One harmonic of a frame's angle error: S·sin(hθ) + C·cos(hθ), each coefficient with 1σ `u_rad`
    (a harmonic of amplitude 0 and u > 0 is one the lab knows only the size of, at any phase)."""

    order: int
    sin_rad: float
    cos_rad: float
    u_rad: float = 0.0


NO_HARMONICS: tuple = ((), (), ())


@frozen
class TableErrors:
    # 1σ of where one commanded move lands, per frame (outer, middle, inner); every move draws anew
    step_repeatability_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_rad: tuple[float, float] = (0.0, 0.0)  # the base about navigation x, then y
    tilt_u_rad: float = 0.0  # 1σ of each tilt angle
    # outer–middle, middle–inner: the deviation from 90° about the axis normal to both
    non_orthogonality_rad: tuple[float, float] = (0.0, 0.0)
    non_orthogonality_u_rad: float = 0.0
    angle_error: tuple = NO_HARMONICS  # per frame, a tuple of Harmonic
    local_g_u: float = 0.0  # relative 1σ of local g (a fraction of it)

    @property
    def kinematic(self) -> bool:
        """Whether the believed (or true) table differs from the ideal chain at all."""
        return (any(self.tilt_rad) or any(self.non_orthogonality_rad)
                or any(h.sin_rad or h.cos_rad for hs in self.angle_error for h in hs))

    @property
    def declared(self) -> bool:
        """Whether any term, value or uncertainty, is non-zero."""
        return (self.kinematic or any(self.step_repeatability_rad) or bool(self.tilt_u_rad)
                or bool(self.non_orthogonality_u_rad) or bool(self.local_g_u)
                or any(h.u_rad for hs in self.angle_error for h in hs))

    def angle(self, k: int, theta) -> np.ndarray | float:
        """e_k(θ): true minus commanded angle of frame k at commanded angle θ (rad)."""
        out = 0.0
        for h in self.angle_error[k]:
            x = h.order * np.asarray(theta, dtype=float)
            out = out + h.sin_rad * np.sin(x) + h.cos_rad * np.cos(x)
        return out

    def angle_difference(self, k: int, theta, move) -> np.ndarray | float:
        """e_k(θ + Δ) − e_k(θ), to full relative precision (the half-angle forms: an arcsec move's
        difference is ~1e-5 of e itself)."""
        out = 0.0
        for h in self.angle_error[k]:
            x = h.order * np.asarray(theta, dtype=float)
            y = h.order * np.asarray(move, dtype=float)
            half, sh = x + 0.5 * y, np.sin(0.5 * y)
            out = out + 2.0 * sh * (h.sin_rad * np.cos(half) - h.cos_rad * np.sin(half))
        return out

    def angle_slope(self, k: int, theta) -> np.ndarray | float:
        """de_k/dθ at θ."""
        out = 0.0
        for h in self.angle_error[k]:
            x = h.order * np.asarray(theta, dtype=float)
            out = out + h.order * (h.sin_rad * np.cos(x) - h.cos_rad * np.sin(x))
        return out

    def geometric_only(self) -> "TableErrors":
        """The tilt and non-orthogonality alone: what the simulated IMU's geometry realises (the
        simulated table realises the angle error and the repeatability in its true pose)."""
        return TableErrors(tilt_rad=self.tilt_rad, non_orthogonality_rad=self.non_orthogonality_rad)


def third_axis(a: int, b: int) -> int | None:
    """The body axis normal to axes a and b, None when they are the same axis."""
    return None if a == b else 3 - a - b
