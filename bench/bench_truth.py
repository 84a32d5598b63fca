"""Truth on simulated sensors (issue 10, item 6): 20 seeds on each drifting 10 ug station.

Each station is run twice: with the noise model its file gives (the simulator's own drift), and with
the model measured on it by procedures/noise-allan.yaml (a 4 h hold, fitted: white, bias instability,
random walk), which is how a real station gets its model. Prints, per case: how many steps of 0.8 r or less were called resolved (must be 0), in how many
seeds the bracket contains r (must be at least 19 of 20), and the RMS of (observed − true)/σ over all
steps (must be at most 1.5), with σ the report's (the station's noise model) and, for comparison, the
σ the windows alone give (blocking with an AR(1) floor: the former method, blind to drift slower than a
window). The truth is the noise-free twin run (testing/truth.py).

    python bench/bench_truth.py [--seeds 20] [--no-fitted]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

from tiltlab.testing.truth import fitted_station, truth_figures

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--no-fitted", action="store_true", help="skip the runs on the fitted noise model")
    args = ap.parse_args()
    ok = True
    cases = [(s, False) for s in ("drift-gm", "drift-rw")] + ([] if args.no_fitted else [("drift-gm", True),
                                                                                          ("drift-rw", True)])
    for station, fitted in cases:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as work:
            path = DATA / "stations" / f"{station}.yaml"
            if fitted:  # the model measured by noise-allan on the station itself, not its simulator's truth
                path = fitted_station(path, work)
                model = json.loads((Path(work) / "noise.json").read_text())["noise"]["x"]
                fit = (f"fitted: white {model['white_density_g_rtHz'] * 1e6:.3g} ug/sqrt(Hz), bias instability "
                       f"{model['bias_instability_g'] * 1e6:.3g} ug, random walk {model['random_walk_g_rts'] * 1e6:.3g} ug/sqrt(s)")
            f = truth_figures(DATA / "procedures" / "truth-staircase.yaml", path, range(args.seeds), Path(work) / "t")
        n = len(f.seeds)
        zs = [z for s in f.seeds for z in s.z]
        label = f"{station} ({fit})" if fitted else f"{station} (the station file's model: the simulator's drift)"
        print(f"{label}: {n} seeds, {len(zs)} steps, {time.perf_counter() - t0:.0f} s wall")
        print(f"  steps <= 0.8 r called resolved: {f.resolved_small} (must be 0)")
        print(f"  bracket contains r = {f.r_g * 1e6:g} ug: {f.bracketed} of {n} (must be >= {math.ceil(0.95 * n)})")
        print(f"  RMS of (observed - true)/sigma: {f.rms_z:.2f} (must be <= 1.5)")
        zw = [z for s in f.seeds for z in s.z_windows]
        if zw:
            print(f"  the same with the windows' sigma alone: {math.sqrt(sum(z * z for z in zw) / len(zw)):.2f}")
        lows = sorted({round(s.lower_g * 1e6, 3) for s in f.seeds if s.lower_g})
        ups = sorted({round(s.upper_g * 1e6, 3) for s in f.seeds if s.upper_g})
        print(f"  brackets: lower in {lows} ug, upper in {ups} ug")
        ok &= f.resolved_small == 0 and f.bracketed >= math.ceil(0.95 * n) and f.rms_z <= 1.5
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
