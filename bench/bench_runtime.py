"""Speed of the scan engine.

    python bench/bench_runtime.py            # from the repository root, in the dev environment

1. The paper's 8-step procedure with 60 s dwells, a 200 Hz IMU and `repeat: 5` on both measurements
   (about 21 minutes of station time, 127 000 scans of 10 ms) on the simulated station in virtual
   time. Target (issue 4): at least 500 times faster than real time (under 2.4 s of wall time for
   20 minutes). Prints the ratio of virtual to wall time (best and median of 3).
2. The engine's own cost per scan in µs on a procedure that only waits (`wait 1200 s`, one
   interlock): the drivers are replaced by a table whose status() returns a prepared record, so
   the figure is the engine's (latching the image, the interlock, the transition, the clock) and
   not the simulator's. The same procedure on the simulator is printed beside it.
3. Beside it, Bluesky's RunEngine cost per message (`null` messages, no devices), measured in the
   same bench run in a separate environment: bluesky is not a dependency of tiltlab. The script
   uses bench/.venv-bluesky if it exists; make it with

       python3 -m venv bench/.venv-bluesky && bench/.venv-bluesky/bin/pip install bluesky

   (or point TILTLAB_BLUESKY_PYTHON at any Python with bluesky installed).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EIGHT = REPO / "procedures" / "paper-triaxial-8step.yaml"
STATION = REPO / "procedures" / "stations" / "paper.yaml"
BLUESKY_VENV = REPO / "bench" / ".venv-bluesky"
N_MESSAGES = 20_000


def twenty_minute_procedure(tmp: Path) -> Path:
    text = EIGHT.read_text(encoding="utf-8")
    text = text.replace("station: stations/paper.yaml", f"station: {STATION}")
    for axes in ("    axes: [x, y]", "    axes: [z]"):
        assert text.count(axes) == 1, axes
        text = text.replace(axes, axes + "\n    repeat: 5")
    assert "dwell: 60 s" in text
    path = tmp / "paper-8step-20min.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def bench_8step(tmp: Path) -> None:
    from tiltlab.engine.app import session

    proc = twenty_minute_procedure(tmp)
    ratios, walls = [], []
    for i in range(3):
        r = session.start(str(proc), out=tmp / f"runs{i}", reports=False)
        assert r.status == "completed", r.reason
        ratios.append(r.station_time_s / r.wall_s)
        walls.append(r.wall_s)
    print(f"8-step, 60 s dwells, repeat 5, 200 Hz: {r.station_time_s / 60:.1f} min of station time, "
          f"{r.scans} scans, {r.samples} samples")
    print(f"  wall time      best {min(walls):6.3f} s   median {statistics.median(walls):6.3f} s   (target < 2.4 s per 20 min)")
    print(f"  virtual/wall   best {max(ratios):6.0f} x   median {statistics.median(ratios):6.0f} x   (target >= 500 x)")
    print(f"  per scan       {min(walls) / r.scans * 1e6:6.1f} us, simulator and sample file included")


class _PreparedTable:
    """A table that answers status() with one prepared record: only the engine's work is left."""

    def __init__(self):
        from tiltlab.engine.core.devices import TableStatus

        self._st = TableStatus({"outer": 0.0, "middle": 0.0, "inner": 0.0},
                               {"outer": True, "middle": True, "inner": True}, True, False)

    def status(self):
        return self._st

    def connect(self): ...
    def enable(self): ...
    def move_to(self, frame, angle, rate=None): ...
    def move_by(self, frame, delta, rate=None): ...
    def stop(self): ...
    def hold(self): ...
    def disable(self): ...
    def close(self): ...


class _Off:
    def start(self): ...
    def read(self): ...
    def alive(self): return False
    def stop(self): ...
    def close(self): ...


def bench_scan_cost(tmp: Path) -> float:
    from tiltlab.drivers.clock import VirtualClock
    from tiltlab.engine.app import session

    path = tmp / "wait.yaml"
    path.write_text(f"tiltlab: 1\nprocedure: wait\ntitle: only waits\nstation: {STATION}\n"
                    "interlocks: [\"not table.fault\"]\nsteps:\n  - wait 1200 s\n", encoding="utf-8")
    proc, station = session.load(str(path), None)
    costs = []
    for i in range(3):
        clock = VirtualClock()
        r = session.start(str(path), out=tmp / f"wait{i}", proc=proc, station=station, reports=False,
                          drivers=(_PreparedTable(), _Off(), clock))
        costs.append(r.wall_s / r.scans * 1e6)
    sim = session.start(str(path), out=tmp / "wait-sim", proc=proc, station=station, reports=False)
    print(f"engine's own cost per scan (procedure that only waits, {r.scans} scans): "
          f"best {min(costs):5.2f} us   median {statistics.median(costs):5.2f} us")
    print(f"  the same on the simulated table (IMU off):                          "
          f"{sim.wall_s / sim.scans * 1e6:5.2f} us")
    return min(costs)


BLUESKY_SCRIPT = r"""
import time, statistics
from bluesky import RunEngine
from bluesky.utils import Msg
N = int(__import__("sys").argv[1])
def plan():
    for _ in range(N):
        yield Msg("null")
RE = RunEngine({})
RE(plan())  # warm up
costs = []
for _ in range(3):
    t0 = time.perf_counter()
    RE(plan())
    costs.append((time.perf_counter() - t0) / N * 1e6)
import bluesky
print(f"{min(costs):.2f} {statistics.median(costs):.2f} {bluesky.__version__}")
"""


def bench_bluesky() -> None:
    python = os.environ.get("TILTLAB_BLUESKY_PYTHON") or str(BLUESKY_VENV / "bin" / "python")
    if not Path(python).exists():
        print("Bluesky RunEngine: not measured (no bench environment with bluesky). Make one with")
        print("    python3 -m venv bench/.venv-bluesky && bench/.venv-bluesky/bin/pip install bluesky")
        return
    r = subprocess.run([python, "-c", BLUESKY_SCRIPT, str(N_MESSAGES)], capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        print(f"Bluesky RunEngine: failed to run ({r.stderr.strip().splitlines()[-1] if r.stderr else r.returncode})")
        return
    best, median, version = r.stdout.split()
    print(f"Bluesky {version} RunEngine cost per message ({N_MESSAGES} null messages, no devices): "
          f"best {float(best):5.2f} us   median {float(median):5.2f} us")


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # --help, nothing else
    with tempfile.TemporaryDirectory(prefix="tiltlab-bench-") as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        bench_8step(tmp)
        bench_scan_cost(tmp)
        bench_bluesky()
        print(f"(bench took {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    sys.exit(main())
