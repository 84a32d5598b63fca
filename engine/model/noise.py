"""The station's noise model and the σ of a window-mean difference it implies.

One formula for `tiltlab check` (W452, before the run) and for the reports' σ (after it): a
measurement estimates its increment as a weighted sum of window means, Δ = Σ c_i·mean_i with Σ c_i = 0
(before/after: c = (−1, +1); before/after/back: (−w₁, +1, −w₂)), and its variance under a noise of
one-sided power spectral density S(f) is

    σ² = ∫₀^∞ S(f) |H(f)|² df,   H(f) = Σ c_i e^{−2πi f m_i} sinc(π f τ_i)

(m_i the window's centre, τ_i its length, sinc x = sin x / x). For two windows of length τ whose starts
are T = τ + D apart (D the dead time of the move and the settle) |H|² = 4 sin²(π f T) sinc²(π f τ); for
D = 0 the result is twice the Allan variance at τ.

The model is a sum of independent terms, each with its one-sided PSD (the conventions of IEEE Std 952
and of the station file's keys):

| term | key | PSD S(f) | ADEV σ_A(τ) | difference of two means, dead time D |
|---|---|---|---|---|
| white noise, density N | `density` | N² | N/√(2τ) | N²/τ |
| bias instability (flicker), B | `bias_instability` | B²/(π f) | 0.664·B (flat) | numerical |
| random walk, K | `random_walk` | K²/(2π² f²) | K·√(τ/3) | K²·(D + 2τ/3) |
| Gauss–Markov σ_b, τ_c | `gauss_markov` | 4σ_b²τ_c/(1 + (2π f τ_c)²) | | numerical |
| quantisation, Q | `quantisation` | (white in the integral of the output) | √3·Q/τ | 4Q²/τ² (D > 0) |

`variance` evaluates the integral in the time domain: for a zero-sum filter σ² = −½ ΣΣ c_i c_j ⟨D⟩_ij
with D(u) the structure function of the term (K²|u|, 2σ_b²(1 − e^{−|u|/τ_c}), 2(B²/π)·ln|u| + const),
averaged over the two windows in closed form. tests/model/test_noise.py integrates the PSD
numerically (the definition) and proves the two equal, and the closed forms of the table.

Pure functions on dataclasses; numpy only (scipy is not needed here).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from tiltlab.engine.base.frozen import frozen

LN2 = math.log(2.0)
FLICKER_ADEV = math.sqrt(2.0 * LN2 / math.pi)  # 0.664: the ADEV floor of flicker noise of coefficient B


@frozen
class NoiseModel:
    """One axis' noise, in g-based SI units. Zero terms are absent."""

    density: float = 0.0  # g/√Hz, one-sided white noise
    bias_instability: float = 0.0  # g, B (ADEV floor 0.664·B)
    random_walk: float = 0.0  # g/√s, K (ADEV = K·√(τ/3))
    quantisation: float = 0.0  # g·s, Q (ADEV = √3·Q/τ)
    gm_sigma: float = 0.0  # g, steady-state σ of a first-order Gauss–Markov drift
    gm_tau: float = 0.0  # s, its correlation time
    date: str | None = None  # when the model was measured (a station's fitted model is dated)
    source: str | None = None  # where it comes from (a noise result, the station file)

    @property
    def white_only(self) -> bool:
        return not (self.bias_instability or self.random_walk or self.quantisation or self.gm_sigma)

    @property
    def empty(self) -> bool:
        return self.white_only and not self.density

    def scaled(self, f: float) -> "NoiseModel":
        return replace(self, density=self.density * f, bias_instability=self.bias_instability * f,
                       random_walk=self.random_walk * f, quantisation=self.quantisation * f,
                       gm_sigma=self.gm_sigma * f)

    def describe(self) -> str:
        """The model's terms in words, for diagnostics and reports."""
        parts = []
        if self.density:
            parts.append(f"white {self.density * 1e6:.3g} µg/√Hz")
        if self.bias_instability:
            parts.append(f"bias instability {self.bias_instability * 1e6:.3g} µg")
        if self.random_walk:
            parts.append(f"random walk {self.random_walk * 1e6:.3g} µg/√s")
        if self.gm_sigma:
            parts.append(f"Gauss–Markov {self.gm_sigma * 1e6:.3g} µg, τ {self.gm_tau:g} s")
        if self.quantisation:
            parts.append(f"quantisation {self.quantisation * 1e6:.3g} µg·s")
        return ", ".join(parts) or "no noise"


@frozen
class Win:
    """A window of the estimate: start (s, any origin), length τ (s), weight c of its mean."""

    start: float
    length: float
    weight: float

    @property
    def end(self) -> float:
        return self.start + self.length

    @property
    def centre(self) -> float:
        return self.start + 0.5 * self.length


# ------------------------------------------------------------------ designs

