"""Speed of the model: increments of a two-frame move for 10^6 poses, one full-turn range solve.

    python bench/bench_model.py

Targets (issue 2): increments of 10^6 poses < 0.5 s; one full-turn range solve < 20 ms. Prints the
best and the median of several repeats (the machine is shared; the best is the honest figure of
the code, the median of the moment), and the same for the inverse (angle_for_increment).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model import region

STEP = 2 * math.pi / 180 / 3600


def timed(fn, repeats: int) -> tuple[float, float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # --help, nothing else
    rng = np.random.default_rng(0)
    poses = rng.uniform(-math.pi, math.pi, size=(1_000_000, 3))
    move = model.pose_vector(middle=STEP, inner=STEP)
    geom = model.PAPER_GEOMETRY
    model.increment(geom, poses[:1000], move)  # warm up (imports, first allocation)

    best, med = timed(lambda: model.increment(geom, poses, move), 7)
    print(f"increment, 2-frame move, 10^6 poses:        best {best * 1e3:7.1f} ms  median {med * 1e3:7.1f} ms"
          f"  (target < 500 ms) {'OK' if best < 0.5 else 'SLOW'}")

    sub = poses[:100_000]
    generic = lambda: model.dcm(geom, sub + move) @ geom.f_n - model.dcm(geom, sub) @ geom.f_n  # noqa: E731
    best_ref, _ = timed(generic, 3)
    print(f"  generic matrix chain (reference), 10^5:   best {best_ref * 1e3:7.1f} ms"
          f"  (x10 ≈ {best_ref * 1e4:.0f} ms for 10^6)")

    solve = lambda: region.effective_intervals(geom, [0, 0, 0], move, ["x", "y"], 1e-6, "middle")  # noqa: E731
    solve()
    best, med = timed(solve, 50)
    print(f"effective_intervals, x+y, full turn:        best {best * 1e3:7.2f} ms  median {med * 1e3:7.2f} ms"
          f"  (target < 20 ms) {'OK' if best < 0.02 else 'SLOW'}")
    solve3 = lambda: region.effective_intervals(geom, [0, 0, 0], move, ["x", "y", "z"], 1e-6, "middle")  # noqa: E731
    best, med = timed(solve3, 50)
    print(f"effective_intervals, x+y+z, full turn:      best {best * 1e3:7.2f} ms  median {med * 1e3:7.2f} ms")

    inv = lambda: model.angle_for_increment(geom, [0, 0, 0], move, "z", 0.5e-6, "middle")  # noqa: E731
    best, med = timed(inv, 50)
    print(f"angle_for_increment, one axis, full turn:   best {best * 1e3:7.2f} ms  median {med * 1e3:7.2f} ms")

    best, med = timed(lambda: region.region_map(geom, [0, 0, 0], move, ["x", "y"], 1e-6, ["middle", "inner"], 361), 5)
    print(f"region_map 361 x 361:                       best {best * 1e3:7.1f} ms  median {med * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
