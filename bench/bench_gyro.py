"""Truth on simulated gyros: procedures/gyro-rate-transfer.yaml on the simulated rate table, 20 seeds.

For each seed and gyro axis, every estimate of result.json's `gyro.<axis>` (bias, scale factor,
nonlinearity, asymmetry) is compared with what the same fit gives on the simulator's noise-free output
at the run's points ((1 + s)·x + K2·x² + b + G·f, x the input along the axis with the earth's rate),
in units of its σ; the scale factor also with the simulator's own s. Prints per estimate the largest
|z|, the RMS z and the mean z over seeds and axes (every |z| must be <= 4, the RMS near 1, the mean
near 0), and the wall time.

    python bench/bench_gyro.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from tiltlab.drivers.sim.settings import ImuSimParams
from tiltlab.engine.app import session
from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model.station import load_station
from tiltlab.reports.analysis.gyro import RatePoint, fit_axis
from tiltlab.reports.analysis.run import analyse_run

ROOT = Path(__file__).resolve().parents[1]
PROC = ROOT / "procedures/gyro-rate-transfer.yaml"
STATION = ROOT / "procedures/stations/rate-table.yaml"
KEYS = ("bias_dph", "scale_factor_ppm", "nonlinearity_ppm", "asymmetry_ppm")


def truth(params, axis: str, points) -> dict:
    i = AXES.index(axis)
    f = 1.0 if axis == "z" else 0.0  # z stays up while the outer frame turns; x and y horizontal
    rad = math.pi / 180
    exact = [RatePoint(q.rate_dps, ((1 + params.scale_factor[i]) * q.rate_dps * rad
                                    + params.k2[i] * (q.rate_dps * rad) ** 2 + params.bias[i]
                                    + params.g_sensitivity[i] * f) / rad, q.sigma_dps) for q in points]
    t = fit_axis(axis, exact)
    return {k: getattr(t, k) for k in KEYS}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    params = ImuSimParams.from_station(load_station(STATION)).gyro
    z: dict[str, list[float]] = {k: [] for k in (*KEYS, "scale_factor_ppm vs s")}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            result = session.start(str(PROC), out=Path(tmp) / f"s{seed}", seed=seed, reports=False)
            gyro = analyse_run(result.run_dir)[2].gyro
            assert sorted(gyro) == list(AXES), f"seed {seed}: axes {sorted(gyro)}"
            for a, g in gyro.items():
                t = truth(params, a, g.points)
                for k in KEYS:
                    z[k].append((getattr(g, k) - t[k]) / g.sigma[k])
                z["scale_factor_ppm vs s"].append(
                    (g.scale_factor_ppm - params.scale_factor[AXES.index(a)] * 1e6) / g.sigma["scale_factor_ppm"])
    wall = time.perf_counter() - t0
    print(f"{args.seeds} seeds x 3 axes, {wall:.1f} s wall")
    bad = 0
    for k, v in z.items():
        v = np.array(v)
        worst = float(np.abs(v).max())
        bad += int((np.abs(v) > 4).sum())
        print(f"  {k:24s} max |z| {worst:5.2f}   RMS z {float(np.sqrt(np.mean(v ** 2))):5.2f}   "
              f"mean z {float(v.mean()):+5.2f}")
    print(f"estimates beyond 4 sigma: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
