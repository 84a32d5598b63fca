"""Noise measured, not assumed: the overlapping Allan deviation of a static hold and its noise fit.

A `sample T as noise` window (procedures/noise-allan.yaml) is analysed per axis:

- the overlapping ADEV at octave-spaced τ (allantools.oadev's on the output as frequency data, read
  in blocks from the sample file: adev/stream.py);
- its confidence interval at each τ: allantools' Greenhall equivalent degrees of freedom for the
  noise type that dominates the fitted model at that τ, and the χ² interval of that many degrees of
  freedom (allantools.confidence_interval, 68.3 %);
- a fit of σ_A²(τ) = 3Q²/τ² + N²/(2τ) + (0.664·B)² + K²·τ/3 by non-negative least squares on the
  relative residuals, weighted by the degrees of freedom, relative to the measured σ_A² and then
  REFINE times to the fitted model's (`_nnls`): the white density N (one-sided, as
  `imu.noise.density`), bias instability B, random walk K (as `sim.drift.random_walk`) and the
  quantisation Q, which is kept only where it shows (it carries at least 10 % of σ_A² at the shortest
  τ; otherwise the fit is redone without it and Q is null);
- a first-order Gauss–Markov term (σ_GM, its correlation time T), fitted with the others for each T of
  a log grid, then for T between the best grid value's neighbours continuously, and kept where the
  information criterion favours it: AIC = Σ r² + 2k over the weighted relative residuals r (each
  ~N(0, 1) by its degrees of freedom) and the k non-zero parameters (T counts as one), the GM model
  taken only when its AIC gain beats what holds drawn without it gain (`_critical_difference`: the
  residuals at neighbouring τ are not independent, as the AIC takes them). A GM drift bends the ADEV
  down again past T, which white noise, bias instability and a random walk cannot follow: without it
  the fit under-predicts σ at minute-long dwells;
- a 68.3 % confidence interval for every fitted parameter, by a parametric bootstrap of the hold
  itself: series drawn from the fitted model (adev/draw.py), their overlapping ADEV taken as the
  hold's was, so that the draws carry the correlation between neighbouring τ (overlapping estimates
  share data), scaled to the fitted σ_A², the same model refitted to each; the fit's bias measured by
  PILOT draws first and taken out of the model the BOOTSTRAP draws are made from, the interval
  turned back about the estimate, then each end moved by a step of a test inversion, from INVERT draws
  made with the parameter at that end (`_bootstrap`); a fixed seed, so that the interval is reproducible.

The fitted terms are those of engine/noise.NoiseModel, whose σ of a window difference the checker
and the reports use, so a station can carry the fit as its `imu.noise` (docs/stations.md).
"""

from __future__ import annotations

import math
from dataclasses import field

import numpy as np

from tiltlab.engine.base.forked import Prepared
from tiltlab.engine.base.frozen import record
from tiltlab.engine.model.noise import FLICKER_ADEV, NoiseModel, avar_basis
from tiltlab.engine.model.noise import adev as model_adev
from tiltlab.reports.analysis.adev.stream import oadev_octave
from tiltlab.reports.analysis.adev.draw import series

AXES = ("x", "y", "z")
NAME = "noise"  # `sample T as noise` windows are analysed
CI = 0.682689492137  # 1σ two-sided
MIN_SAMPLES = 64
TERMS = ("quantisation", "density", "bias_instability", "random_walk")
ALPHA = {"quantisation": 2, "density": 0, "bias_instability": -1, "random_walk": -2}  # of frequency data
# The correlation times the Gauss–Markov term is tried at: from the shortest τ to twice the longest,
# where the ADEV still shows its bend.
GM_GRID = 20
GM_XTOL = 0.02  # of ln T: the refinement between grid points stops at 2 % of T
REFINE = 1  # passes of the fits relative to the model (`_nnls`; a second moved σ_GM's and T's coverage down)
# Draws that price the Gauss–Markov term (`_critical_difference`), and the share of them it must beat
SELECT = 40
SELECT_QUANTILE = 0.95
BOOTSTRAP = 100
PILOT_ROUNDS = 1  # passes of the bias correction (a second moved no interval on the bench)
PILOT = 30  # draws that measure the fit's bias before the bootstrap's own (`_bootstrap`)
BOOTSTRAP_SEED = 0
INVERT = 60  # draws at each end of an interval per pass of its inversion (`_inverted`)
WIDE = 1.5  # an interval's hi/lo past which its ends are inverted
INVERT_ROUNDS = 1  # a second held the truth in 2 more of 20 bench holds for σ_GM and T, at 1.6 × the cost
GM_PAIR = ("gauss_markov_sigma_g", "gauss_markov_tau_s")
SIM_ROWS = 1 << 12  # samples of each bootstrap series (a longer hold is drawn at a coarser rate)
DRAW_CHUNK = 50  # bootstrap series drawn and analysed together (1.6 MB of them)
# result.json's fitted parameters, each with `<name>_lo` and `<name>_hi`
PARAMS = ("white_density_g_rtHz", "bias_instability_g", "random_walk_g_rts", "quantisation_g_s",
          "gauss_markov_sigma_g", "gauss_markov_tau_s")


