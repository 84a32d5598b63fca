"""Multi-position calibration of an accelerometer triad: the model, its design matrix and its fit.

The model (docs/calibration.md), per axis i of the triad, at a static position with input a (the
reading of a perfect triad, in g, in the station's output convention: `gimbal.reading`):

    y = K0 + diag(1 + s)·(I + M)·a + K2 ∘ a²

K0 the bias (g), s the scale-factor error, M the misalignment (zero diagonal, M[i][j] the
sensitivity of axis i to input j, rad: the simulator's convention), K2 the second-order coefficient
(g/g²). Given a it is linear in K0, K1 = diag(1 + s)·(I + M) and K2, so it is fitted by weighted
linear least squares on K1's entries and then mapped to (s, M) exactly: s_i = K1_ii − 1,
M_ij = K1_ij / K1_ii (the covariance through that map's Jacobian). Axes are independent (one noise
per axis, the same inputs), so each axis is its own small problem (`fit_axis`); `block_design` is
the whole 15-parameter problem at once, which the tests prove equal.

Everything here is a pure function of numpy arrays: the checker calls `identify` before the run
(rank, condition, predicted σ from the noise model and dwells), the reports call `fit` on the
per-position means afterwards, and a station that references a calibration file reads it back with
`load_file` and applies it with `correct`.
"""

from __future__ import annotations

import json
import math
from dataclasses import field
from pathlib import Path

import numpy as np

from tiltlab.engine.base.frozen import frozen, record
from tiltlab.engine.lang.calibrate_block import GROUPS  # the groups `fit:` names
from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model.statistics.chi2 import chi2_sf

MISALIGNMENT_KEYS = ("xy", "xz", "yx", "yz", "zx", "zy")
EQUATION = "y = K0 + diag(1 + s)·(I + M)·a + K2 ∘ a²"
# Above this condition number of the whitened per-axis design a fit loses more than ~1e-10 of its
# digits to rounding and, more to the point, a small error in one input moves a parameter by much
# more than its σ says: the checker warns (W471).
POOR_CONDITION = 1e6
# χ² beyond this upper-tail probability means the residuals are not the noise model's: the fit then
# scales its covariance by χ²/dof (docs/decisions.md, "Calibration σ").
CHI2_REJECT_P = 1e-3
RANK_TOL = 1e-9  # singular values below this fraction of the largest are zero


@frozen
class Columns:
    """Which linear unknowns axis i has: names and the input column of each."""

    names: tuple[str, ...]  # "K0", "K1x", "K1y", "K1z", "K2"
    fixed_k1: tuple[float, float, float]  # K1_ij held fixed for the entries not fitted


def columns(axis: int, groups) -> Columns:
    groups = set(groups)
    names = []
    fixed = [0.0, 0.0, 0.0]
    if "bias" in groups:
        names.append("K0")
    for j in range(3):
        if j == axis:
            if "scale_factor" in groups:
                names.append(f"K1{AXES[j]}")
            else:
                fixed[j] = 1.0  # s = 0: the axis's own input enters with gain 1
        elif "misalignment" in groups:
            names.append(f"K1{AXES[j]}")
    if "k2" in groups:
        names.append("K2")
    return Columns(tuple(names), tuple(fixed))


def design_matrix(a: np.ndarray, axis: int, groups) -> tuple[np.ndarray, Columns]:
    """(n, p) design of axis `axis` for inputs a (n, 3) in g, and its columns."""
    a = np.asarray(a, dtype=float)
    cols = columns(axis, groups)
    out = []
    for name in cols.names:
        if name == "K0":
            out.append(np.ones(a.shape[0]))
        elif name == "K2":
            out.append(a[:, axis] ** 2)
        else:
            out.append(a[:, AXES.index(name[2])])
    return (np.stack(out, axis=1) if out else np.zeros((a.shape[0], 0))), cols


