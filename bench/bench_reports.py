"""Analysis of a run of 10^7 samples: target < 2 s and < 1 GiB peak memory.

    python bench/bench_reports.py [--samples 10000000] [--dir bench/out/reports] [--csv] [--report]

Makes (once, then reuses) a synthetic run folder of N samples at 200 Hz — 1000 measurements of
20-s windows on three axes for 10^7 — with samples.csv and its binary twin samples.bin
(docs/run-folder.md), then times, each in a fresh process so that peak RSS is the analysis's own:

- analysis from samples.bin (memory-mapped as a run's samples.rec is: docs/run-folder.md; the folder
  is made once in the older layout so that --csv can time the CSV fallback on the same data),
- with --csv: analysis from samples.csv alone (the fallback: parsing 10^7 rows dominates),
- with --report: write_all (result.json, report.md, report.html with figures; 40 series figures max).

Peak memory is the child's VmHWM (/proc/self/status; resource.getrusage's ru_maxrss elsewhere), which
counts the memory-mapped sample pages the analysis touched.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
mode, run_dir = sys.argv[1], sys.argv[2]
if mode == "report":
    from tiltlab.reports import write_all
    write_all(run_dir)
    n = None
else:
    from tiltlab.reports import analyse_run
    run, samples, an, station = analyse_run(run_dir, cache=False)
    n = len(samples)
    src = samples.source
dt = time.perf_counter() - t0
def peak_mib():
    # VmHWM is this process's own high-water mark; ru_maxrss would carry the forking parent's over exec.
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"seconds": dt, "peak_rss_mib": peak_mib(),
                  "samples": n, "source": None if n is None else src}))
"""


def make(run_dir: Path, n_samples: int) -> None:
    from tiltlab.reports.synth import SynthMeasurement, SynthRun, make_run

    rate, dwell, settle, gap = 200.0, 20.0, 5.0, 5.0
    per = (gap + 2 * dwell + settle) * rate
    n_meas = max(1, int(round(n_samples / per)))
    ms = [SynthMeasurement(expected_g={"x": (4 + i % 12) * 1e-6, "y": -(4 + i % 7) * 1e-6, "z": 0.0},
                           axes=("x", "y", "z"), step=2 + i // 3, repeat=1 + i % 3) for i in range(n_meas)]
    t = time.perf_counter()
    make_run(run_dir, SynthRun(ms, rate=rate, dwell=dwell, settle=settle, gap=gap, noise_density=0.5e-6,
                               write_bin=True))
    print(f"made {run_dir} ({n_meas} measurements) in {time.perf_counter() - t:.1f} s")


def child(mode: str, run_dir: Path, env: dict) -> dict:
    p = subprocess.run([sys.executable, "-c", CHILD, mode, str(run_dir)], capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise SystemExit(p.stderr)
    return json.loads(p.stdout.strip().splitlines()[-1])


def staircase(seeds: int, out: Path) -> None:
    """The shipped staircase (B's, 60-600 s dwells) on the report tests' stations."""
    from tiltlab.engine.cmd_run import start_run
    from tiltlab.reports import analyse_run

    root = Path(__file__).resolve().parent.parent
    for r_ug in (1, 10):
        station = root / "tests" / "data" / "stations" / f"paper-res{r_ug}ug.yaml"
        ok = 0
        for seed in range(seeds):
            d = out / f"staircase-{r_ug}ug-{seed}"
            d.mkdir(parents=True, exist_ok=True)
            t = time.perf_counter()
            res = start_run(str(root / "procedures" / "resolution-staircase.yaml"), station_opt=str(station),
                            out=str(d), seed=seed, reports=False)
            _, _, an, _ = analyse_run(res.run_dir, cache=False)
            b = an.resolution["y"]
            ok += bool(b.brackets_true)
            print(f"r = {r_ug} µg, seed {seed}: bracket ({b.lower_g}, {b.upper_g}] g, contains r: {b.brackets_true} "
                  f"({time.perf_counter() - t:.1f} s)")
        print(f"r = {r_ug} µg: {ok}/{seeds} brackets contain r")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000_000)
    ap.add_argument("--dir", type=Path, default=Path(__file__).parent / "out" / "reports")
    ap.add_argument("--csv", action="store_true", help="also time the CSV-only fallback")
    ap.add_argument("--report", action="store_true", help="also time write_all with figures")
    ap.add_argument("--staircase", type=int, default=0, metavar="SEEDS",
                    help="run procedures/resolution-staircase.yaml on the 1 µg and 10 µg test stations for SEEDS "
                         "seeds each and print the brackets (slow: ~12 s a run)")
    args = ap.parse_args()
    if args.staircase:
        staircase(args.staircase, args.dir)
        return
    run_dir = args.dir / f"run-{args.samples}"
    marker = run_dir / "samples.bin"
    if not marker.exists():
        make(run_dir, args.samples)
    env = dict(os.environ)
    r = child("analyse", run_dir, env)
    print(f"analysis from {r['source']}: {r['samples']} samples in {r['seconds']:.2f} s, "
          f"peak RSS {r['peak_rss_mib']:.0f} MiB  (target < 2 s, < 1024 MiB: "
          f"{'met' if r['seconds'] < 2 and r['peak_rss_mib'] < 1024 else 'NOT met'})")
    if args.csv:
        hidden = run_dir / "samples.bin.hidden"
        os.replace(marker, hidden)
        try:
            r = child("analyse", run_dir, env)
        finally:
            os.replace(hidden, marker)
        print(f"analysis from {r['source']} alone: {r['samples']} samples in {r['seconds']:.2f} s, "
              f"peak RSS {r['peak_rss_mib']:.0f} MiB")
    if args.report:
        r = child("report", run_dir, env)
        print(f"write_all (json, md, html with figures): {r['seconds']:.2f} s, peak RSS {r['peak_rss_mib']:.0f} MiB")


if __name__ == "__main__":
    main()
