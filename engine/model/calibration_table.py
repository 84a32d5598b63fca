"""The table's tilt and non-orthogonality estimated with the unit's errors (docs/calibration.md, "The
table's errors in the fit").

With `table_tilt` or `table_non_orthogonality` in `fit:`, the model's inputs are no longer known: they
are what a perfect triad reads at each commanded pose on the table the station's `table.errors`
declares, its tilt τ = (x, y) and non-orthogonality ν = (outer_middle, middle_inner) unknown
(engine/model/table_errors/model.py composes them with the chain):

    y = K0 + K1 · a(pose; τ, ν) + K2 ∘ a²

Still linear in K0, K1, K2 and, the angles being arcseconds, nearly linear in τ and ν, it is solved by
Gauss–Newton from the declared values. The table's terms couple the three axes, so each step solves
the whole problem at once: the unit's block design (calibration_fit.block_design) beside the table's
columns ∂y/∂τ = K1·∂a/∂τ + 2·K2∘a∘∂a/∂τ at the current estimate, ∂a/∂τ by central differences of
gimbal.reading. The second order of an arcsecond angle is ~1e-5 of it, so two or three steps reach
rounding.

Whether the positions separate the table's terms from the unit's (and from each other) is known before
the run, from the same design at the declared values: a direction of its null space that mixes a table
parameter with another is an exact alias (the checker's E472), a correlation above ALIAS_CORRELATION a
near one (W473). Either names both, and the turn of one frame that, added to the positions, separates
them (`Alias.separated_by`). The classic case: a tumble on a chain whose outer frame turns about the
vertical never turns that frame, and a tilt about the middle frame's normal then turns gravity exactly
as the outer-middle non-orthogonality does.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from tiltlab.engine.base.frozen import frozen
from tiltlab.engine.lang.calibrate_block import FIT_GROUPS, TABLE_GROUPS
from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model import calibration_fit as cal
from tiltlab.engine.model.gimbal import FRAMES, Geometry, reading
from tiltlab.engine.model.statistics.chi2 import chi2_sf
from tiltlab.engine.model.table_errors.model import TableErrors, third_axis

# |correlation| of a table parameter with another above which the fit cannot tell them apart in
# practice: their difference is then known ~10x worse than either (1/√(1 − ρ²) = 10 at ρ = 0.995).
ALIAS_CORRELATION = 0.995
# central-difference step of ∂a/∂τ: truncation ~h²·|a'''| ~ 1e-12 g/rad, rounding ~1e-16/h = 1e-10 g/rad
JACOBIAN_STEP_RAD = 1e-6
MAX_ITERATIONS = 10
CONVERGED_RAD = 1e-13  # a Gauss–Newton step below this (~2e-8 arcsec) changes nothing measurable
NULL_SHARE = 0.05  # a null-space direction involves a parameter whose share of it exceeds this
TRIAL_TURNS_DEG = (90.0, 180.0, 45.0)  # the turns tried to separate an alias, per frame


@frozen
class TableParameter:
    group: str  # `fit:`'s group: table_tilt, table_non_orthogonality
    key: str  # result.json's: tilt_rad, non_orthogonality_rad
    part: str  # the station key's: x, y, outer_middle, middle_inner
    index: int  # 0 or 1 within the record's pair

    @property
    def name(self) -> str:
        return f"{self.key}.{self.part}"


_PARTS = {"table_tilt": ("tilt_rad", ("x", "y")),
          "table_non_orthogonality": ("non_orthogonality_rad", ("outer_middle", "middle_inner"))}


def table_parameters(geom: Geometry, groups) -> tuple[TableParameter, ...]:
    """The table's unknowns `groups` asks for on `geom`'s chain: a non-orthogonality between two frames
    that turn about the same axis is no angle at all (E212 in a station) and is left out."""
    out = []
    for group in TABLE_GROUPS:
        if group not in set(groups):
            continue
        key, parts = _PARTS[group]
        for k, part in enumerate(parts):
            if group == "table_non_orthogonality" and third_axis(geom.axes[k], geom.axes[k + 1]) is None:
                continue
            out.append(TableParameter(group, key, part, k))
    return tuple(out)


def _declared(geom: Geometry) -> TableErrors:
    return geom.errors if geom.errors is not None else TableErrors()


def table_values(geom: Geometry, params) -> np.ndarray:
    """The declared value of each parameter (rad): where the fit starts."""
    e = _declared(geom)
    return np.array([(e.tilt_rad if p.key == "tilt_rad" else e.non_orthogonality_rad)[p.index] for p in params])


def with_table(geom: Geometry, params, values) -> Geometry:
    """`geom` with the parameters at `values` (rad), every other term of its table as declared."""
    e = _declared(geom)
    tilt, non = list(e.tilt_rad), list(e.non_orthogonality_rad)
    for p, v in zip(params, values):
        (tilt if p.key == "tilt_rad" else non)[p.index] = float(v)
    return replace(geom, errors=replace(e, tilt_rad=tuple(tilt), non_orthogonality_rad=tuple(non)))


def input_jacobian(geom: Geometry, poses, params, values) -> np.ndarray:
    """∂a/∂τ (n, 3, t), g/rad, at `values`."""
    poses = np.asarray(poses, dtype=float)
    out = np.zeros((poses.shape[0], 3, len(params)))
    for k in range(len(params)):
        d = np.zeros(len(params))
        d[k] = JACOBIAN_STEP_RAD
        plus = reading(with_table(geom, params, values + d), poses)
        minus = reading(with_table(geom, params, values - d), poses)
        out[:, :, k] = (plus - minus) / (2.0 * JACOBIAN_STEP_RAD)
    return out


def unit_names(groups) -> list[str]:
    """The unit's columns of the block design, in its order, in result.json's spelling."""
    out = []
    for i, ax in enumerate(AXES):
        for name in cal.columns(i, groups).names:
            if name == "K0":
                out.append(f"bias_g.{ax}")
            elif name == "K2":
                out.append(f"k2_per_g.{ax}")
            elif name == f"K1{ax}":
                out.append(f"scale_factor.{ax}")
            else:
                out.append(f"misalignment_rad.{ax}{name[2]}")
    return out


def joint_design(a, jac, unit_groups, k1=None, k2=None) -> np.ndarray:
    """(3n, P + t): the unit's block design (rows axis-major) beside the table's columns at K1, K2
    (default the nominal I and 0)."""
    a = np.asarray(a, dtype=float)
    k1 = np.eye(3) if k1 is None else np.asarray(k1, dtype=float)
    k2 = np.zeros(3) if k2 is None else np.asarray(k2, dtype=float)
    dy = np.einsum("ij,njt->nit", k1, jac) + 2.0 * (k2 * a)[:, :, None] * jac  # (n, 3, t)
    table = np.concatenate([dy[:, i, :] for i in range(3)], axis=0)
    return np.hstack([cal.block_design(a, unit_groups), table])


@frozen
class Alias:
    """Two parameters the positions cannot (or can barely) tell apart; `first` is a table parameter."""

    first: str
    second: str
    correlation: float | None  # None: exactly (a null-space direction of the design)
    separated_by: str = ""  # the positions that would separate them ("" when no single turn does)

    def to_json(self) -> dict:
        return {"first": self.first, "second": self.second, "correlation": self.correlation,
                "separated_by": self.separated_by or None}

    def sentence(self) -> str:
        how = "cannot be told apart" if self.correlation is None else \
            f"are correlated {self.correlation:+.4f}"
        return f"{self.first} and {self.second} {how}"


@frozen
class Design:
    rank: int
    parameters: int
    condition: float  # inf when deficient
    cov: np.ndarray  # pinv of the whitened normal matrix
    aliases: tuple  # (first, second, correlation or None)


def _analyse(dw: np.ndarray, names: list[str], table: set[str]) -> Design:
    """Rank, condition, covariance and aliases of a whitened design whose columns are `names`."""
    p = dw.shape[1]
    _, s, vt = np.linalg.svd(dw)
    s_pad = np.concatenate([s, np.zeros(p - s.size)])
    top = s[0] if s.size and s[0] > 0 else 1.0
    rank = int(np.sum(s_pad > cal.RANK_TOL * top))
    cov = np.linalg.pinv(dw.T @ dw)
    pairs: dict = {}

    def add(i: int, k: int, rho):
        a, b = names[i], names[k]
        if a not in table and b not in table:
            return  # the unit's own: E470's
        if a in table and b in table:  # two of the table's: in column order, once
            first, second = (a, b) if i < k else (b, a)
        else:
            first, second = (a, b) if a in table else (b, a)
        pairs.setdefault((first, second), rho)

    if rank < p:
        null = vt[s_pad <= cal.RANK_TOL * top]  # an orthonormal basis of the null space (its rows)
        for t, name in enumerate(names):
            if name not in table:
                continue
            # the null direction nearest to this parameter alone (the basis's own rows mix at will):
            # the others it holds are what the positions cannot tell this one from
            v = null.T @ null[:, t]
            if np.linalg.norm(v) <= NULL_SHARE:
                continue
            for k in np.flatnonzero(np.abs(v) > NULL_SHARE * np.max(np.abs(v))):
                if k != t:
                    add(t, int(k), None)
        cond = math.inf
    else:
        sd = np.sqrt(np.diag(cov))
        corr = cov / np.outer(sd, sd)
        for i in range(p):
            for k in range(i + 1, p):
                if abs(corr[i, k]) > ALIAS_CORRELATION:
                    add(i, k, float(corr[i, k]))
        cond = float(s[0] / s[-1])
    return Design(rank, p, cond, cov, tuple((a, b, r) for (a, b), r in pairs.items()))


def _aliased(d: Design, first: str, second: str) -> bool:
    return any(a == first and b == second for a, b, _ in d.aliases)


def _whitened(geom, poses, sigma, groups, params, values, k1=None, k2=None):
    unit = tuple(g for g in cal.GROUPS if g in set(groups))
    g = with_table(geom, params, values)
    a = reading(g, poses)
    d = joint_design(a, input_jacobian(g, poses, params, values), unit, k1, k2)
    w = 1.0 / np.concatenate([sigma[:, i] for i in range(3)])
    return d * w[:, None], a, unit


def _separations(geom, poses, sigma, groups, params, values, pairs) -> dict:
    """For each aliased (first, second): the first turn of one frame whose positions, added to the
    scheme's, separate them (rank, and correlation at most ALIAS_CORRELATION)."""
    out = {pair: "" for pair in pairs}
    names = unit_names(tuple(g for g in cal.GROUPS if g in set(groups))) + [p.name for p in params]
    table = {p.name for p in params}
    for deg in TRIAL_TURNS_DEG:
        for k, frame in enumerate(FRAMES):
            left = [pair for pair, how in out.items() if not how]
            if not left:
                return out
            extra = np.array(poses, dtype=float)
            extra[:, k] += math.radians(deg)
            both = np.vstack([poses, extra])
            dw, _, _ = _whitened(geom, both, np.vstack([sigma, sigma]), groups, params, values)
            d = _analyse(dw, names, table)
            for pair in left:
                if not _aliased(d, *pair):
                    out[pair] = f"the same {len(poses)} positions again with the {frame} frame turned {deg:g}°"
    return out