def block_design(a: np.ndarray, groups) -> np.ndarray:
    """The whole problem as one (3n, P) matrix: rows axis-major (all positions of x, then y, then z).

    Not used by the fit (which solves each axis alone); kept as the reference the per-axis solve is
    tested against, and for the identifiability of the whole parameter set at once.
    """
    blocks = [design_matrix(a, i, groups)[0] for i in range(3)]
    n = a.shape[0]
    out = np.zeros((3 * n, sum(b.shape[1] for b in blocks)))
    c = 0
    for i, b in enumerate(blocks):
        out[i * n:(i + 1) * n, c:c + b.shape[1]] = b
        c += b.shape[1]
    return out


@frozen
class AxisSolution:
    theta: np.ndarray  # the linear unknowns, as `columns(axis, groups).names`
    cov: np.ndarray  # their covariance from the noise model (before any χ² scaling)
    residual: np.ndarray  # (n,) y − model, g
    chi2: float
    rank: int
    condition: float


def fit_axis(a: np.ndarray, y: np.ndarray, sigma: np.ndarray, axis: int, groups) -> AxisSolution:
    """Weighted least squares of one axis: y (n,) means, sigma (n,) their σ, g."""
    A, cols = design_matrix(a, axis, groups)
    y = np.asarray(y, dtype=float) - np.asarray(a, float) @ np.asarray(cols.fixed_k1)
    w = 1.0 / np.asarray(sigma, dtype=float)
    Aw = A * w[:, None]
    if A.shape[1] == 0:
        theta, cov, rank, cond = np.zeros(0), np.zeros((0, 0)), 0, 1.0
    else:
        theta, _, _, sv = np.linalg.lstsq(Aw, y * w, rcond=None)
        # the rank by the same rule as `identify`, so that what the check accepted the fit accepts
        rank = int(np.sum(sv > RANK_TOL * sv[0])) if sv.size and sv[0] > 0 else 0
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
        cov = np.linalg.pinv(Aw.T @ Aw)
    r = y - A @ theta
    return AxisSolution(theta, cov, r, float(np.sum((r * w) ** 2)), int(rank), cond)


def _axis_parameters(axis: int, cols: Columns, theta: np.ndarray, cov: np.ndarray):
    """(values, σ) of the physical parameters of one axis from its linear unknowns.

    Keys: "bias", "scale", "k2", and the two misalignments "ij"; a parameter not fitted is 0 with
    σ None. The map K1 → (s, M) is exact; σ goes through its Jacobian (at ppm-level K1 the
    linearisation error is ~1e-4 of σ).
    """
    idx = {n: k for k, n in enumerate(cols.names)}
    k1 = list(cols.fixed_k1)
    for j in range(3):
        key = f"K1{AXES[j]}"
        if key in idx:
            k1[j] = float(theta[idx[key]])
    diag = k1[axis]
    values: dict[str, float] = {}
    sig: dict[str, float | None] = {}
    p = len(cols.names)

    def put(name: str, grad: np.ndarray | None, value: float) -> None:
        values[name] = value
        sig[name] = None if grad is None else float(math.sqrt(max(0.0, grad @ cov @ grad)))

    def unit(key: str) -> np.ndarray | None:
        if key not in idx:
            return None
        g = np.zeros(p)
        g[idx[key]] = 1.0
        return g

    put("bias", unit("K0"), float(theta[idx["K0"]]) if "K0" in idx else 0.0)
    own = f"K1{AXES[axis]}"
    put("scale", unit(own), diag - 1.0)
    put("k2", unit("K2"), float(theta[idx["K2"]]) if "K2" in idx else 0.0)
    for j in range(3):
        if j == axis:
            continue
        key = f"K1{AXES[j]}"
        name = AXES[axis] + AXES[j]
        if key not in idx:
            put(name, None, 0.0)
            continue
        g = np.zeros(p)
        g[idx[key]] = 1.0 / diag
        if own in idx:
            g[idx[own]] = -k1[j] / diag ** 2
        put(name, g, k1[j] / diag)
    return values, sig