def before_after(tau: float, dead: float) -> tuple[Win, ...]:
    """after − before: two windows of τ, the second starting τ + D after the first."""
    return (Win(0.0, tau, -1.0), Win(tau + dead, tau, 1.0))


def back_weights(t_before: float, t_after: float, t_back: float) -> tuple[float, float]:
    """(w₁, w₂) of before and back that interpolate linearly to the after window's centre, so that
    after − (w₁·before + w₂·back) cancels a linear drift; (½, ½) for equal spacing."""
    span = t_back - t_before
    if span <= 0:
        return 1.0, 0.0
    w2 = (t_after - t_before) / span
    return 1.0 - w2, w2


def before_after_back(tau: float, dead1: float, dead2: float) -> tuple[Win, ...]:
    """before, after (dead time D₁ later) and back (D₂ after the after window), the drift-cancelling
    design: after − (w₁·before + w₂·back)."""
    a1 = Win(0.0, tau, 0.0)
    b = Win(tau + dead1, tau, 1.0)
    a2 = Win(2 * tau + dead1 + dead2, tau, 0.0)
    w1, w2 = back_weights(a1.centre, b.centre, a2.centre)
    return (replace(a1, weight=-w1), b, replace(a2, weight=-w2))


def windows_from_spans(spans: list[tuple[float, float]], weights: list[float]) -> tuple[Win, ...]:
    """Windows from measured [t0, t1] spans (a run's journal) and their weights."""
    return tuple(Win(float(a), float(b) - float(a), float(w)) for (a, b), w in zip(spans, weights))


# ------------------------------------------------------------------ time domain (the fast path)

def _g_rw(u: float) -> float:  # second antiderivative of |u|
    a = abs(u)
    return a * a * a / 6.0


def _g_gm(tc: float):
    def g(u: float) -> float:  # of 1 − e^{−|u|/τc}
        a = abs(u) / tc
        return tc * tc * (0.5 * a * a - (math.expm1(-a) + a))
    return g


def _g_flicker(u: float) -> float:  # of ln|u|
    a = abs(u)
    return 0.5 * a * a * math.log(a) - 0.75 * a * a if a > 0 else 0.0


def _box_mean_pairs(wins: tuple[Win, ...], G) -> float:
    """Σ_ij c_i c_j ⟨g(t − s)⟩ over window i (t) and window j (s), G the second antiderivative of g.
    Plain floats: the checker evaluates this for every measurement (and to find a sufficient dwell)."""
    total = 0.0
    for wi in wins:
        for wj in wins:
            a, b, c, d = wi.start, wi.start + wi.length, wj.start, wj.start + wj.length
            integral = G(b - c) - G(a - c) - G(b - d) + G(a - d)
            total += wi.weight * wj.weight * integral / (wi.length * wj.length)
    return total


def _endpoint_sum(wins: tuple[Win, ...], ndigits: int = 9) -> float:
    """Σ over distinct window ends of (coefficient)², the endpoints of ∫output/τ carrying c/τ each."""
    coef: dict[float, float] = {}
    for w in wins:
        for t, s in ((round(w.start, ndigits), -1.0), (round(w.end, ndigits), 1.0)):
            coef[t] = coef.get(t, 0.0) + s * w.weight / w.length
    return sum(v * v for v in coef.values())


def terms(model: NoiseModel, wins: tuple[Win, ...]) -> dict[str, float]:
    """The variance of Σ c_i·mean_i contributed by each term of the model (g²)."""
    if abs(sum(w.weight for w in wins)) > 1e-9 * max(1.0, sum(abs(w.weight) for w in wins)):
        raise ValueError("the window weights of a difference must sum to zero")
    out = {}
    if model.density:
        # R(u) = (N²/2)·δ(u) for a one-sided density N: var = (N²/2)·∫h², windows not overlapping
        out["white"] = 0.5 * model.density ** 2 * sum(w.weight ** 2 / w.length for w in wins)
    if model.random_walk:
        out["random_walk"] = -0.5 * model.random_walk ** 2 * _box_mean_pairs(wins, _g_rw)
    if model.bias_instability:
        h = model.bias_instability ** 2 / math.pi
        out["bias_instability"] = -0.5 * 2.0 * h * _box_mean_pairs(wins, _g_flicker)
    if model.gm_sigma and model.gm_tau > 0:
        out["gauss_markov"] = -0.5 * 2.0 * model.gm_sigma ** 2 * _box_mean_pairs(wins, _g_gm(model.gm_tau))
    if model.quantisation:
        out["quantisation"] = model.quantisation ** 2 * _endpoint_sum(wins)
    return {k: max(v, 0.0) for k, v in out.items()}


def _each(f, x: np.ndarray) -> np.ndarray:
    """f (one of math's) element by element: the same roundings as the scalar path."""
    x = np.asarray(x)  # a window's fixed end makes some differences plain numbers
    return np.fromiter(map(f, x.ravel().tolist()), float, x.size).reshape(x.shape)