@frozen
class TableIdentifiability:
    """What a set of positions identifies of the unit and the table together, before the run."""

    rank: int
    parameters: int
    condition: float
    aliases: tuple[Alias, ...]
    sigma: dict  # predicted σ of the table's parameters, result.json's `calibration.table.sigma` layout
    unit_sigma: dict  # predicted σ of the unit's, from the joint covariance (result.json's `sigma` layout)
    names: tuple[str, ...]

    @property
    def deficient(self) -> bool:
        return self.rank < self.parameters

    def to_json(self) -> dict:
        return {"rank": self.rank, "parameters": self.parameters,
                "condition": self.condition if math.isfinite(self.condition) else None,
                "aliases": [a.to_json() for a in self.aliases], "predicted_sigma": self.sigma}


def _table_layout(params, values, default=None) -> dict:
    out: dict = {}
    for p, v in zip(params, values):
        out.setdefault(p.key, {})[p.part] = v
    for group in TABLE_GROUPS:
        key, parts = _PARTS[group]
        if any(p.group == group for p in params):
            out[key] = {part: out.get(key, {}).get(part, default) for part in parts}
    return out


def _unit_axes(unit, theta, cov):
    """Per axis (Columns, linear unknowns, covariance) from the joint vector and covariance."""
    out, c = [], 0
    for i in range(3):
        cols = cal.columns(i, unit)
        p = len(cols.names)
        out.append((cols, theta[c:c + p], cov[c:c + p, c:c + p]))
        c += p
    return out


