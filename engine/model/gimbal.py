"""The gravity-subdivision model: pure, vectorised functions of a gimbal chain and poses.

Conventions (docs/paper-notes.md): frames outer, middle, inner; passive elementary rotations; the IMU on the
inner frame; `C_n^b = M · R_inner(θi) · R_middle(θm) · R_outer(θo)` with M the IMU mounting; a perfect
triad reads `f_b = C_n^b · f_n`, with `f_n = (0, 0, +g_local)` for `specific-force` output and
`(0, 0, -g_local)` for the paper's `gravity-vector` output (its eq. (2)). Accelerations are in units
of standard gravity g; angles in radians. Poses are arrays of shape (..., 3) in the order
(outer, middle, inner); every function broadcasts over the leading dimensions.
"""

from __future__ import annotations

import math
from dataclasses import field

import numpy as np

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.lang.signals import AXES, FRAMES
from tiltlab.engine.model.table_errors.model import TableErrors, third_axis

FRAME_INDEX = {name: i for i, name in enumerate(FRAMES)}
AXIS_INDEX = {name: i for i, name in enumerate(AXES)}


@frozen
class Geometry:
    """What the model needs of a station: the chain, the mounting and the output convention.

    `axes[k]` is the body-axis index (0=x, 1=y, 2=z) frame k turns about, `signs[k]` its sense (+1/-1),
    `mounting` the 3x3 matrix taking inner-frame coordinates to IMU body coordinates, `f_n` the
    specific force (or gravity vector) in the navigation frame, in g. `errors`: the table's own errors
    (engine/model/table_errors/model.py) the kinematics compose exactly; None, or a record without kinematic
    terms, is the ideal chain.
    """

    axes: tuple[int, int, int]
    signs: tuple[int, int, int] = (1, 1, 1)
    mounting: np.ndarray = field(default_factory=lambda: np.eye(3))
    f_n: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    errors: TableErrors | None = None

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


# The paper's eq. (1) as a chain: outer about z (γ), middle about x (α), inner about y (β). Tables 1 and
# 2 and eq. (17)/(18) follow only from this naming, not from its text's (inner = α about x, middle = β
# about y: docs/paper-notes.md, "Frame naming"); procedures/stations/paper.yaml follows it too.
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
    if _with_errors(geom):
        return _dcm_errors(geom, pose)
    r_outer = elementary(geom.axes[0], geom.signs[0] * pose[..., 0])
    r_middle = elementary(geom.axes[1], geom.signs[1] * pose[..., 1])
    r_inner = elementary(geom.axes[2], geom.signs[2] * pose[..., 2])
    return geom.mounting @ r_inner @ r_middle @ r_outer


def reading(geom: Geometry, pose) -> np.ndarray:
    """What a perfect triad reads at rest at each pose, in g: shape (..., 3).

    Equal to `dcm(geom, pose) @ geom.f_n` (tested), but rotates the vector in closed form instead of
    building 3x3 matrices: the simulator calls this for every IMU sample.
    """
    pose = np.asarray(pose, dtype=float)
    if _with_errors(geom):
        return _apply(_dcm_errors(geom, pose), geom.f_n)
    v = tuple(float(x) for x in geom.f_n)
    for k in range(3):  # outer first: f = M R_i R_m R_o f_n
        a = geom.signs[k] * pose[..., k]
        v = _rotate(geom.axes[k], np.cos(a), np.sin(a), v)
    return _mount(geom.mounting, v, pose.shape)