@record
class AxisNoise:
    axis: str
    tau_s: list[float]
    adev_g: list[float]
    adev_lo_g: list[float]
    adev_hi_g: list[float]
    edf: list[float]
    white_density_g_rtHz: float | None
    bias_instability_g: float | None
    random_walk_g_rts: float | None
    quantisation_g_s: float | None
    fit_adev_g: list[float]
    n_samples: int
    rate_hz: float
    t0: float
    t1: float
    gauss_markov_sigma_g: float | None = None  # None: the information criterion did not favour the term
    gauss_markov_tau_s: float | None = None
    aic: dict = field(default_factory=dict)  # without_gauss_markov, with_gauss_markov
    interval: dict = field(default_factory=dict)  # PARAMS name -> (lo, hi), 68.3 %; absent: null

    @property
    def model(self) -> NoiseModel:
        return NoiseModel(density=self.white_density_g_rtHz or 0.0, bias_instability=self.bias_instability_g or 0.0,
                          random_walk=self.random_walk_g_rts or 0.0, quantisation=self.quantisation_g_s or 0.0,
                          gm_sigma=self.gauss_markov_sigma_g or 0.0, gm_tau=self.gauss_markov_tau_s or 0.0)

    def to_json(self) -> dict:
        out = {"tau_s": self.tau_s, "adev_g": self.adev_g, "adev_lo_g": self.adev_lo_g,
               "adev_hi_g": self.adev_hi_g, "edf": self.edf,
               "white_density_g_rtHz": self.white_density_g_rtHz, "bias_instability_g": self.bias_instability_g,
               "random_walk_g_rts": self.random_walk_g_rts, "quantisation_g_s": self.quantisation_g_s,
               "gauss_markov_sigma_g": self.gauss_markov_sigma_g, "gauss_markov_tau_s": self.gauss_markov_tau_s}
        for name in PARAMS:
            lo, hi = self.interval.get(name, (None, None))
            out[f"{name}_lo"], out[f"{name}_hi"] = lo, hi
        out.update({"aic": dict(self.aic), "fit_adev_g": self.fit_adev_g, "n_samples": self.n_samples,
                    "rate_hz": self.rate_hz, "window": {"t0": self.t0, "t1": self.t1}})
        return out