def identify_with_table(geom: Geometry, poses, sigma, groups) -> TableIdentifiability:
    """Rank, condition, aliases and predicted σ of the joint design at the declared table and the
    nominal unit (K1 = I, K2 = 0): what `fit_with_table` reports on data that follow the noise model."""
    poses = np.asarray(poses, dtype=float)
    sigma = cal._per_position(sigma, poses.shape[0])
    params = table_parameters(geom, groups)
    values = table_values(geom, params)
    dw, _, unit = _whitened(geom, poses, sigma, groups, params, values)
    names = unit_names(unit) + [p.name for p in params]
    d = _analyse(dw, names, {p.name for p in params})
    how = _separations(geom, poses, sigma, groups, params, values, [(a, b) for a, b, _ in d.aliases]) \
        if d.aliases else {}
    aliases = tuple(Alias(a, b, r, how.get((a, b), "")) for a, b, r in d.aliases)
    exact = {n for a in aliases if a.correlation is None for n in (a.first, a.second)}
    t0 = len(names) - len(params)
    sd = np.sqrt(np.maximum(np.diag(d.cov), 0.0))
    table_sigma = _table_layout(params, [None if p.name in exact else float(sd[t0 + k])
                                         for k, p in enumerate(params)])
    theta = np.zeros(t0)
    c = 0
    for i in range(3):
        for name in cal.columns(i, unit).names:
            theta[c] = 1.0 if name == f"K1{AXES[i]}" else 0.0
            c += 1
    *_, unit_sigma = cal.unit_parameters(_unit_axes(unit, theta, d.cov))
    for key, vals in unit_sigma.items():
        for k in vals:
            if f"{key}.{k}" in exact:
                vals[k] = None
    return TableIdentifiability(d.rank, d.parameters, d.condition, aliases, table_sigma, unit_sigma, tuple(names))