def increment(geom: Geometry, pose, move) -> np.ndarray:
    """Exact increment of a move (eq. (7)–(9) generalised): f_b(θ+Δθ) − f_b(θ), in g.

    Not computed as a difference of readings: for a 2-arcsec move the increment is ~1e-6 of the
    readings, so the subtraction would leave only ~10 significant digits, and the effective-angle
    solver, whose slope is ~g·Δθ per radian, would then place endpoints no better than ~1e-11 rad.
    Instead the product rule for differences, A'B'C' − ABC = ΔA·B'C' + A·ΔB·C' + A·B·ΔC, with
    cos(a+d) − cos a = −2 sin(a+d/2) sin(d/2) and sin(a+d) − sin a = 2 cos(a+d/2) sin(d/2), keeps the
    increment to full relative precision. Rotations are applied to vectors in closed form (no 3x3
    products), which is also what makes 10^6 poses fast; `reading_difference` is the generic check.
    """
    pose = np.asarray(pose, dtype=float)
    move = np.asarray(move, dtype=float)
    if _with_errors(geom):
        return increment_true(geom, pose, move)
    shape = np.broadcast_shapes(pose.shape, move.shape)
    rot, diff = [], []
    for k in range(3):
        sign = geom.signs[k]
        a = sign * pose[..., k]
        c, s = np.cos(a), np.sin(a)
        dk = move[..., k]
        if not np.any(dk):
            rot.append((c, s, c, s))
            diff.append(None)
            continue
        d = sign * dk
        sd = np.sin(0.5 * d)
        if np.ndim(d) == 0:  # one move for all poses: the angle addition formulas save two array trig calls
            ch, sh = math.cos(0.5 * float(d)), math.sin(0.5 * float(d))
            sin_half, cos_half = s * ch + c * sh, c * ch - s * sh
        else:
            half = a + 0.5 * d
            sin_half, cos_half = np.sin(half), np.cos(half)
        dc, ds = -2.0 * sin_half * sd, 2.0 * cos_half * sd
        rot.append((c, s, c + dc, s + ds))
        diff.append((dc, ds))
    fn = tuple(float(v) for v in geom.f_n)
    (_, _, co1, so1), (cm, sm, cm1, sm1), (ci, si, ci1, si1) = rot
    ax_o, ax_m, ax_i = geom.axes
    zero = (0.0, 0.0, 0.0)
    u1 = _rotate(ax_o, co1, so1, fn)  # R_o' f_n
    terms = []
    if diff[2] is not None:  # ΔR_i R_m' R_o' f_n
        terms.append(_rotate(ax_i, *diff[2], _rotate(ax_m, cm1, sm1, u1), diagonal=0.0))
    if diff[1] is not None:  # R_i ΔR_m R_o' f_n
        terms.append(_rotate(ax_i, ci, si, _rotate(ax_m, *diff[1], u1, diagonal=0.0)))
    if diff[0] is not None:  # R_i R_m ΔR_o f_n
        terms.append(_rotate(ax_i, ci, si, _rotate(ax_m, cm, sm, _rotate(ax_o, *diff[0], fn, diagonal=0.0))))
    total = zero
    for t in terms:
        total = (total[0] + t[0], total[1] + t[1], total[2] + t[2])
    return _mount(geom.mounting, total, shape)


def reading_difference(geom: Geometry, pose, move) -> np.ndarray:
    """The increment as the plain difference of two readings through the generic matrix chain.

    Kept as the reference `increment` is tested against (and for any reader who wants eq. (7)–(9)
    literally); it loses ~6 significant digits to cancellation for arcsec moves.
    """
    pose = np.asarray(pose, dtype=float)
    return reading(geom, pose + np.asarray(move, dtype=float)) - reading(geom, pose)


def _rotate(axis: int, c, s, v, diagonal: float = 1.0):
    """Passive elementary rotation (cos c, sin s) of the vector v = (x, y, z) about `axis`.

    With `diagonal=0` and (c, s) replaced by their differences this applies R(a+d) − R(a) instead.
    Components stay separate arrays so that nothing is stacked until the end.
    """
    x, y, z = v
    if axis == 0:
        return (_mul(diagonal, x), _lin(c, y, s, z), _lin(c, z, -s, y))
    if axis == 1:
        return (_lin(c, x, -s, z), _mul(diagonal, y), _lin(s, x, c, z))
    return (_lin(c, x, s, y), _lin(c, y, -s, x), _mul(diagonal, z))


# Components that are exactly zero stay the Python float 0.0 and cost nothing: f_n = (0, 0, ±g)
# through the first rotation about z is still (0, 0, ±g), which saves a third of the work.
def _mul(a, b):
    if (isinstance(a, float) and a == 0.0) or (isinstance(b, float) and b == 0.0):
        return 0.0
    if isinstance(a, float) and a == 1.0:
        return b
    return a * b


def _lin(a, x, b, y):
    p, q = _mul(a, x), _mul(b, y)
    if isinstance(p, float) and p == 0.0:
        return q
    if isinstance(q, float) and q == 0.0:
        return p
    return p + q


