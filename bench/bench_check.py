"""Speed of `tiltlab check`: a generated procedure of 10,000 statements checked in
under 2 s; `tiltlab check` of the shipped 8-step file under 0.3 s wall, start-up included.

    python bench/bench_check.py [--statements 10000] [--runs 7]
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

ROOT = Path(__file__).resolve().parent.parent
PATTERN = [
    "move middle to {a} deg, inner to {b} deg",
    "measure: step middle by $step",  # followed by an axes line
    "wait 1 s",
    "set n = {i} * 2 arcsec + $step",
    'log "pose {{table.middle}} after {i}"',
    "move inner by $step",
    "expect table.inner > -360 deg",
    "settle 2 s",
    "sample 10 s as s{i}",
    "wait until clock.t > 0 s timeout 5 s",
]


UNIQUE = [  # every text different: no statement shares a parse tree with another
    "move middle to {a} deg, inner to {b} deg",
    "wait {i} ms",
    "set n{i} = {i} * 2 arcsec + $step",
    'log "pose {{table.middle}} after {i}"',
    "move inner by {i}.5 arcsec",
]


def generate(n: int, pattern=PATTERN) -> str:
    lines = ["tiltlab: 1", "procedure: bench", f"station: {ROOT / 'procedures/stations/paper.yaml'}",
             "params: {step: 2 arcsec, bound: 1 ug, dwell: 1 s, settle: 1 s}", "steps:", "  - start imu"]
    count = 1
    i = 0
    while count < n:
        text = pattern[i % len(pattern)].format(i=i, a=88 + (i % 40) * 0.1, b=(i % 7) * 0.01)
        if text.startswith("measure"):
            lines += [f"  - {text}", "    axes: [y]"]
        else:
            lines.append(f"  - {text}")
        count += 1
        i += 1
    return "\n".join(lines) + "\n"


def fresh_parse_and_check(text: str, name: str, station):
    """(procedure, check result, parse s, check s) of `tiltlab check`'s own check (engine/app/check.py),
    with the parse caches emptied and the garbage of
    earlier rounds collected first: no help from, and no cost of, an earlier round or text, as in a
    fresh process."""
    import gc

    from tiltlab.engine.lang import parser as dsl
    from tiltlab.engine.lang import statement_parser

    try:  # the command's own path: the station's motion model (the simulator's, on a simulated table)
        from tiltlab.engine.app.check import check
    except ImportError:  # a revision before the layer subpackages (66b4388 and earlier)
        from tiltlab.engine.check_run import check

    statement_parser._trees.clear()
    statement_parser._quantities.clear()
    gc.collect()
    t0 = time.perf_counter()
    proc = dsl.parse_procedure(text, name)
    t1 = time.perf_counter()
    result = check(proc, station)
    t2 = time.perf_counter()
    return proc, result, t1 - t0, t2 - t1


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--statements", type=int, default=10_000)
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()

    from tiltlab.engine.lang import parser as dsl
    from tiltlab.engine.model.station import load_station

    text = generate(args.statements)
    station = load_station(ROOT / "procedures/stations/paper.yaml")
    dsl.parse_procedure("tiltlab: 1\nprocedure: warm\nsteps: [home]\n", "warm.yaml")  # grammar loaded once
    times = []
    for _ in range(3):
        proc, result, parse, run = fresh_parse_and_check(text, "bench.yaml", station)
        times.append((parse, run))
    parse, run = min(times, key=lambda t: t[0] + t[1])
    print(f"generated procedure: {len(proc.steps)} statements, {result.statements_executed} executed, "
          f"{len(result.measurements)} measurements, {len(result.diagnostics)} diagnostics")
    print(f"  parse {parse:.3f} s + check {run:.3f} s = {parse + run:.3f} s   (target < 2 s)")

    uproc, uresult, uparse, urun = fresh_parse_and_check(generate(args.statements, UNIQUE), "unique.yaml", station)
    print(f"all-distinct statements ({len(uproc.steps)}, {len(uresult.diagnostics)} diagnostics): "
          f"parse {uparse:.3f} s + check {urun:.3f} s = {uparse + urun:.3f} s")

    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "bench.yaml"
        big.write_text(text)
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", "check", str(big)], capture_output=True)
            walls.append(time.perf_counter() - t0)
        print(f"  tiltlab check of it in a subprocess: median {statistics.median(walls):.3f} s wall")

    eight = ROOT / "procedures/paper-triaxial-8step.yaml"
    exe = Path(sys.executable).with_name("tiltlab")
    cmd = [str(exe), "check", str(eight)] if exe.exists() else [sys.executable, "-m", "tiltlab.engine.cli.entry", "check", str(eight)]
    walls = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, env=dict(os.environ))
        walls.append(time.perf_counter() - t0)
    print(f"`{' '.join(Path(c).name if i == 0 else c for i, c in enumerate(cmd))}`: exit {p.returncode}, "
          f"median {statistics.median(walls):.3f} s, min {min(walls):.3f} s wall over {args.runs} runs (target < 0.3 s)")
    floor = []
    # the floor in the command's own environment: engine/cli/entry.py puts OpenBLAS on one thread
    floor_env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    for _ in range(args.runs):  # what the imports alone cost on this machine right now
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import numpy, yaml, lark, click"], capture_output=True, env=floor_env)
        floor.append(time.perf_counter() - t0)
    print(f"  for scale: `python -c 'import numpy, yaml, lark, click'` median {statistics.median(floor):.3f} s, "
          f"min {min(floor):.3f} s; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
