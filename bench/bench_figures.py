"""The 8-step's figures and its `tiltlab run` under one or more Python environments, in turns: what a
matplotlib release costs tiltlab (README, "Dependencies").

    python bench/bench_figures.py [--python OTHER_PYTHON ...] [--runs 7] [--draws 5]

Each interpreter (this one first, then every --python: another virtual environment with tiltlab
installed, e.g. one with a different matplotlib) gets, in turns:

  draw  a fresh process that draws every figure of the 8-step's report (plots.plan_figures) on one
        process, --draws times after one warm-up draw, the imports frozen out of the collector's way
        as in the figure worker: the median time of each figure and of all of them, in ms;
  run   `tiltlab run` of the 8-step end to end (python -m tiltlab.engine.cli.entry): the wall time and
        the CPU (user + system, the figure worker's and its child's included).

It prints each interpreter's matplotlib version, medians of --runs, and the ratios to the first
interpreter. The run folder the figures are drawn from is made once, by this interpreter.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

# run as `python bench/…`: bench/ is on sys.path; the same 8-step file, environment and timer as its run row
from bench_commands import eight_step, wall_and_cpu, with_bytecode_caches

DRAW_CHILD = r"""
import gc, json, sys, time
import matplotlib
from tiltlab.reports.render.write import build
from tiltlab.reports.render import canvas, plots
run_dir, draws = sys.argv[1], int(sys.argv[2])
result, run, samples, an, station = build(run_dir)
jobs = [j for j in plots.plan_figures(result, run, samples, an, station).jobs if j.cost > 0]
for j in jobs:  # the warm-up: fonts loaded, caches filled, as after a worker's first figure
    canvas.draw(j)
gc.freeze()
times = {j.name: [] for j in jobs}
for _ in range(draws):
    for j in jobs:
        t = time.perf_counter()
        value, _, note = canvas.draw(j)
        times[j.name].append(time.perf_counter() - t)
        if note:
            raise SystemExit(note)
print(json.dumps({"matplotlib": matplotlib.__version__, "times": times}))
"""


def draw(py: str, run_dir: Path, draws: int) -> dict:
    p = subprocess.run([py, "-c", DRAW_CHILD, str(run_dir), str(draws)], capture_output=True, text=True,
                       env=with_bytecode_caches())
    if p.returncode != 0:
        raise SystemExit(f"{py}: the drawing child failed:\n{p.stderr}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def run(py: str, proc: Path, out: Path) -> tuple[float, float]:
    timed = wall_and_cpu([py, "-m", "tiltlab.engine.cli.entry", "run", str(proc), "--out", str(out)],
                         env=with_bytecode_caches())
    shutil.rmtree(out)
    return timed


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--python", action="append", default=[], metavar="PY",
                    help="another interpreter (virtual environment) with tiltlab installed; repeatable")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--draws", type=int, default=5)
    a = ap.parse_args(argv)
    pys = [sys.executable] + a.python
    print(f"figures bench, {os.cpu_count()} cores, load average {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
    with tempfile.TemporaryDirectory(prefix="tiltlab-bench-figures-") as t:
        tmp = Path(t)
        proc = eight_step(tmp)
        subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", "run", str(proc), "--out", str(tmp / "made")],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       env=dict(with_bytecode_caches(), TILTLAB_REPORT_PLOTS="0"))
        (run_dir,) = [d for d in (tmp / "made").iterdir() if d.is_dir()]  # beside it: the history
        for py in pys:  # bytecode caches written, fonts found: the first run of each is not counted
            run(py, proc, tmp / "warm")
        drawn: dict[str, list[dict]] = {py: [] for py in pys}
        runs: dict[str, list[tuple[float, float]]] = {py: [] for py in pys}
        for _ in range(a.runs):
            for py in pys:
                drawn[py].append(draw(py, run_dir, a.draws))
                runs[py].append(run(py, proc, tmp / "out"))
    first = None
    for py in pys:
        names = list(drawn[py][0]["times"])
        # per figure: the median over every draw of every process; all of them: the median of the sums
        each = {n: statistics.median(x for d in drawn[py] for x in d["times"][n]) for n in names}
        total = statistics.median(sum(d["times"][n][i] for n in names)
                                  for d in drawn[py] for i in range(a.draws))
        wall = statistics.median(w for w, _ in runs[py])
        cpu = statistics.median(c for _, c in runs[py])
        mine = (total, wall, cpu)
        first = first or mine
        ratio = "" if mine is first else (f"   ratios to the first: draw {total / first[0]:.2f}, "
                                          f"run wall {wall / first[1]:.2f}, run CPU {cpu / first[2]:.2f}")
        print(f"{py}: matplotlib {drawn[py][0]['matplotlib']}{ratio}")
        print("  draw  " + ", ".join(f"{n} {v * 1e3:.1f}" for n, v in each.items())
              + f"; all {total * 1e3:.1f} ms (median of {a.runs} processes x {a.draws} draws)")
        print(f"  run   `tiltlab run` 8-step: wall {wall:.3f} s (runs {', '.join(f'{w:.2f}' for w, _ in runs[py])}), "
              f"CPU {cpu:.3f} s (median of {a.runs})")
    print(f"load average after: {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")


if __name__ == "__main__":
    main()
