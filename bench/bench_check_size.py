"""How `tiltlab check` grows with the file: whole `tiltlab check` processes of generated procedures of
10,000, 40,000 and 100,000 statements (bench_check.py's generator, on the simulated paper station:
the simulator's motion model, as the command uses it) and of the shipped 8-step, taking turns.

    python bench/bench_check_size.py [--rounds 3] [--sizes 10000 40000 100000]

Every round runs each command once, in a fresh process of the `tiltlab` script's own path
(engine/cli/entry.py), in turn: the ratios are taken within a round (both sides see the same load),
and the medians over rounds are printed, of the wall and of the CPU (user + system), with the load
average before and after.
Targets: 40k within 4.8 x the 10k wall, 100k within 12 x; 10k within 1.5 x the 8-step's wall + 1 s.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
EIGHT = REPO / "procedures" / "paper-triaxial-8step.yaml"
SCRIPT = [sys.executable, "-m", "tiltlab.engine.cli.entry"]


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def check_wall(path: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of one `tiltlab check FILE` process, CPU = its user + system time (exit 0
    or 1: warnings and errors are findings). On a loaded machine the wall is the process's share of
    the cores; the CPU is what the check costs, whatever the load."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(SCRIPT + ["check", str(path)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    w = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):
        raise RuntimeError(f"tiltlab check {path}: exit {p.returncode}")
    return w, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def measure(sizes: list[int], rounds: int, tmp: Path) -> dict:
    sys.path.insert(0, str(BENCH))
    import bench_check as bc

    files = {"8-step": EIGHT}
    for n in sizes:
        files[n] = tmp / f"check-{n}.yaml"
        files[n].write_text(bc.generate(n), encoding="utf-8")
    for path in files.values():
        check_wall(path)  # warm-up: bytecode and parser caches, as an installed tiltlab has them
    walls: dict = {k: [] for k in files}
    for _ in range(rounds):
        for k, path in files.items():
            walls[k].append(check_wall(path))
    return walls


def report(walls: dict, sizes: list[int]) -> None:
    """The medians over rounds, and the ratios taken within each round, of the wall and of the CPU."""
    base = sizes[0]
    for i, what in ((0, "wall"), (1, "CPU")):
        runs = {k: [r[i] for r in v] for k, v in walls.items()}
        med = {k: statistics.median(v) for k, v in runs.items()}
        print(f"checksize `tiltlab check` 8-step: median {med['8-step']:.2f} s {what}")
        for n in sizes:
            line = f"checksize `tiltlab check` of {n:,} statements: median {med[n]:.2f} s {what} (runs " \
                   + ", ".join(f"{w:.2f}" for w in runs[n]) + ")"
            if n != base:
                ratio = statistics.median(a / b for a, b in zip(runs[n], runs[base]))
                target = {40_000: "   target <= 4.8 x", 100_000: "   target <= 12 x"}.get(n, "")
                line += f"; {ratio:.1f} x the {base:,} in the same rounds ({n / base:g} x the statements){target}"
            print(line)
        if base == 10_000:
            ratio = statistics.median(a / (1.5 * b + 1.0) for a, b in zip(runs[base], runs["8-step"]))
            print(f"checksize {what} of 10,000 statements / (1.5 x the 8-step's + 1 s), same rounds: {ratio:.2f}"
                  "   target <= 1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 40_000, 100_000])
    a = ap.parse_args()
    print(f"load average before: {load()}")
    with tempfile.TemporaryDirectory() as tmp:
        walls = measure(a.sizes, a.rounds, Path(tmp))
    report(walls, a.sizes)
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