def _unit_matrices(unit, theta):
    """K0 (3,), K1 (3, 3), K2 (3,) from the joint vector's unit part."""
    k0, k1, k2 = np.zeros(3), np.zeros((3, 3)), np.zeros(3)
    c = 0
    for i in range(3):
        cols = cal.columns(i, unit)
        k1[i] = cols.fixed_k1
        for name in cols.names:
            if name == "K0":
                k0[i] = theta[c]
            elif name == "K2":
                k2[i] = theta[c]
            else:
                k1[i, AXES.index(name[2])] = theta[c]
            c += 1
    return k0, k1, k2


def fit_with_table(geom: Geometry, poses, y, sigma, groups) -> cal.Fit:
    """Fit the unit's and the table's errors to per-position means y (n, 3) with σ (n, 3) at the
    commanded `poses` (n, 3) rad on `geom` (its `errors` the declared table: where the estimate of τ
    starts; every other term held as declared). Without a table group it is `calibration_fit.fit` on
    the declared table's inputs. Raises ValueError naming the parameters when the positions cannot
    separate them (the checker tells before the run: `identify_with_table`)."""
    poses = np.asarray(poses, dtype=float)
    y = np.asarray(y, dtype=float)
    n = poses.shape[0]
    sigma = cal._per_position(sigma, n)
    params = table_parameters(geom, groups)
    if not params:
        return cal.fit(reading(geom, poses), y, sigma, groups)
    unit = tuple(g for g in cal.GROUPS if g in set(groups))
    names = unit_names(unit) + [p.name for p in params]
    table = {p.name for p in params}
    start = table_values(geom, params)
    values = start.copy()
    k1, k2 = None, None
    w = 1.0 / np.concatenate([sigma[:, i] for i in range(3)])
    y_rows = np.concatenate([y[:, i] for i in range(3)])
    t0 = len(names) - len(params)
    for iteration in range(1, MAX_ITERATIONS + 1):
        dw, a, _ = _whitened(geom, poses, sigma, groups, params, values, k1, k2)
        d = _analyse(dw, names, table)
        if d.rank < d.parameters:
            exact = [f"{a_} and {b}" for a_, b, r in d.aliases if r is None] or ["a combination of parameters"]
            raise ValueError(f"the positions cannot separate {'; '.join(exact)} (rank {d.rank} of {d.parameters})")
        fixed = np.concatenate([a @ np.asarray(cal.columns(i, unit).fixed_k1) for i in range(3)])
        # linear in the unit's unknowns, linearised in the table's about `values`: solve for both
        x = np.linalg.lstsq(dw, (y_rows - fixed) * w, rcond=None)[0]
        step = x[t0:]
        values = values + step
        _, k1, k2 = _unit_matrices(unit, x[:t0])
        if np.max(np.abs(step)) < CONVERGED_RAD:
            break
    # the final design at the estimate: its covariance, residuals and correlations
    dw, a, _ = _whitened(geom, poses, sigma, groups, params, values, k1, k2)
    d = _analyse(dw, names, table)
    theta = x[:t0]
    k0, k1, k2 = _unit_matrices(unit, theta)
    residuals = y - (k0 + a @ k1.T + k2 * a ** 2)
    chi2 = float(np.sum((residuals / sigma) ** 2))
    dof = 3 * n - d.parameters
    scaled = dof > 0 and chi2_sf(chi2, dof) < cal.CHI2_REJECT_P
    factor = math.sqrt(chi2 / dof) if scaled else 1.0
    bias, scale, mis, k2v, sig = cal.unit_parameters(_unit_axes(unit, theta, d.cov), factor)
    sd = np.sqrt(np.maximum(np.diag(d.cov), 0.0)) * factor
    aliases = [Alias(a_, b, r).to_json() for a_, b, r in d.aliases]
    for al in aliases:
        al.pop("separated_by")
    table_json = {
        "groups": [g for g in TABLE_GROUPS if g in set(groups)],
        **_table_layout(params, [float(v) for v in values], 0.0),
        "sigma": _table_layout(params, [float(sd[t0 + k]) for k in range(len(params))]),
        "declared": _table_layout(params, [float(v) for v in start], 0.0),
        "aliases": aliases, "rank": d.rank, "parameters": d.parameters,
        "condition": d.condition if math.isfinite(d.condition) else None, "iterations": iteration,
    }
    ranks, conds = [], []
    for i in range(3):
        sol = cal.fit_axis(a, y[:, i], sigma[:, i], i, unit)
        ranks.append(sol.rank)
        conds.append(sol.condition)
    chosen = tuple(g for g in FIT_GROUPS if g in set(groups))
    return cal.Fit(chosen, bias, scale, mis, k2v, sig, residuals, chi2, dof, scaled, tuple(ranks), tuple(conds),
                   a, y, np.array(sigma), table_json)
