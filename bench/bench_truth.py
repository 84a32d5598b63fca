"""Truth on simulated sensors (issue 10, item 6): 20 seeds on each drifting 10 ug station.

Prints, per station: how many steps of 0.8 r or less were called resolved (must be 0), in how many
seeds the bracket contains r (must be at least 19 of 20), and the RMS of (observed − true)/σ over all
steps (must be at most 1.5), with σ the report's (the station's noise model) and, for comparison, the
σ the windows alone give (blocking with an AR(1) floor: the former method, blind to drift slower than a
window). The truth is the noise-free twin run (reports/truth.py).

    python bench/bench_truth.py [--seeds 20]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from tiltlab.reports.truth import truth_figures

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    ok = True
    for station in ("drift-gm", "drift-rw"):
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as work:
            f = truth_figures(DATA / "procedures" / "truth-staircase.yaml", DATA / "stations" / f"{station}.yaml",
                              range(args.seeds), work)
        n = len(f.seeds)
        zs = [z for s in f.seeds for z in s.z]
        print(f"{station}: {n} seeds, {len(zs)} steps, {time.perf_counter() - t0:.0f} s wall")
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