@record
class Fit:
    """The result of `fit`; `to_json()` is result.json's `calibration` (docs/results.md)."""

    groups: tuple[str, ...]
    bias: np.ndarray  # (3,) g
    scale: np.ndarray  # (3,) s, dimensionless
    misalignment: np.ndarray  # (3, 3) rad, zero diagonal
    k2: np.ndarray  # (3,) g/g²
    sigma: dict  # the to_json() `sigma` mapping (None where a parameter was not fitted)
    residuals: np.ndarray  # (n, 3) g
    chi2: float
    dof: int
    scaled: bool  # σ scaled by sqrt(χ²/dof) because χ² rejected the noise model
    rank: tuple[int, int, int]
    condition: tuple[float, float, float]
    inputs: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    means: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    mean_sigma: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    # result.json's `calibration.table` when the fit estimated the table's errors too
    # (engine/model/calibration_table.py), else None
    table: dict | None = None

    @property
    def k1(self) -> np.ndarray:
        return np.diag(1.0 + self.scale) @ (np.eye(3) + self.misalignment)

    def predict(self, a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        return self.bias + a @ self.k1.T + self.k2 * a ** 2

    @property
    def residual_rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals ** 2))) if self.residuals.size else math.nan

    @property
    def p_value(self) -> float:
        return chi2_sf(self.chi2, self.dof)

    def values_json(self) -> dict:
        return {
            "bias_g": {a: float(self.bias[i]) for i, a in enumerate(AXES)},
            "scale_factor": {a: float(self.scale[i]) for i, a in enumerate(AXES)},
            "misalignment_rad": {k: float(self.misalignment[AXES.index(k[0]), AXES.index(k[1])])
                                 for k in MISALIGNMENT_KEYS},
            "k2_per_g": {a: float(self.k2[i]) for i, a in enumerate(AXES)},
        }


def fit(a: np.ndarray, y: np.ndarray, sigma: np.ndarray, groups=GROUPS) -> Fit:
    """Fit the model to per-position means.

    a (n, 3): the inputs (`gimbal.reading` at each position's commanded pose); y (n, 3): the mean
    output at each position; sigma (n, 3): the σ of each mean from the noise model. Raises
    ValueError when the positions cannot identify the parameters asked for (the checker tells
    before the run: `identify`).
    """
    a = np.asarray(a, dtype=float)
    y = np.asarray(y, dtype=float)
    n = a.shape[0]
    sigma = _per_position(sigma, n)
    groups = tuple(g for g in GROUPS if g in set(groups))
    residuals = np.zeros((n, 3))
    chi2, params = 0.0, 0
    ranks, conds = [], []
    sols = []
    for i in range(3):
        sol = fit_axis(a, y[:, i], sigma[:, i], i, groups)
        cols = columns(i, groups)
        if sol.rank < len(cols.names):
            raise ValueError(f"axis {AXES[i]}: the positions identify {sol.rank} of its {len(cols.names)} "
                             f"parameters ({', '.join(cols.names)})")
        sols.append((sol, cols))
        chi2 += sol.chi2
        params += len(cols.names)
        residuals[:, i] = sol.residual
        ranks.append(sol.rank)
        conds.append(sol.condition)
    dof = 3 * n - params
    scaled = dof > 0 and chi2_sf(chi2, dof) < CHI2_REJECT_P
    factor = math.sqrt(chi2 / dof) if scaled else 1.0
    bias, scale, mis, k2, sig = unit_parameters([(cols, sol.theta, sol.cov) for sol, cols in sols], factor)
    return Fit(groups, bias, scale, mis, k2, sig, residuals, chi2, dof, scaled, tuple(ranks), tuple(conds),
               a, y, np.array(sigma))


