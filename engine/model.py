"""The gravity-subdivision model: pure, vectorised functions of a gimbal chain and poses.

Conventions (DESIGN.md §2): frames outer, middle, inner; passive elementary rotations; the IMU on the
inner frame; `C_n^b = M · R_inner(θi) · R_middle(θm) · R_outer(θo)` with M the IMU mounting; a perfect
triad reads `f_b = C_n^b · f_n`, with `f_n = (0, 0, +g_local)` for `specific-force` output and
`(0, 0, -g_local)` for the paper's `gravity-vector` output (its eq. (2)). Accelerations are in units
of standard gravity g; angles in radians. Poses are arrays of shape (..., 3) in the order
(outer, middle, inner); every function broadcasts over the leading dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FRAMES = ("outer", "middle", "inner")
AXES = ("x", "y", "z")
FRAME_INDEX = {name: i for i, name in enumerate(FRAMES)}
AXIS_INDEX = {name: i for i, name in enumerate(AXES)}


@dataclass(frozen=True)
class Geometry:
    """What the model needs of a station: the chain, the mounting and the output convention.

    `axes[k]` is the body-axis index (0=x, 1=y, 2=z) frame k turns about, `signs[k]` its sense (+1/-1),
    `mounting` the 3x3 matrix taking inner-frame coordinates to IMU body coordinates, `f_n` the
    specific force (or gravity vector) in the navigation frame, in g.
    """

    axes: tuple[int, int, int]
    signs: tuple[int, int, int] = (1, 1, 1)
    mounting: np.ndarray = field(default_factory=lambda: np.eye(3))
    f_n: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    @classmethod
    def from_names(cls, chain: dict[str, str], output: str = "specific-force", local_g: float = 1.0,
                   mounting: np.ndarray | None = None) -> "Geometry":
        """Build from `{"outer": "+z", "middle": "+x", "inner": "-y"}`-style names (sign optional)."""
        axes, signs = [], []
        for frame in FRAMES:
            spec = chain[frame].strip()
            sign = -1 if spec.startswith("-") else 1
            axes.append(AXIS_INDEX[spec.lstrip("+-")])
            signs.append(sign)
        return cls(tuple(axes), tuple(signs), np.eye(3) if mounting is None else np.asarray(mounting, float),
                   output_vector(output, local_g))


def output_vector(output: str, local_g: float = 1.0) -> np.ndarray:
    if output == "specific-force":
        return np.array([0.0, 0.0, local_g])
    if output == "gravity-vector":
        return np.array([0.0, 0.0, -local_g])
    raise ValueError(f"unknown output convention {output!r}")


# The paper's eq. (1) as a chain: outer about z (γ), middle about x (α), inner about y (β).
PAPER_GEOMETRY = Geometry(axes=(2, 0, 1), signs=(1, 1, 1), f_n=np.array([0.0, 0.0, -1.0]))


def elementary(axis: int, angle) -> np.ndarray:
    """Passive rotation about body axis `axis` by `angle`: shape (..., 3, 3)."""
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    if axis == 0:
        rows = [[one, zero, zero], [zero, c, s], [zero, -s, c]]
    elif axis == 1:
        rows = [[c, zero, -s], [zero, one, zero], [s, zero, c]]
    elif axis == 2:
        rows = [[c, s, zero], [-s, c, zero], [zero, zero, one]]
    else:
        raise ValueError(f"axis index {axis} is not 0, 1 or 2")
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def dcm(geom: Geometry, pose) -> np.ndarray:
    """C_n^b for poses of shape (..., 3): shape (..., 3, 3)."""
    pose = np.asarray(pose, dtype=float)
    r_outer = elementary(geom.axes[0], geom.signs[0] * pose[..., 0])
    r_middle = elementary(geom.axes[1], geom.signs[1] * pose[..., 1])
    r_inner = elementary(geom.axes[2], geom.signs[2] * pose[..., 2])
    return geom.mounting @ r_inner @ r_middle @ r_outer


def reading(geom: Geometry, pose) -> np.ndarray:
    """What a perfect triad reads at rest at each pose, in g: shape (..., 3)."""
    return dcm(geom, pose) @ geom.f_n


def increment(geom: Geometry, pose, move) -> np.ndarray:
    """Exact increment of a move (eq. (7)–(9) generalised): f_b(θ+Δθ) − f_b(θ), in g.

    Computed as a difference of readings; for 2-arcsec moves the increment is ~1e-6 of the readings,
    so float64 keeps ~10 significant digits of it, far more than the paper's five.
    """
    pose = np.asarray(pose, dtype=float)
    return reading(geom, pose + np.asarray(move, dtype=float)) - reading(geom, pose)


def jacobian(geom: Geometry, pose) -> np.ndarray:
    """∂f_b/∂θ at each pose: shape (..., 3 axes, 3 frames)."""
    pose = np.asarray(pose, dtype=float)
    r = [elementary(geom.axes[k], geom.signs[k] * pose[..., k]) for k in range(3)]
    d = [geom.signs[k] * _elementary_derivative(geom.axes[k], geom.signs[k] * pose[..., k]) for k in range(3)]
    m = geom.mounting
    cols = [
        m @ r[2] @ r[1] @ d[0] @ geom.f_n,
        m @ r[2] @ d[1] @ r[0] @ geom.f_n,
        m @ d[2] @ r[1] @ r[0] @ geom.f_n,
    ]
    return np.stack(cols, axis=-1)


def _elementary_derivative(axis: int, angle) -> np.ndarray:
    angle = np.asarray(angle, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    zero = np.zeros_like(c)
    if axis == 0:
        rows = [[zero, zero, zero], [zero, -s, c], [zero, -c, -s]]
    elif axis == 1:
        rows = [[-s, zero, -c], [zero, zero, zero], [c, zero, -s]]
    else:
        rows = [[-s, c, zero], [-c, -s, zero], [zero, zero, zero]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def linear_increment(geom: Geometry, pose, move) -> np.ndarray:
    """First-order increment J(θ)·Δθ (eq. (10)–(12) generalised), in g."""
    return np.einsum("...ij,...j->...i", jacobian(geom, pose), np.broadcast_to(np.asarray(move, float), np.shape(pose)))


def pose_vector(angles: dict[str, float] | None = None, **kw: float) -> np.ndarray:
    """(outer, middle, inner) from a dict or keywords; missing frames are 0."""
    src = dict(angles or {}, **kw)
    return np.array([float(src.get(f, 0.0)) for f in FRAMES])
