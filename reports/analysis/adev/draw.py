"""A series drawn from a noise model: the output of a sensor whose noise is engine/model/noise.NoiseModel,
for the parametric bootstrap of the Allan fit (allan.py).

Each term by its own construction at the given rate (the one-sided PSDs of engine/model/noise.py):
white noise of density N as samples of σ = N·√(rate/2); a random walk K as the running sum of steps
of σ = K/√rate; a first-order Gauss–Markov drift as the AR(1) process of coefficient e^(−1/(rate·T)),
started in its steady state; bias instability B as flicker noise of PSD B²/(π f), shaped in the
frequency domain; quantisation Q as the rate times the differences of white phase of σ = Q
(ADEV √3·Q/τ). The bootstrap takes the relative scatter of the draws' ADEV, not their level, so the
discretisation of a term at the shortest τ does not bias it.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.model.noise import NoiseModel


def series(model: NoiseModel, n: int, rate: float, rng: np.random.Generator, count: int | None = None) -> np.ndarray:
    """n samples at `rate` of a sensor whose noise is `model` (g): (n,), or `count` such series side by
    side, (n, count) (a view of series laid out one after the other, each contiguous)."""
    shape = (1 if count is None else count, n)
    y = np.zeros(shape)
    if model.density:
        y += model.density * math.sqrt(rate / 2.0) * rng.standard_normal(shape)
    if model.random_walk:
        y += np.cumsum(model.random_walk / math.sqrt(rate) * rng.standard_normal(shape), axis=1)
    if model.gm_sigma and model.gm_tau:
        from scipy.signal import lfilter  # start-up: scipy only for a noise fit

        phi = math.exp(-1.0 / (rate * model.gm_tau))
        e = model.gm_sigma * math.sqrt(1.0 - phi * phi) * rng.standard_normal(shape)
        e[:, 0] = model.gm_sigma * rng.standard_normal(shape[0])
        y += lfilter([1.0], [1.0, -phi], e, axis=1)
    if model.bias_instability:
        f = np.fft.rfftfreq(n, 1.0 / rate)
        amp = np.zeros_like(f)
        # E|Y_k|² = n·rate·S(f_k)/2 for the DFT of a real series of one-sided PSD S
        amp[1:] = np.sqrt(n * rate * model.bias_instability ** 2 / (math.pi * f[1:]) / 4.0)
        fshape = (shape[0], f.size)
        y += np.fft.irfft(amp * (rng.standard_normal(fshape) + 1j * rng.standard_normal(fshape)), n, axis=1)
    if model.quantisation:
        y += np.diff(model.quantisation * rng.standard_normal((shape[0], n + 1)), axis=1) * rate
    return y[0] if count is None else y.T