def overlapping_adev(x: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(τ, ADEV) at octave-spaced τ up to a quarter of the record: allantools.oadev's, read in blocks
    (adev/stream.py)."""
    x = np.asarray(x, dtype=float)
    taus, dev, _n = oadev_octave(x[:, None], 0, len(x), rate)[0]
    return _kept(taus, dev)


def _kept(taus: np.ndarray, dev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keep = np.isfinite(dev) & (dev > 0)
    return np.asarray(taus[keep], float), np.asarray(dev[keep], float)


def fit_terms(taus: np.ndarray, avar: np.ndarray, weights: np.ndarray, use: tuple[str, ...] = TERMS) -> dict[str, float]:
    """Non-negative least squares of σ_A² on the basis of `use`, relative residuals weighted."""
    return _nnls(avar_basis(taus), avar, weights, use)[0]


def _nnls(basis: dict, avar: np.ndarray, weights: np.ndarray, use, refine: int = 0) -> tuple[dict[str, float], float]:
    """(coefficients, Σ r²) of the weighted relative fit; a coefficient is √ of the basis' factor.
    `refine` passes then take the residuals relative to the fitted model instead of the measured σ_A²:
    relative to a noisy point, the points that came out low weigh most and pull the fit down (with
    few degrees of freedom at long τ, most points come out low)."""
    from scipy.optimize import nnls  # start-up: scipy only for a noise fit

    m = np.array([basis[k] for k in use]).T
    scale = weights / avar
    for _ in range(refine + 1):
        p, res = nnls(m * scale[:, None], avar * scale)
        fitted = m @ p
        if not np.all(fitted > 0):
            break
        scale = weights / fitted
    return {k: math.sqrt(max(v, 0.0)) for k, v in zip(use, p)}, float(res) ** 2


def gm_basis(taus: np.ndarray, tau_c: float) -> np.ndarray:
    """σ_A²(τ) of a unit Gauss–Markov drift of correlation time T: the engine's own model
    (engine/model/noise.py: −σ²·Σ c_i c_j ⟨G⟩ over the two windows, G(u) = T²(a²/2 − (e^{−a} − 1 + a)),
    a = |u|/T), so that the fit predicts the σ the checker and the reports compute; taken here for all
    τ at once, the same expression as the engine's per-window sum for windows [0, τ] and [τ, 2τ],
    which reduces to (G(2τ) − 4·G(τ))/τ² (the fit evaluates it for every T it tries)."""
    taus = np.asarray(taus, dtype=float)

    def g(u: np.ndarray) -> np.ndarray:
        a = u / tau_c
        return tau_c * tau_c * (0.5 * a * a - (np.expm1(-a) + a))

    return np.maximum((g(2.0 * taus) - 4.0 * g(taus)) / taus ** 2, 0.0)


def _gm_grid(taus: np.ndarray) -> list[tuple[float, np.ndarray]]:
    return [(float(t), gm_basis(taus, float(t))) for t in np.geomspace(taus[0], 2.0 * taus[-1], GM_GRID)]


def _aic(coef: dict[str, float], ssr: float, extra: int = 0) -> float:
    return ssr + 2.0 * (sum(1 for v in coef.values() if v > 0) + extra)


def fit_with_gm(taus, avar, weights, use, grid, refine: bool = True) -> tuple[dict[str, float], float, float]:
    """(coefficients with `gauss_markov`, T, Σ r²): the best T of the grid, then (`refine`) between its
    neighbours."""
    basis = avar_basis(taus)
    # a Gauss–Markov bump and the flicker floor B trade against each other on a few long-τ points; the
    # GM model replaces B (its information criterion against the model with B decides)
    use = tuple(k for k in use if k != "bias_instability")

    def at(tau_c: float, b: np.ndarray) -> tuple[dict[str, float], float, float]:
        coef, ssr = _nnls({**basis, "gauss_markov": b}, avar, weights, (*use, "gauss_markov"), REFINE)
        coef["bias_instability"] = 0.0
        return coef, tau_c, ssr

    fits = [at(tau_c, b) for tau_c, b in grid]
    i = min(range(len(fits)), key=lambda j: fits[j][2])
    if not refine or not 0 < i < len(fits) - 1:
        return fits[i]
    # T between the best grid point's neighbours, continuously: on the grid alone (steps of a third) the
    # bootstrap's refits fall on the same few values, and their percentiles make T's interval too narrow
    from scipy.optimize import minimize_scalar  # start-up: scipy only for a noise fit

    lo, hi = math.log(grid[i - 1][0]), math.log(grid[i + 1][0])
    found = minimize_scalar(lambda u: at(math.exp(u), gm_basis(taus, math.exp(u)))[2], bounds=(lo, hi),
                            method="bounded", options={"xatol": GM_XTOL})
    best = at(math.exp(found.x), gm_basis(taus, math.exp(found.x)))
    return best if best[2] <= fits[i][2] else fits[i]


def _fit(taus, avar, weights, use, gm: bool, grid) -> dict[str, float]:
    """The parameters of one model structure, by name (PARAMS), for the bootstrap."""
    if gm:
        coef, tau_c, _ = fit_with_gm(taus, avar, weights, use, grid)
    else:
        coef, tau_c = _nnls(avar_basis(taus), avar, weights, use, REFINE)[0], 0.0
    out = {"white_density_g_rtHz": coef.get("density", 0.0), "bias_instability_g": coef.get("bias_instability", 0.0),
           "random_walk_g_rts": coef.get("random_walk", 0.0), "quantisation_g_s": coef.get("quantisation", 0.0)}
    if gm:
        out["gauss_markov_sigma_g"] = coef.get("gauss_markov", 0.0)
        out["gauss_markov_tau_s"] = tau_c
    return out


def _model(coef: dict[str, float], tau_c: float = 0.0) -> NoiseModel:
    return NoiseModel(density=coef.get("density", 0.0), bias_instability=coef.get("bias_instability", 0.0),
                      random_walk=coef.get("random_walk", 0.0), quantisation=coef.get("quantisation", 0.0),
                      gm_sigma=coef.get("gauss_markov", 0.0), gm_tau=tau_c if coef.get("gauss_markov") else 0.0)


def dominant(coef: dict[str, float], tau: float, tau_c: float = 0.0) -> str:
    """The term carrying most of σ_A² at τ; a Gauss–Markov drift reads as a random walk below its T
    and as white noise above it (for Greenhall's degrees of freedom)."""
    basis = avar_basis(np.array([tau]))
    if coef.get("gauss_markov"):
        basis["gauss_markov"] = gm_basis(np.array([tau]), tau_c)
    k = max(coef, key=lambda k: coef[k] ** 2 * float(basis[k][0]))
    if k == "gauss_markov":
        return "random_walk" if tau < tau_c else "density"
    return k


def analyse_axis(axis: str, x: np.ndarray, rate: float, t0: float = 0.0, t1: float = 0.0) -> AxisNoise | None:
    n = int(len(x))
    if n < MIN_SAMPLES:
        return None
    return analyse_adev(axis, *overlapping_adev(x, rate), n, rate, t0, t1)


def analyse_adev(axis: str, taus: np.ndarray, dev: np.ndarray, n: int, rate: float, t0: float = 0.0,
                 t1: float = 0.0) -> AxisNoise | None:
    """The analysis of one axis from its ADEV (τ, ADEV) of n samples: intervals, fit, bootstrap."""
    import allantools  # start-up: only for a run with a noise window

    if n < MIN_SAMPLES or len(taus) < 3:
        return None
    avar = dev ** 2
    # first pass without degrees of freedom, then weight by them for the noise each τ shows
    coef = fit_terms(taus, avar, np.ones_like(taus))
    for _ in range(2):
        edf = np.array([_edf(allantools, ALPHA[dominant(coef, t)], t, rate, n) for t in taus])
        coef = fit_terms(taus, avar, np.sqrt(edf / 2.0))
    q_share = coef["quantisation"] ** 2 * float(avar_basis(taus[:1])["quantisation"][0]) / avar[0]
    use = TERMS if q_share >= 0.10 else TERMS[1:]
    weights = np.sqrt(edf / 2.0)
    coef, ssr = _nnls(avar_basis(taus), avar, weights, use, REFINE)
    aic = {"without_gauss_markov": _aic(coef, ssr)}
    tau_c = 0.0
    grid = _gm_grid(taus)
    if len(taus) > len(use) + 2:  # the grid's T and σ_GM need points beyond the other terms'
        gm_coef, gm_tau, gm_ssr = fit_with_gm(taus, avar, weights, use, grid)
        aic["with_gauss_markov"] = _aic(gm_coef, gm_ssr, 1 if gm_coef["gauss_markov"] > 0 else 0)
        # a T at an end of the grid is no bend the data show: there a GM drift is a random walk (or white
        # noise) by another name
        inside = grid[0][0] < gm_tau < grid[-1][0]
        if gm_coef["gauss_markov"] > 0 and inside and aic["with_gauss_markov"] < aic["without_gauss_markov"]:
            # the test on the grid's T alone, for the hold as for its draws: the refinement only moves T
            on_grid = fit_with_gm(taus, avar, weights, use, grid, refine=False)
            gain = aic["without_gauss_markov"] - _aic(on_grid[0], on_grid[2], 1)
            aic["critical_difference"] = _critical_difference(taus, _model(coef), n, rate, edf, weights, use, grid)
            if gain > aic["critical_difference"]:
                coef, tau_c = gm_coef, gm_tau
    gm = bool(coef.get("gauss_markov"))
    quant = coef["quantisation"] if "quantisation" in use else None
    coef.setdefault("quantisation", 0.0)
    edf = np.array([_edf(allantools, ALPHA[dominant(coef, t, tau_c)], t, rate, n) for t in taus])
    lo, hi = [], []
    for d, e in zip(dev, edf):
        a, b = allantools.confidence_interval(float(d), float(e), ci=CI)
        lo.append(float(a))
        hi.append(float(b))
    model = _model(coef, tau_c)
    fit = model_adev(model, taus)
    estimate = {"white_density_g_rtHz": coef["density"], "bias_instability_g": coef["bias_instability"],
                "random_walk_g_rts": coef["random_walk"], "quantisation_g_s": coef["quantisation"],
                "gauss_markov_sigma_g": coef.get("gauss_markov", 0.0), "gauss_markov_tau_s": tau_c}
    interval = _bootstrap(taus, model, n, rate, edf, weights, use, gm, estimate)
    if quant is None:
        interval.pop("quantisation_g_s", None)
    if gm:  # the GM model has no flicker floor (fit_with_gm): B is not fitted, null
        interval.pop("bias_instability_g", None)
    return AxisNoise(axis, [float(t) for t in taus], [float(d) for d in dev], lo, hi, [float(e) for e in edf],
                     coef["density"], None if gm else coef["bias_instability"], coef["random_walk"], quant,
                     [float(v) for v in fit], n, float(rate), float(t0), float(t1),
                     coef["gauss_markov"] if gm else None, tau_c if gm else None, aic, interval)


def _critical_difference(taus, null: NoiseModel, n: int, rate: float, edf, weights, use, grid) -> float:
    """What the Gauss–Markov term gains in the criterion on holds without one: the SELECT_QUANTILE point
    of AIC(without) − AIC(with) over SELECT draws from the model fitted without it (`_draws`, which
    carry the correlation of neighbouring τ). The AIC takes the residuals as independent, and they are
    not (overlapping estimates share data): a walk's few long-τ points come out low or high together,
    and a bend at T follows them; taken wherever the AIC is lower, the term was in 12 of 20 bench holds of
    a random walk."""
    gains = []
    for avar in _draws(taus, null, n, rate, edf, model_adev(null, taus) ** 2, SELECT):
        c0, s0 = _nnls(avar_basis(taus), avar, weights, use, REFINE)
        c1, _t, s1 = fit_with_gm(taus, avar, weights, use, grid, refine=False)
        gains.append(_aic(c0, s0) - _aic(c1, s1, 1 if c1["gauss_markov"] > 0 else 0))
    return float(np.quantile(gains, SELECT_QUANTILE))


def _bootstrap(taus, model: NoiseModel, n: int, rate: float, edf, weights, use, gm: bool,
               estimate: dict) -> dict[str, tuple[float, float]]:
    """68.3 % intervals of the parameters of the chosen model structure (module docstring). The fit is
    biased (a Gauss–Markov T comes out short on a few hours' hold), and more so the further its truth
    lies: so the draws are made twice, first PILOT of them from the fitted model, whose medians
    against the estimate give each parameter's bias there, then BOOTSTRAP from the model with that
    bias taken out (θ_c = θ̂²/median on a log scale); the interval is the set of values whose draws
    would hold θ̂ between their 15.9 and 84.1 % points q: first taking those to scale with the value,
    (θ_c·θ̂/q₈₄, θ_c·θ̂/q₁₆), or shifted, θ̂ + θ_c − q, where a point is 0; then, as they do not (their
    spread grows with the value), each end moved by INVERT_ROUNDS steps of `_inverted`."""
    grid = _gm_grid(taus)

    def fits(m: NoiseModel, count: int) -> dict[str, np.ndarray]:
        out: dict[str, list[float]] = {}
        for avar in _draws(taus, m, n, rate, edf, model_adev(m, taus) ** 2, count):
            for k, v in _fit(taus, avar, weights, use, gm, grid).items():
                out.setdefault(k, []).append(v)
        return {k: np.asarray(v) for k, v in out.items()}

    centre = dict(estimate)
    for _ in range(PILOT_ROUNDS):
        pilot = fits(_from_params(centre), PILOT)
        for k, v in pilot.items():
            e, mid = float(estimate[k]), float(np.median(v))
            centre[k] = centre[k] * e / mid if e > 0 and mid > 0 else centre[k]
    drawn = fits(_from_params(centre), BOOTSTRAP)
    ends = {k: _ends(v, float(estimate[k]), centre[k]) for k, v in drawn.items()}
    # σ_GM and T come out short together (a shorter T leaves less of σ_GM within the hold): their ends are
    # drawn together, so that the draws at an end have the bias the estimate had
    groups = [tuple(k for k in GM_PAIR if k in ends)] + [(k,) for k in ends if k not in GM_PAIR]
    for _ in range(INVERT_ROUNDS):
        for group in (g for g in groups if g):
            for side in (0, 1):
                # an interval narrower than WIDE: the spread does not change across it (the white density's)
                moved = {k: ends[k][side] for k in group if ends[k][side] > 0 and ends[k][1] > WIDE * ends[k][0]}
                if not moved:
                    continue
                v = fits(_from_params({**centre, **moved}), INVERT)
                for k in moved:
                    new = _inverted(v[k], ends[k][side], side, float(estimate[k]))
                    ends[k] = (new, ends[k][1]) if side == 0 else (ends[k][0], new)
    out = {k: (max(0.0, lo), hi) for k, (lo, hi) in ends.items()}
    if "gauss_markov_tau_s" in out:  # past the grid no bend shows: T is bounded by the hold, not above it
        lo, hi = out["gauss_markov_tau_s"]
        out["gauss_markov_tau_s"] = (min(lo, grid[-1][0]), min(hi, grid[-1][0]))
    return out


def _ends(v: np.ndarray, e: float, c: float) -> tuple[float, float]:
    """The interval from draws v at the value c, taking their percentiles to scale with the value."""
    lo, hi = (float(q) for q in np.percentile(v, [50.0 * (1.0 - CI), 50.0 * (1.0 + CI)]))
    if e > 0 and lo > 0:
        return c * e / hi, c * e / lo
    return max(0.0, e + c - hi), e + c - lo


def _inverted(v: np.ndarray, end: float, side: int, e: float) -> float:
    """One step of the test inversion at an end of an interval, from refits v of draws made with the
    parameter at that end: the end moved so that the estimate e would sit at their 84.1 % point (lower
    end, side 0) or 15.9 % point (upper end, side 1). The draws' spread grows with the value (a longer T
    is seen over fewer of its own lengths), so the end found by scaling the centre's spread lies too
    close to the estimate, and the truth beyond it."""
    q = float(np.percentile(v, 50.0 * (1.0 + CI) if side == 0 else 50.0 * (1.0 - CI)))
    if e > 0 and q > 0:
        return end * e / q
    return end + e - q


def _from_params(p: dict[str, float]) -> NoiseModel:
    return NoiseModel(density=p.get("white_density_g_rtHz", 0.0), bias_instability=p.get("bias_instability_g", 0.0),
                      random_walk=p.get("random_walk_g_rts", 0.0), quantisation=p.get("quantisation_g_s", 0.0),
                      gm_sigma=p.get("gauss_markov_sigma_g", 0.0), gm_tau=p.get("gauss_markov_tau_s", 0.0))


def _draws(taus, model: NoiseModel, n: int, rate: float, edf, avar_fit, count: int) -> np.ndarray:
    """`count` draws of σ_A² at `taus` (count, len(taus)): the relative scatter of the ADEV of
    series drawn from the fitted model (adev/draw.py), which holds the correlation of the
    overlapping estimates between τ, scaled to the fitted σ_A². A hold of more than SIM_ROWS samples
    is drawn twice per draw: at its rate divided by a power of two D (SIM_ROWS samples over the same
    length of time), whose ADEV at τ ≥ D/rate is that of the same noise; and at its own rate for
    SIM_ROWS samples, for the τ below D/rate, whose relative scatter about the mean is shrunk by
    √(SIM_ROWS/n) (at these τ the estimates rest on thousands of degrees of freedom, where the scatter
    goes as 1/√n). A τ neither draw reaches keeps a χ²_edf/edf draw of its own."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    d = 1
    while n // d > SIM_ROWS:
        d *= 2
    m = np.rint(np.asarray(taus) * rate).astype(np.int64)
    out = avar_fit * rng.chisquare(np.broadcast_to(edf, (count, len(edf)))) / edf
    parts = [(m >= d, n // d, rate / d, 1.0)]
    if d > 1:
        parts.append((m < d, SIM_ROWS, rate, math.sqrt(SIM_ROWS / n)))
    sims = [np.full((count, int(sel.sum())), np.nan) for sel, *_ in parts]
    for i in range(0, count, DRAW_CHUNK):  # DRAW_CHUNK series side by side: one ADEV pass for them
        c = min(DRAW_CHUNK, count - i)
        for (sel, n_sim, rate_sim, _), sim in zip(parts, sims):
            y = series(model, n_sim, rate_sim, rng, c)
            for j, (t_s, dev_s, _) in enumerate(oadev_octave(y, 0, n_sim, rate_sim)):
                at = {int(round(t * rate)): v for t, v in zip(t_s, dev_s)}
                sim[i + j] = [at.get(int(k), np.nan) ** 2 for k in m[sel]]
    for (sel, _, _, shrink), sim in zip(parts, sims):
        ok = np.all(np.isfinite(sim), axis=0)
        scale = np.where(ok, np.mean(np.where(ok, sim, 1.0), axis=0), 0.0)
        ok &= scale > 0
        cols = np.flatnonzero(sel)[ok]
        out[:, cols] = avar_fit[cols] * (1.0 + (sim[:, ok] / scale[ok] - 1.0) * shrink)
    return out


def _edf(allantools, alpha: int, tau: float, rate: float, n: int) -> float:
    m = max(1, int(round(tau * rate)))
    try:
        e = float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n + 1, overlapping=True, modified=False))
    except Exception:  # noqa: BLE001 — outside Greenhall's table: the simple estimate
        e = float(allantools.edf_simple(n + 1, m, alpha))
    return max(e, 1.0) if math.isfinite(e) else 1.0


def analyse_windows(samples, windows: list[dict], rate: float | None, columns=None) -> dict[str, AxisNoise]:
    """The ADEV analysis of the run's `sample … as noise` windows (the longest one, per axis) of the
    accelerations, or of `columns` (an (n, 3) array of the same rows: the gyro's, adev/gyro_noise.py)."""
    cands = [w for w in windows if w.get("phase") == NAME and w.get("measurement") is None
             and w.get("t0") is not None and w.get("t1") is not None]
    if not cands or not rate:
        return {}
    w = max(cands, key=lambda w: float(w["t1"]) - float(w["t0"]))
    sl = samples.window(float(w["t0"]), float(w["t1"]))
    n = sl.stop - sl.start
    if n < MIN_SAMPLES:
        return {}
    # each axis's fit, draws and intervals are a fixed cost of seconds whatever the hold's length, and
    # independent: one forked process each, the same numbers as one after another; they are forked by a
    # process that imports allantools (and the parts of SciPy behind it) while this one reads the hold,
    # so that the import is not spent after the reading (engine/base/forked.py)
    fitting = Prepared(("allantools",))
    try:
        # the three axes in one reading of the hold, in blocks: memory of a few blocks, not of the hold
        adevs = oadev_octave(samples.accel if columns is None else columns, sl.start, sl.stop, rate)
        jobs = [(axis, *_kept(taus, dev), n, rate, float(w["t0"]), float(w["t1"]))
                for axis, (taus, dev, _n) in zip(AXES, adevs)]
        fits = fitting.map(analyse_adev, jobs)
    finally:
        fitting.close()
    return {job[0]: r for job, r in zip(jobs, fits) if r is not None}


def statement(a: AxisNoise) -> str:
    """One sentence of the summary per axis, from the same numbers as result.json's noise.<axis>."""
    parts = [f"white noise {a.white_density_g_rtHz * 1e6:.3g} µg/√Hz" if a.white_density_g_rtHz is not None else None,
             f"bias instability {a.bias_instability_g * 1e6:.3g} µg" if a.bias_instability_g is not None else None,
             f"random walk {a.random_walk_g_rts * 1e6:.3g} µg/√s" if a.random_walk_g_rts is not None else None,
             f"quantisation {a.quantisation_g_s * 1e6:.3g} µg·s" if a.quantisation_g_s is not None else None,
             (f"Gauss–Markov drift {a.gauss_markov_sigma_g * 1e6:.3g} µg with correlation time {a.gauss_markov_tau_s:.3g} s"
              if a.gauss_markov_sigma_g is not None else None)]
    low = a.adev_g.index(min(a.adev_g))
    return (f"Noise of the {a.axis} axis (Allan deviation over {a.tau_s[0]:.3g}–{a.tau_s[-1]:.3g} s, "
            f"{a.n_samples} samples): " + ", ".join(p for p in parts if p)
            + f"; the lowest ADEV is {a.adev_g[low] * 1e6:.3g} µg at τ = {a.tau_s[low]:.3g} s "
            f"(bias instability reads as 0.664·B = {FLICKER_ADEV * (a.bias_instability_g or 0) * 1e6:.3g} µg).")