def _flicker_log(v: float) -> float:
    return math.log(v) if v > 0 else 0.0


def _square(v: float) -> float:
    return v ** 2


def sigma_grid(model: NoiseModel, design: str, taus, dead: float, back_dead: float = 0.0,
               after_fraction: float = 1.0) -> np.ndarray:
    """σ of a design's estimate (before-after, or before-after-back with D₂ = `back_dead`) at every
    window length of `taus` (s) at once; `after_fraction`: a before-after estimate whose after window is
    that fraction of τ long (a look of the sequential test, engine/model/statistics/sequential.py): terms() over the design's windows with arrays of lengths in
    them, the same operations in the same order (_box_mean_pairs itself; math's own functions, element
    by element, for the logarithms and powers), so the same numbers. The checker's dwell search asks
    for its whole grid of lengths per noise model and dead time, and 121 calls of sigma() were most
    of a check's time. tests/model/test_noise.py holds it equal to sigma() at each length."""
    tau = np.asarray(taus, dtype=float).ravel()
    if model.empty:
        return np.zeros_like(tau)
    if after_fraction != 1.0 and design != "before-after":
        raise ValueError("an after window shorter than the dwell is the sequential test's, before-after only")
    if design == "before-after":
        wins = (Win(0.0, tau, -1.0), Win(tau + dead, after_fraction * tau, 1.0))
    elif design == "before-after-back":  # before_after_back's windows and weights, over the arrays
        c1, c2, c3 = 0.0 + 0.5 * tau, (tau + dead) + 0.5 * tau, (2 * tau + dead + back_dead) + 0.5 * tau
        w2 = (c2 - c1) / (c3 - c1)  # back_weights: the span is positive for τ > 0
        wins = (Win(0.0, tau, -(1.0 - w2)), Win(tau + dead, tau, 1.0), Win(2 * tau + dead + back_dead, tau, -w2))
    else:
        raise ValueError(f"unknown design {design!r}")

    def flicker(u):
        a = np.abs(u)
        return np.where(a > 0, 0.5 * a * a * _each(_flicker_log, a) - 0.75 * a * a, 0.0)

    parts = []
    if model.density:  # Python's w ** 2, as terms() squares each weight
        parts.append(0.5 * model.density ** 2 * sum(_each(_square, np.broadcast_to(w.weight, tau.shape)) / w.length
                                                     for w in wins))
    if model.random_walk:
        parts.append(-0.5 * model.random_walk ** 2 * _box_mean_pairs(wins, _g_rw))
    if model.bias_instability:
        h = model.bias_instability ** 2 / math.pi
        parts.append(-0.5 * 2.0 * h * _box_mean_pairs(wins, flicker))
    if model.gm_sigma and model.gm_tau > 0:
        tc = model.gm_tau

        def gm(u):
            a = np.abs(u) / tc
            return tc * tc * (0.5 * a * a - (_each(math.expm1, -a) + a))
        parts.append(-0.5 * 2.0 * model.gm_sigma ** 2 * _box_mean_pairs(wins, gm))
    if model.quantisation:  # distinct window ends (rounded, as _endpoint_sum): one length at a time
        parts.append(model.quantisation ** 2 * np.array([_endpoint_sum(
            (Win(0.0, t, -1.0), Win(t + dead, after_fraction * t, 1.0)) if design == "before-after"
            else before_after_back(t, dead, back_dead)) for t in tau.tolist()]))
    var = np.zeros_like(tau)
    for p in parts:  # terms() clips each at zero, variance() sums them in this order
        var = var + np.maximum(p, 0.0)
    return np.sqrt(var)


def variance(model: NoiseModel, wins: tuple[Win, ...]) -> float:
    return float(sum(terms(model, wins).values()))


def sigma(model: NoiseModel, wins: tuple[Win, ...]) -> float:
    """σ of the weighted difference of window means under `model` (g)."""
    return math.sqrt(variance(model, wins))


def difference_sigma(model: NoiseModel, tau: float, dead: float) -> float:
    """σ of after − before for windows of τ and dead time D."""
    return sigma(model, before_after(tau, dead))


def adev(model: NoiseModel, tau) -> np.ndarray:
    """The model's Allan deviation at τ (s): √(σ²_diff(τ, D = 0) / 2)."""
    taus = np.atleast_1d(np.asarray(tau, dtype=float))
    return np.array([math.sqrt(0.5 * variance(model, before_after(t, 0.0))) for t in taus])


def avar_basis(tau) -> dict[str, np.ndarray]:
    """Allan variance per unit coefficient² of each fitted term: σ_A² = Σ p_k² · basis_k(τ)."""
    tau = np.asarray(tau, dtype=float)
    return {"quantisation": 3.0 / tau ** 2, "density": 1.0 / (2.0 * tau),
            "bias_instability": np.full_like(tau, FLICKER_ADEV ** 2), "random_walk": tau / 3.0}
