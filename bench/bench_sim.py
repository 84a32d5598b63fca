"""Speed of the simulated station, without the engine: what the runtime pays per scan for it.

Prints the cost of `SimTurntable.status()` and `SimImu.read()` per 10 ms scan (table at rest and
table moving), and the virtual/wall ratio of the paper's 8-step process driven by a bare loop with
60 s dwells at 200 Hz (~20 minutes of station time): the runtime's budget is 2.4 s for all of it.

    python bench/bench_sim.py
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from tiltlab.drivers.clock import VirtualClock
from tiltlab.drivers.factory import make_drivers
from tiltlab.engine.model.station import load_station

PAPER = Path(__file__).resolve().parents[1] / "procedures" / "stations" / "paper.yaml"
DEG = math.pi / 180
ARCSEC = DEG / 3600
SCAN = 0.01


def rig(seed=0):
    station = load_station(PAPER)
    clock = VirtualClock()
    table, imu = make_drivers(station, clock, seed=seed)
    table.connect()
    table.enable()
    imu.start()
    return station, clock, table, imu


def per_call(fn, clock, n=20000, repeats=5) -> float:
    """µs per call of fn() with the clock advanced by a scan between calls.

    The machine is shared: the best of `repeats` loops with the call, minus the best of as many
    loops without it.
    """
    with_call, bare = math.inf, math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
            clock.advance(SCAN)
        t1 = time.perf_counter()
        for _ in range(n):
            clock.advance(SCAN)
        t2 = time.perf_counter()
        with_call, bare = min(with_call, t1 - t0), min(bare, t2 - t1)
    return max(with_call - bare, 0.0) / n * 1e6


def eight_steps(dwell=60.0, settle=5.0, repeats=3):
    station, clock, table, imu = rig(seed=1)
    n_samples = 0

    def scan_until(t_end):
        nonlocal n_samples
        while clock.now() < t_end - 1e-9:
            table.status()
            n_samples += len(imu.read())
            clock.advance(SCAN)

    def settle_in_position():
        nonlocal n_samples
        while True:
            st = table.status()
            if all(st.in_position.values()) and not st.moving:
                break
            n_samples += len(imu.read())
            clock.advance(SCAN)
        scan_until(clock.now() + settle)

    def measure(moves):
        scan_until(clock.now() + dwell)
        for frame, delta in moves:
            table.move_by(frame, delta)
        settle_in_position()
        scan_until(clock.now() + dwell)

    wall0 = time.perf_counter()
    for frame, angle in (("outer", 0.0), ("inner", 0.0), ("middle", 90 * DEG)):
        table.move_to(frame, angle)
        settle_in_position()
    for _ in range(repeats):
        measure((("inner", 2 * ARCSEC), ("middle", 2 * ARCSEC)))
    table.move_to("middle", 0.0)
    settle_in_position()
    measure((("middle", 2 * ARCSEC),))
    for frame in ("outer", "middle", "inner"):
        table.move_to(frame, 0.0)
    settle_in_position()
    wall = time.perf_counter() - wall0
    return clock.now(), wall, n_samples


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # --help, nothing else
    _, clock, table, imu = rig()
    print(f"status() at rest:    {per_call(table.status, clock):6.2f} us per scan")
    print(f"read() at rest:      {per_call(imu.read, clock):6.2f} us per scan (200 Hz: 2 samples)")
    table.move_to("outer", 1e6 * DEG)  # a very long slew: moving throughout
    clock.advance(2.0)
    print(f"status() moving:     {per_call(table.status, clock, n=5000):6.2f} us per scan")
    print(f"read() moving:       {per_call(imu.read, clock, n=5000):6.2f} us per scan")
    virtual, wall, n = eight_steps()
    print(f"8-step process, 60 s dwells, 200 Hz, bare loop: {virtual:.0f} s virtual in {wall:.3f} s wall, "
          f"ratio {virtual / wall:.0f}x, {n} samples")


if __name__ == "__main__":
    main()