def unit_parameters(axes, factor: float = 1.0):
    """(bias, scale, misalignment, k2, sigma) of the triad from each axis's (Columns, linear unknowns,
    their covariance), σ multiplied by `factor` (√(χ²/dof) when χ² rejected the noise model)."""
    bias, scale, k2 = np.zeros(3), np.zeros(3), np.zeros(3)
    mis = np.zeros((3, 3))
    sig: dict = {"bias_g": {}, "scale_factor": {}, "misalignment_rad": {}, "k2_per_g": {}}

    def sc(v):
        return None if v is None else v * factor

    for i, (cols, theta, cov) in enumerate(axes):
        values, s = _axis_parameters(i, cols, theta, cov)
        bias[i], scale[i], k2[i] = values["bias"], values["scale"], values["k2"]
        ax = AXES[i]
        sig["bias_g"][ax] = sc(s["bias"])
        sig["scale_factor"][ax] = sc(s["scale"])
        sig["k2_per_g"][ax] = sc(s["k2"])
        for j in range(3):
            if j != i:
                key = ax + AXES[j]
                mis[i, j] = values[key]
                sig["misalignment_rad"][key] = sc(s[key])
    sig["misalignment_rad"] = {k: sig["misalignment_rad"][k] for k in MISALIGNMENT_KEYS}
    return bias, scale, mis, k2, sig


# ---------------------------------------------------------------- before the run

@frozen
class Identifiability:
    """What a set of positions can identify, known before the run (the checker's E470/W471)."""

    groups: tuple[str, ...]
    rank: tuple[int, int, int]  # per axis
    needed: tuple[int, int, int]  # unknowns per axis
    condition: tuple[float, float, float]  # of the whitened per-axis design (inf when deficient)
    unidentified: tuple[str, ...]  # parameter names (result.json spelling) with no information
    sigma: dict  # predicted σ, result.json's `sigma` layout (None where not fitted or not identified)
    dof: int

    @property
    def deficient(self) -> bool:
        return any(r < n for r, n in zip(self.rank, self.needed))


