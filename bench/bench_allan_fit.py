"""The Allan fit on simulated holds: σ of a difference at the shipped dwells, the Gauss–Markov term,
the parameters' intervals (reports/analysis/allan.py; docs/results.md, "Noise").

Per seed, a hold as long as procedures/noise-allan.yaml's (8 h; `--hours` for another) at 20 Hz of white noise 2 µg/√Hz plus a Gauss–Markov drift (2 µg, 600 s) or a
random walk (0.12 µg/√s) is fitted; the fitted model's σ of a difference (dead time 2 s) at 20 and 60 s
is compared with the true model's (item 5 of issue 25 asks for 10 %) and with the hold's own: the RMS
of after − before differences of window means taken along the hold itself (windows overlapping by three
quarters), which scatters about the true model's by a few per cent (about 3 % at one standard deviation on
an 8 h hold, 4.5 % on a 4 h hold, for the random walk). Prints per sensor the
largest |ratio − 1| against each, the seeds past 10 % against the true model with their hold's own
ratio, how often the term was taken, and how often each 68.3 % interval held the true value.

    python bench/bench_allan_fit.py [--seeds 20] [--hours H]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import yaml
from scipy.signal import lfilter

from tiltlab.engine.lang.units import TIME, parse_quantity
from tiltlab.engine.model.noise import NoiseModel, difference_sigma
from tiltlab.reports.analysis.allan import analyse_axis

RATE = 20.0
SHIPPED = Path(__file__).resolve().parents[1] / "procedures" / "noise-allan.yaml"
DWELLS_S, DEAD_S = (20.0, 60.0), 2.0


def gauss_markov(rng, n: int, sigma: float, tau: float) -> np.ndarray:
    phi = math.exp(-1.0 / (RATE * tau))
    e = sigma * math.sqrt(1.0 - phi * phi) * rng.standard_normal(n)
    e[0] = sigma * rng.standard_normal()
    return lfilter([1.0], [1.0, -phi], e)


SENSORS = {  # name: (true model, drift generator, {result.json key: true value})
    "gauss-markov": (NoiseModel(density=2e-6, gm_sigma=2e-6, gm_tau=600.0),
                     lambda rng, n: gauss_markov(rng, n, 2e-6, 600.0),
                     {"white_density_g_rtHz": 2e-6, "gauss_markov_sigma_g": 2e-6, "gauss_markov_tau_s": 600.0}),
    "random-walk": (NoiseModel(density=2e-6, random_walk=0.12e-6),
                    lambda rng, n: np.cumsum(0.12e-6 / math.sqrt(RATE) * rng.standard_normal(n)),
                    {"white_density_g_rtHz": 2e-6, "random_walk_g_rts": 0.12e-6}),
}


def own_sigma(x: np.ndarray, dwell_s: float, dead_s: float) -> float:
    """σ of after − before the hold itself shows: windows of dwell_s, dead_s apart, started every
    quarter dwell along it."""
    m, g = int(dwell_s * RATE), int(dead_s * RATE)
    c = np.concatenate([[0.0], np.cumsum(x)])
    s = np.arange(0, len(x) - (2 * m + g), max(1, m // 4))
    d = (c[s + 2 * m + g] - c[s + m + g]) / m - (c[s + m] - c[s]) / m
    return float(np.sqrt(np.mean(d * d)))


def shipped_hold_h() -> float:
    params = yaml.safe_load(SHIPPED.read_text(encoding="utf-8"))["params"]
    return parse_quantity(params["hold"], TIME).value / 3600.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--hours", type=float, default=None, help="the hold (default: the shipped procedure's)")
    args = ap.parse_args()
    hours = args.hours if args.hours is not None else shipped_hold_h()
    n = int(RATE * 3600 * hours)
    ok = True
    for name, (true, drift, truth) in SENSORS.items():
        worst, worst_own, past, chosen, held = 0.0, 0.0, [], 0, {k: 0 for k in truth}
        for seed in range(100, 100 + args.seeds):
            rng = np.random.default_rng(seed)
            x = 2e-6 * math.sqrt(RATE / 2) * rng.standard_normal(n) + drift(rng, n)
            a = analyse_axis("x", x, RATE)
            j = a.to_json()
            for t in DWELLS_S:
                fitted, own = difference_sigma(a.model, t, DEAD_S), own_sigma(x, t, DEAD_S)
                r = fitted / difference_sigma(true, t, DEAD_S)
                worst, worst_own = max(worst, abs(r - 1)), max(worst_own, abs(fitted / own - 1))
                if abs(r - 1) > 0.10:
                    past.append(f"seed {seed} at {t:g} s: fitted/true {r:.3f}, the hold's own/true "
                                f"{own / difference_sigma(true, t, DEAD_S):.3f}")
            chosen += a.gauss_markov_sigma_g is not None
            for k, v in truth.items():
                held[k] += j[f"{k}_lo"] is not None and j[f"{k}_lo"] <= v <= j[f"{k}_hi"]
        print(f"{name}: {args.seeds} holds of {hours:g} h at {RATE:g} Hz")
        print(f"  σ of a difference at {', '.join(f'{t:g}' for t in DWELLS_S)} s: largest |fitted/true − 1| "
              f"{worst:.3f} (asked: <= 0.10); largest |fitted/the hold's own − 1| {worst_own:.3f}")
        for line in past:
            print(f"    past 10 %: {line}")
        print(f"  Gauss–Markov term taken in {chosen} of {args.seeds}")
        print("  68.3 % interval held the truth: " + ", ".join(f"{k} {v} of {args.seeds}" for k, v in held.items()))
        ok &= worst <= 0.10
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