def _mount(m: np.ndarray, v, shape) -> np.ndarray:
    out = np.empty(shape, dtype=float)
    for i in range(3):
        acc = 0.0
        for j in range(3):
            if m[i, j] != 0.0:  # axis-map mountings are mostly zeros
                acc = acc + m[i, j] * v[j]
        out[..., i] = acc
    return out


def jacobian(geom: Geometry, pose) -> np.ndarray:
    """∂f_b/∂θ at each pose: shape (..., 3 axes, 3 frames)."""
    pose = np.asarray(pose, dtype=float)
    if _with_errors(geom):
        return _jacobian_errors(geom, pose)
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


# --- The table's errors composed exactly (engine/model/table_errors/model.py, docs/model.md) -----------

def _with_errors(geom: Geometry) -> bool:
    e = geom.errors
    return e is not None and e.kinematic


def _apply(m: np.ndarray, v) -> np.ndarray:
    """m (..., 3, 3) applied to v (..., 3)."""
    return (m @ np.asarray(v, dtype=float)[..., None])[..., 0]


def _chain_parts(geom: Geometry):
    """(N_om, N_mi, T·f_n): the non-orthogonality rotations and the tilted specific force."""
    e = geom.errors
    n = []
    for k, delta in enumerate(e.non_orthogonality_rad):
        third = third_axis(geom.axes[k], geom.axes[k + 1])
        if delta and third is None:
            raise ValueError("non-orthogonality between two frames about the same axis")
        n.append(np.eye(3) if not delta else elementary(third, delta))
    tx, ty = e.tilt_rad
    v = elementary(0, tx) @ elementary(1, ty) @ np.asarray(geom.f_n, dtype=float)
    return n[0], n[1], v


def _true_angles(geom: Geometry, pose: np.ndarray, eps=None) -> list:
    """a_k = s_k·(θ_k + e_k(θ_k) + ε_k) per frame."""
    e = geom.errors
    out = []
    for k in range(3):
        th = pose[..., k]
        a = th + e.angle(k, th)
        if eps is not None:
            a = a + eps[..., k]
        out.append(geom.signs[k] * a)
    return out


def _dcm_errors(geom: Geometry, pose: np.ndarray) -> np.ndarray:
    n_om, n_mi, _ = _chain_parts(geom)
    a = _true_angles(geom, pose)
    r = [elementary(geom.axes[k], a[k]) for k in range(3)]
    e = geom.errors
    tilt = elementary(0, e.tilt_rad[0]) @ elementary(1, e.tilt_rad[1])
    return geom.mounting @ r[2] @ n_mi @ r[1] @ n_om @ r[0] @ tilt