def identify(a: np.ndarray, sigma: np.ndarray, groups=GROUPS) -> Identifiability:
    """Rank, condition and predicted σ of each parameter for inputs a (n, 3) and mean σ (n,) or (n, 3).

    The predicted σ is what `fit` reports on data that follow the noise model: the same covariance,
    evaluated at the nominal parameters (K1 = I), so it does not depend on the data.
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    sigma = _per_position(sigma, n)
    groups = tuple(g for g in GROUPS if g in set(groups))
    ranks, needed, conds, unidentified = [], [], [], []
    sig: dict = {"bias_g": {}, "scale_factor": {}, "misalignment_rad": {}, "k2_per_g": {}}
    for i in range(3):
        A, cols = design_matrix(a, i, groups)
        p = A.shape[1]
        needed.append(p)
        Aw = A / sigma[:, i][:, None]
        if p:
            sv = np.linalg.svd(Aw, compute_uv=False)
            rank = int(np.sum(sv > RANK_TOL * sv[0])) if sv.size and sv[0] > 0 else 0
            cond = float(sv[0] / sv[-1]) if rank == p else math.inf
        else:
            sv, rank, cond = np.zeros(0), 0, 1.0
        ranks.append(rank)
        conds.append(cond)
        cov = np.linalg.pinv(Aw.T @ Aw) if p else np.zeros((0, 0))
        # A parameter is unidentified when its column is (within rounding) a combination of others:
        # the null space of A has a component along it.
        lost = set()
        if rank < p:
            _, s_full, vt = np.linalg.svd(Aw)
            s_pad = np.concatenate([s_full, np.zeros(p - s_full.size)])
            null = vt[s_pad <= RANK_TOL * (s_full[0] if s_full.size else 1.0)]
            for k, name in enumerate(cols.names):
                if np.any(np.abs(null[:, k]) > 1e-6):
                    lost.add(name)
        theta = np.zeros(p)
        for k, name in enumerate(cols.names):
            if name == f"K1{AXES[i]}":
                theta[k] = 1.0
        _, s = _axis_parameters(i, cols, theta, cov)
        ax = AXES[i]
        names = {"K0": f"bias_g.{ax}", f"K1{ax}": f"scale_factor.{ax}", "K2": f"k2_per_g.{ax}"}
        for j in range(3):
            if j != i:
                names[f"K1{AXES[j]}"] = f"misalignment_rad.{ax}{AXES[j]}"
        bad = {names[nm] for nm in lost}
        unidentified.extend(sorted(bad, key=lambda t: list(names.values()).index(t)))

        def keep(key: str, v):
            return None if v is None or key in bad else v

        sig["bias_g"][ax] = keep(f"bias_g.{ax}", s["bias"])
        sig["scale_factor"][ax] = keep(f"scale_factor.{ax}", s["scale"])
        sig["k2_per_g"][ax] = keep(f"k2_per_g.{ax}", s["k2"])
        for j in range(3):
            if j != i:
                key = ax + AXES[j]
                sig["misalignment_rad"][key] = keep(f"misalignment_rad.{key}", s[key])
    sig["misalignment_rad"] = {k: sig["misalignment_rad"][k] for k in MISALIGNMENT_KEYS}
    return Identifiability(groups, tuple(ranks), tuple(needed), tuple(conds), tuple(unidentified), sig,
                           3 * n - sum(needed))


def _per_position(sigma, n: int) -> np.ndarray:
    """σ as (n, 3) from a scalar, one per position (n,) or one per position and axis (n, 3)."""
    s = np.asarray(sigma, dtype=float)
    if s.ndim == 1 and s.shape[0] == n:
        s = s[:, None]
    return np.array(np.broadcast_to(s, (n, 3)))


def mean_sigma(density: float, rate: float, n: int) -> float:
    """σ of the mean of n white-noise samples of one-sided density N (g/√Hz) at `rate` Hz.

    Per-sample σ = N·√(rate/2) (docs/stations.md), so the mean has N·√(rate/2)/√n ≈ N/√(2T).
    """
    return density * math.sqrt(rate / 2.0) / math.sqrt(max(n, 1))


# ---------------------------------------------------------------- applying a calibration

def correct(y: np.ndarray, bias: np.ndarray, k1: np.ndarray, k2: np.ndarray, iterations: int = 4) -> np.ndarray:
    """Invert the model: the input a for outputs y (..., 3), in g.

    a = K1⁻¹ (y − K0 − K2 ∘ a²), by fixed-point iteration from a = K1⁻¹ (y − K0): K2·|a| is ~1e-5, so
    each iteration gains ~5 digits and four reach rounding.
    """
    y = np.asarray(y, dtype=float)
    inv = np.linalg.inv(np.asarray(k1, dtype=float))
    base = y - np.asarray(bias, dtype=float)
    a = base @ inv.T
    if np.any(k2):
        for _ in range(iterations):
            a = (base - np.asarray(k2) * a ** 2) @ inv.T
    return a


# ---------------------------------------------------------------- a calibration as a file

def parameters(doc: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K0 (3,), K1 (3, 3), K2 (3,)) from calibration.json or result.json (its `calibration`).

    Raises ValueError with the reason when the document holds no usable calibration.
    """
    c = doc.get("calibration") if isinstance(doc, dict) else None
    if not isinstance(c, dict):
        raise ValueError("no 'calibration' object (a run folder's calibration.json or result.json)")
    try:
        bias = np.array([float(c["bias_g"][a]) for a in AXES])
        s = np.array([float(c["scale_factor"][a]) for a in AXES])
        k2 = np.array([float(c["k2_per_g"][a]) for a in AXES])
        m = np.zeros((3, 3))
        for key in MISALIGNMENT_KEYS:
            m[AXES.index(key[0]), AXES.index(key[1])] = float(c["misalignment_rad"][key])
    except (KeyError, TypeError, ValueError):
        raise ValueError("the calibration has no fitted parameters (bias_g, scale_factor, misalignment_rad, "
                         "k2_per_g with numbers)") from None
    if not all(np.all(np.isfinite(v)) for v in (bias, s, k2, m)):
        raise ValueError("the calibration's parameters are not finite")
    k1 = np.diag(1.0 + s) @ (np.eye(3) + m)
    if abs(np.linalg.det(k1)) < 1e-6:
        raise ValueError("the calibration's scale/misalignment matrix is singular")
    return bias, k1, k2


def load_file(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K0, K1, K2) from a calibration.json (or result.json); ValueError/OSError with the reason."""
    text = Path(path).read_text(encoding="utf-8")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"not JSON ({e.msg} at line {e.lineno})") from None
    return parameters(doc)
