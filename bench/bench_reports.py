"""Analysis of a run of 10^7 samples: target < 0.7 s and < 500 MiB peak memory (issue 13).

    python bench/bench_reports.py [--samples 10000000] [--dir bench/out/reports] [--runs 3] [--csv] [--report]

Makes (once, then reuses) a synthetic run folder of N samples at 200 Hz — 1000 measurements of
20-s windows on three axes for 10^7 — with samples.csv and its binary twin samples.bin
(docs/run-folder.md), then times, each in a fresh process so that peak RSS is the analysis's own:

- analysis from samples.bin (memory-mapped as a run's samples.rec is: docs/run-folder.md; the folder
  is made once in the older layout so that --csv can time the CSV fallback on the same data), and beside it, interleaved
  over --runs, the same with the windows computed one at a time by `window_stats_reference` (the
  straightforward numeric core the batched one replaced: each window copied, blocking and AR(1)
  each from their own sums, np.searchsorted over the whole file): median wall, CPU and peak RSS,
- with --csv: analysis from samples.csv alone (the fallback: parsing 10^7 rows dominates),
- with --report: write_all (result.json, report.md, report.html with figures; 40 series figures max).

Peak memory is the child's VmHWM (/proc/self/status; resource.getrusage's ru_maxrss elsewhere), which
counts the memory-mapped sample pages the analysis touched.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
mode, run_dir = sys.argv[1], sys.argv[2]
if mode == "report":
    from tiltlab.reports.render.write import write_all
    write_all(run_dir)
    n = None
else:
    from tiltlab.reports.analysis.run import analyse_run
    if mode == "reference":
        sys.path.insert(0, sys.argv[3])  # tests/, for the reference the analysis is held equal to
        from stats_reference import window_stats_reference
        from tiltlab.reports.analysis import measurements as A
        A.window_stats_many = lambda s, spans, rate: [window_stats_reference(s, a, b, rate) for a, b in spans]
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
print(json.dumps({"seconds": dt, "cpu_s": time.process_time(), "peak_rss_mib": peak_mib(),
                  "samples": n, "source": None if n is None else src}))
"""


def make(run_dir: Path, n_samples: int) -> None:
    from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run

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
    tests = Path(__file__).resolve().parent.parent / "tests"
    p = subprocess.run([sys.executable, "-c", CHILD, mode, str(run_dir), str(tests)], capture_output=True, text=True,
                       env=env)
    if p.returncode != 0:
        raise SystemExit(p.stderr)
    return json.loads(p.stdout.strip().splitlines()[-1])


def staircase(seeds: int, out: Path) -> None:
    """The shipped staircase (B's, 60-600 s dwells) on the report tests' stations."""
    from tiltlab.engine.app import session
    from tiltlab.reports.analysis.run import analyse_run

    root = Path(__file__).resolve().parent.parent
    for r_ug in (1, 10):
        station = root / "tests" / "data" / "stations" / f"paper-res{r_ug}ug.yaml"
        ok = 0
        for seed in range(seeds):
            d = out / f"staircase-{r_ug}ug-{seed}"
            d.mkdir(parents=True, exist_ok=True)
            t = time.perf_counter()
            res = session.start(str(root / "procedures" / "resolution-staircase.yaml"), station_opt=str(station),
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
    ap.add_argument("--runs", type=int, default=3, help="runs of each analysis (medians)")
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
    print(f"load average {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
    res: dict[str, list[dict]] = {"analyse": [], "reference": []}
    for _ in range(args.runs):  # interleaved: both see the same load
        for mode in res:
            res[mode].append(child(mode, run_dir, env))
    med = {m: {k: statistics.median(r[k] for r in rs) for k in ("seconds", "cpu_s", "peak_rss_mib")}
           for m, rs in res.items()}
    r = res["analyse"][0]
    new, old = med["analyse"], med["reference"]
    print(f"analysis from {r['source']}: {r['samples']} samples in {new['seconds']:.2f} s (CPU {new['cpu_s']:.2f} s), "
          f"peak RSS {new['peak_rss_mib']:.0f} MiB  (target < 0.7 s, < 500 MiB: "
          f"{'met' if new['seconds'] < 0.7 and new['peak_rss_mib'] < 500 else 'NOT met'})")
    print(f"  windows one at a time (window_stats_reference, the former core): {old['seconds']:.2f} s "
          f"(CPU {old['cpu_s']:.2f} s), peak RSS {old['peak_rss_mib']:.0f} MiB; medians of {args.runs}, "
          f"load average after {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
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