def _elementary_difference(axis: int, a, d) -> np.ndarray:
    """R(a + d) − R(a) to full relative precision (the half-angle forms of `increment`)."""
    sd = np.sin(0.5 * d)
    half = a + 0.5 * d
    dc, ds = -2.0 * np.sin(half) * sd, 2.0 * np.cos(half) * sd
    zero = np.zeros_like(dc)
    if axis == 0:
        rows = [[zero, zero, zero], [zero, dc, ds], [zero, -ds, dc]]
    elif axis == 1:
        rows = [[dc, zero, -ds], [zero, zero, zero], [ds, zero, dc]]
    else:
        rows = [[dc, ds, zero], [-ds, dc, zero], [zero, zero, zero]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def increment_true(geom: Geometry, pose, move, eps_before=None, eps_after=None) -> np.ndarray:
    """The exact increment of `move` at `pose` on the table `geom.errors` describes, in g: the frames'
    true angles include their angle errors and, when given, offsets ε (rad, (..., 3), per frame) of
    where the move started (`eps_before`) and ended (`eps_after`, default the same): the step
    repeatability's draws. The product rule for differences of `increment`, with N and the tilt
    between the frames: C'f − Cf = M·[ΔR_i N R_m' N R_o' + R_i N ΔR_m N R_o' + R_i N R_m N ΔR_o]·T·f_n."""
    pose = np.asarray(pose, dtype=float)
    move = np.asarray(move, dtype=float)
    shape = np.broadcast_shapes(pose.shape, move.shape)
    pose, move = np.broadcast_to(pose, shape), np.broadcast_to(move, shape)
    e = geom.errors if geom.errors is not None else TableErrors()
    n_om, n_mi, v = _chain_parts(Geometry(geom.axes, geom.signs, geom.mounting, geom.f_n, e))
    r, dr = [], []
    for k in range(3):
        th, dk = pose[..., k], move[..., k]
        a = th + e.angle(k, th)
        d = dk + e.angle_difference(k, th, dk)
        if eps_before is not None:
            a = a + np.asarray(eps_before, dtype=float)[..., k]
            d = d - np.asarray(eps_before, dtype=float)[..., k]
            d = d + np.asarray(eps_after if eps_after is not None else eps_before, dtype=float)[..., k]
        elif eps_after is not None:
            d = d + np.asarray(eps_after, dtype=float)[..., k]
        s = geom.signs[k]
        r.append(elementary(geom.axes[k], s * a))
        dr.append(_elementary_difference(geom.axes[k], s * a, s * d))
    r1 = [r[k] + dr[k] for k in range(3)]
    u1 = _apply(n_om @ r1[0], v)  # N R_o' T f_n
    total = _apply(dr[2] @ n_mi @ r1[1], u1)
    total = total + _apply(r[2] @ n_mi @ dr[1], u1)
    total = total + _apply(r[2] @ n_mi @ r[1] @ n_om @ dr[0], v)
    return (geom.mounting @ total[..., None])[..., 0]


def _jacobian_errors(geom: Geometry, pose: np.ndarray) -> np.ndarray:
    e = geom.errors
    n_om, n_mi, v = _chain_parts(geom)
    a = _true_angles(geom, pose)
    r = [elementary(geom.axes[k], a[k]) for k in range(3)]
    d = [geom.signs[k] * _elementary_derivative(geom.axes[k], a[k])
         * (1.0 + np.asarray(e.angle_slope(k, pose[..., k])))[..., None, None] for k in range(3)]
    m = geom.mounting
    cols = [
        _apply(m @ r[2] @ n_mi @ r[1] @ n_om @ d[0], v),
        _apply(m @ r[2] @ n_mi @ d[1] @ n_om @ r[0], v),
        _apply(m @ d[2] @ n_mi @ r[1] @ n_om @ r[0], v),
    ]
    return np.stack(cols, axis=-1)


def linear_increment(geom: Geometry, pose, move) -> np.ndarray:
    """First-order increment J(θ)·Δθ (eq. (10)–(12) generalised), in g."""
    return np.einsum("...ij,...j->...i", jacobian(geom, pose), np.broadcast_to(np.asarray(move, float), np.shape(pose)))


def pose_vector(angles: dict[str, float] | None = None, **kw: float) -> np.ndarray:
    """(outer, middle, inner) from a dict or keywords; missing frames are 0."""
    src = dict(angles or {}, **kw)
    return np.array([float(src.get(f, 0.0)) for f in FRAMES])


def is_paper_chain(geom: Geometry) -> bool:
    """True when `geom` is eq. (1)'s chain (outer z, middle x, inner y, all positive, IMU unrotated).

    The output convention does not matter: it flips the sign of every increment, not its size, so the
    paper's ranges (17) and (18) hold for either.
    """
    return (tuple(geom.axes) == PAPER_GEOMETRY.axes and tuple(geom.signs) == (1, 1, 1)
            and np.allclose(geom.mounting, np.eye(3)) and np.allclose(geom.f_n[:2], 0.0))


# --- The inverse: where does a move give a target increment? --------------------------------------

GRID = 2048  # samples of a full turn before refinement; increments are smooth (first harmonic per frame)
ROOT_TOL = 1e-12  # rad, bracket width at which refinement stops


def _index(value: str | int, index: dict[str, int], what: str, plural: str) -> int:
    """0, 1 or 2 for a name of `index` or an index already (ValueError for anything else)."""
    if isinstance(value, (int, np.integer)):
        if not 0 <= int(value) < 3:
            raise ValueError(f"{what} index {value} is not 0, 1 or 2")
        return int(value)
    if value not in index:
        raise ValueError(f"unknown {what} {value!r}; {plural} are {', '.join(index)}")
    return index[value]


def frame_index(frame: str | int) -> int:
    return _index(frame, FRAME_INDEX, "frame", "frames")


def axis_index(axis: str | int) -> int:
    return _index(axis, AXIS_INDEX, "axis", "axes")


def as_pose(pose) -> np.ndarray:
    """A single pose (outer, middle, inner) in rad from an array or a {frame: rad} dict."""
    if isinstance(pose, dict):
        unknown = set(pose) - set(FRAMES)
        if unknown:
            raise ValueError(f"unknown frame(s) {sorted(unknown)}; frames are outer, middle, inner")
        return pose_vector(pose)
    p = np.asarray(pose, dtype=float)
    if p.shape != (3,):
        raise ValueError(f"a pose is three angles (outer, middle, inner), got shape {p.shape}")
    return p


def as_move(move) -> np.ndarray:
    return as_pose(move)


def sweep(geom: Geometry, pose: np.ndarray, move: np.ndarray, frame: int):
    """Increments as a function of one frame's angle, others held: t (K,) -> (K, 3)."""
    def f(t):
        t = np.asarray(t, dtype=float)
        poses = np.empty(t.shape + (3,))
        poses[...] = pose
        poses[..., frame] = t
        return increment(geom, poses, move)
    return f


def periodic_roots(h, start: float, constant_tol: float, n: int = GRID, tol: float = ROOT_TOL) -> list[np.ndarray]:
    """All zeros in [start, start + 2π) of each column of a smooth 2π-periodic h: t (K,) -> (K, m).

    A grid of n samples brackets the sign changes; a local minimum of |h| between samples of one sign
    (two zeros closer than the grid spacing, e.g. a target near the extreme of the increment) is
    located by golden section and split at its extreme. Brackets are then bisected, all at once, to
    `tol`: bisection cannot fail on a bracket, and at ~35 vectorised steps it is cheap. A column whose
    spread over the turn is below `constant_tol` does not depend on the angle: it has no isolated zeros.
    """
    step = 2.0 * np.pi / n
    t = start + step * np.arange(n)
    H = h(t)
    m = H.shape[1]
    roots: list[list[float]] = [[] for _ in range(m)]
    a_list, b_list, col_list = [], [], []
    ext_j, ext_col = [], []
    for c in range(m):
        hc = H[:, c]
        if np.ptp(hc) <= constant_tol:
            continue
        nxt = np.roll(hc, -1)
        roots[c].extend(t[hc == 0.0])
        j = np.nonzero((hc * nxt) < 0.0)[0]
        a_list.append(t[j]); b_list.append(t[j] + step); col_list.append(np.full(j.size, c))
        prv = np.roll(hc, 1)
        same = (hc * nxt > 0.0) & (hc * prv > 0.0)
        local_min = same & (np.abs(hc) <= np.abs(nxt)) & (np.abs(hc) <= np.abs(prv))
        # A parabola through the three samples: only a dip that could reach zero is refined.
        curv = np.abs(nxt - 2.0 * hc + prv)
        cand = np.nonzero(local_min & (np.abs(hc) <= 2.0 * curv))[0]
        ext_j.append(cand); ext_col.append(np.full(cand.size, c))
    if ext_j and sum(x.size for x in ext_j):
        j = np.concatenate(ext_j)
        cols = np.concatenate(ext_col)
        sgn = np.sign(H[j, cols])
        lo, hi = t[j] - step, t[j] + step
        g = (np.sqrt(5.0) - 1.0) / 2.0
        k = np.arange(j.size)
        for _ in range(60):  # golden section on sgn·h to ~1e-15 of the bracket
            x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
            f1, f2 = sgn * h(x1)[k, cols], sgn * h(x2)[k, cols]
            left = f1 < f2
            hi = np.where(left, x2, hi)
            lo = np.where(left, lo, x1)
            if np.all(hi - lo < tol):
                break
        x = 0.5 * (lo + hi)
        fx = sgn * h(x)[k, cols]
        for i in range(j.size):
            if fx[i] < 0.0:
                a_list.append(np.array([t[j[i]] - step, x[i]])); b_list.append(np.array([x[i], t[j[i]] + step]))
                col_list.append(np.array([cols[i], cols[i]]))
            elif fx[i] == 0.0:
                roots[cols[i]].append(x[i])
    if a_list:
        a, b, cols = np.concatenate(a_list), np.concatenate(b_list), np.concatenate(col_list).astype(int)
        if a.size:
            for r, c in zip(_refine(h, a, b, cols, tol), cols):
                roots[c].append(r)
    out = []
    for rs in roots:
        r = np.sort((np.asarray(rs, dtype=float) - start) % (2.0 * np.pi) + start)
        if r.size > 1:  # a zero on a grid sample can also close a bracket
            keep = np.concatenate([[True], np.diff(r) > 10 * tol])
            r = r[keep]
            if r.size > 1 and r[0] + 2.0 * np.pi - r[-1] <= 10 * tol:
                r = r[:-1]
        out.append(r)
    return out


def _refine(h, a: np.ndarray, b: np.ndarray, cols: np.ndarray, tol: float) -> np.ndarray:
    """The zero inside each bracket [a, b] of column `cols` of h (a sign change), to a bracket narrower
    than `tol`, all brackets at once; the midpoints.

    Regula falsi with the Illinois rule (the end that stays has its value halved), a bisection step
    for a bracket that two steps in a row did not halve, and no step nearer an end than a quarter of
    `tol` (Dekker's rule): like bisection it keeps a sign change inside the bracket, so it cannot
    fail, and it ends in ~6-10 evaluations of h where bisection took ~33 (each is the whole model on
    every bracket). tests/model/test_gimbal.py holds it to bisection's roots."""
    k = np.arange(a.size)
    fa, fb = h(a)[k, cols], h(b)[k, cols]
    side = np.zeros(a.size, dtype=np.int8)  # which end moved last: -1 b, +1 a
    slow = np.zeros(a.size, dtype=np.int8)
    for _ in range(200):  # a bisection at least every third step: 200 is far past 2π / 2048 → 1e-12
        active = (b - a) >= tol
        if not active.any():
            break
        width = b - a
        with np.errstate(divide="ignore", invalid="ignore"):
            x = b - fb * width / (fb - fa)
        bisect = ~np.isfinite(x) | (slow >= 2)
        x = np.where(bisect, 0.5 * (a + b), x)
        x = np.clip(x, a + 0.25 * tol, b - 0.25 * tol)  # a step onto (or past) an end: just inside it
        fx = h(x)[k, cols]
        right = active & (np.sign(fx) == np.sign(fa))  # the zero is right of x: a moves
        left = active & ~right  # b moves (fx of b's sign, or zero)
        fb = np.where(right & (side == 1), 0.5 * fb, fb)
        fa = np.where(left & (side == -1), 0.5 * fa, fa)
        a, fa = np.where(right, x, a), np.where(right, fx, fa)
        b, fb = np.where(left, x, b), np.where(left, fx, fb)
        side = np.where(right, 1, np.where(left, -1, side)).astype(np.int8)
        # a bisection halves the bracket, though rounding may leave it an ulp over half: without its own
        # reset, one end that stays put would bisect on every step after
        slow = np.where(active, np.where(bisect | (b - a <= 0.5 * width), 0, slow + 1), slow).astype(np.int8)
    return 0.5 * (a + b)


def constant_tolerance(geom: Geometry, move: np.ndarray) -> float:
    # Rounding in the increment is ~1e-16 of |Δθ|·|f_n|; a spread below 1e-13 of it is no dependence.
    return 1e-13 * float(np.linalg.norm(geom.f_n)) * float(np.abs(move).max() or 1.0)


def angle_for_increment(geom: Geometry, pose, move, axis: str | int, target_g: float, frame: str | int) -> np.ndarray:
    """All angles of `frame` in [0, 2π) at which the exact increment of `move` on `axis` is `target_g`.

    The other frames stay as in `pose` (array (outer, middle, inner) or {frame: rad}); `move` likewise,
    in rad; `target_g` in g in the geometry's output convention. Sorted, each to 1e-12 rad. Empty
    when no angle gives the target, or when the increment on `axis` does not depend on `frame` at all
    (e.g. the outer frame about the vertical).
    """
    k = frame_index(frame)
    a = axis_index(axis)
    p, mv = as_pose(pose), as_move(move)
    f = sweep(geom, p, mv, k)
    (roots,) = periodic_roots(lambda t: f(t)[:, a:a + 1] - float(target_g), 0.0, constant_tolerance(geom, mv))
    return roots % (2.0 * np.pi)
