"""Whole tiltlab commands timed, each figure printed beside its target.

The rows: the scan loop, `tiltlab run`, peak memory, the run folder's size, `tiltlab export`, `tiltlab
check` (against the import floor, and on 10,000 statements), the analysis of 10^7 samples, real-time
jitter and `tiltlab report` of 200 measurements (docs/performance.md says what the speed and memory
decisions rest on).

    python bench/bench_commands.py [--runs 3] [--rss-dwell 10800] [--analysis-samples 10000000]
                                   [--scan-against REF] [--run-against REF] [--check-against REF]
                                   [--skip NAME ...]

Prints the load average before and after (the figures move with it: say it when you quote them),
then, median of --runs unless said otherwise:

  scan       virtual-time 8-step (procedures/paper-triaxial-8step.yaml, 60 s dwells), scan loop
             only (no reports): station time / wall time.              target >= 1500 x
             Beside it, in the same bench run: the same code with every scan run (the quiet-scan skip
             off: Executor.coalesce), the share of the wall spent in the sample writer, and with
             --scan-against REF the code of git revision REF (a temporary worktree), each in a fresh
             process (a warm-up run, then --runs runs).
  run        `tiltlab run` of the same file end to end in a fresh process (start-up, check, run,
             reports): station time / wall time, and the wall time, with bytecode caches (as
             installed; also without them when the shell sets PYTHONDONTWRITEBYTECODE). target >= 500 x
             With --run-against REF, this code and git revision REF in fresh processes taking turns
             (at least 5 each): wall, and CPU (user + system, the figure worker's included).
  rss        peak RSS (VmHWM) of a fresh process running the 8-step with every dwell set to
             --rss-dwell seconds (default 3 h, the table's case; takes minutes) and, beside it, with
             60 s dwells: flat in the window length is the target.      target <= 150 MB
  folder     size of the run folder of procedures/resolution-staircase.yaml (one run), per file,
             beside what the same samples took before samples.rec (samples.csv + samples.bin).
                                                                          target <= 125 MB
  export     `tiltlab export` of that folder to CSV (fresh process, -o FILE): wall time and MB/s of
             CSV; and the sample writer's cost in the scan loop for the same samples in 1 s blocks,
             the old CSV + twin writer beside samples.rec's (in process, min of --runs).
  check      `tiltlab check` of the 8-step, wall, divided by the wall of
             `python -c "import numpy, yaml, lark, click"` (runs interleaved, medians), with the
             bytecode caches written (and, when PYTHONDONTWRITEBYTECODE is set, also without them).
                                                                          target <= 1.15
  checksize  `tiltlab check` of generated procedures of 10,000, 40,000 and 100,000 statements
             (bench_check.py's generator, the simulated station) and of the 8-step, whole processes
             taking turns (bench_check_size.py): 40k within 4.8 x the 10k, 100k within 12 x, 10k
             within 1.5 x the 8-step + 1 s.
             With --check-against REF, parse + check of 10,000 in fresh processes of this code and of
             git revision REF taking turns (the machine's speed drifts; both see the drift alike).
  analysis   analysis of 10^7 samples (bench_reports.py's synthetic run folder, made once under
             bench/out/reports, and its twin in a run's own layout, samples.rec, which is what is
             timed), wall and peak RSS of a fresh process.              target < 0.7 s, < 500 MiB
  jitter     real-time 10 ms scan on the Modbus emulator (bench_realtime.py, 10 s per case, one run):
             p99 wake-up lateness under SCHED_FIFO 10, alone and with 4 CPU hogs, beside the default
             policy's.                                               target <= 1 ms, also with 4 hogs
  report100  `tiltlab report` of the 8-step with `repeat: 100` on both measures (200 measurements,
             ~25,000 s of station time; run once, reports=False, kept under bench/out/report100),
             with figures; beside it the same with the figures on one process
             (TILTLAB_REPORT_PARALLEL=0) and --no-plots.                  target <= 4 s with plots
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EIGHT = REPO / "procedures" / "paper-triaxial-8step.yaml"
STAIRCASE = REPO / "procedures" / "resolution-staircase.yaml"
STATION = REPO / "procedures" / "stations" / "paper.yaml"
PY = sys.executable
TILTLAB = [PY, "-m", "tiltlab.engine.cli.main"]


def script(tree: Path) -> list[str]:
    """What the `tiltlab` script of the tree `tree` runs: engine/cli/entry.py where there is one, else
    the CLI itself (older revisions)."""
    for entry, module in (("engine/cli/entry.py", "tiltlab.engine.cli.entry"), ("engine/entry.py", "tiltlab.engine.entry")):
        if (tree / entry).exists():
            return [PY, "-m", module]
    return TILTLAB


SCRIPT = script(REPO)  # the rows that time this tree only

RUN_CHILD = r"""
import json, sys
from tiltlab.engine.app import session
r = session.start(sys.argv[1], out=sys.argv[2], reports=False)
hwm = 0
for line in open("/proc/self/status"):
    if line.startswith("VmHWM:"):
        hwm = int(line.split()[1]) * 1024
print(json.dumps({"status": r.status, "station_s": r.station_time_s, "wall_s": r.wall_s,
                  "samples": r.samples, "hwm": hwm}))
"""


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def eight_step(tmp: Path, dwell_s: float | None = None) -> Path:
    """The shipped 8-step, its station by absolute path, its dwell changed where asked."""
    text = EIGHT.read_text(encoding="utf-8").replace("station: stations/paper.yaml", f"station: {STATION}")
    if dwell_s is not None:
        assert "dwell: 60 s" in text
        text = text.replace("dwell: 60 s", f"dwell: {dwell_s:g} s")
    path = tmp / f"8step-{dwell_s or 60:g}s.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def child_run(proc: Path, out: Path) -> dict:
    import json

    p = subprocess.run([PY, "-c", RUN_CHILD, str(proc), str(out)], capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def wall(cmd: list[str], **kw) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **kw)
    return time.perf_counter() - t0


def wall_and_cpu(cmd: list[str], **kw) -> tuple[float, float]:
    """wall(cmd) and its CPU: user + system of the command and of every process it forks (the figure
    worker and its child), all reaped by the time it returns."""
    import resource

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w = wall(cmd, **kw)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return w, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


SCAN_CHILD = r"""
import json, shutil, sys, time
from tiltlab.engine.record import run_folder as runfolder
from tiltlab.engine.core.run import executor as runtime
from tiltlab.engine.app import session

proc, out, runs, coalesce = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4] == "1"
if not coalesce:
    runtime.Executor.coalesce = False  # (code without the skip has no such switch: it runs every scan)
inside = [0.0]

def timed(f):
    def g(*a, **k):
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            inside[0] += time.perf_counter() - t0
    return g

# the sample writer's time inside the scan loop: its flush (add only keeps references; timing each
# of its calls would cost the scan-by-scan loop more than it measures)
runfolder.SampleWriter.flush = timed(runfolder.SampleWriter.flush)
rows = []
for i in range(runs + 1):  # the first run warms up (lazy imports, numpy's first calls)
    inside[0] = 0.0
    r = session.start(proc, out=f"{out}/{i}", reports=False)
    assert r.status == "completed", r.reason
    shutil.rmtree(f"{out}/{i}")
    if i:
        rows.append({"ratio": r.station_time_s / r.wall_s, "wall": r.wall_s, "writer": inside[0],
                     "station_s": r.station_time_s, "scans": r.scans})
print(json.dumps(rows))
"""


def scan_child(proc: Path, out: Path, runs: int, coalesce: bool, pythonpath: str | None = None) -> list[dict]:
    import json

    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    p = subprocess.run([PY, "-c", SCAN_CHILD, str(proc), str(out), str(runs), "1" if coalesce else "0"],
                       capture_output=True, text=True, env=env)
    if p.returncode:
        raise RuntimeError(p.stderr)
    return json.loads(p.stdout.strip().splitlines()[-1])


@contextlib.contextmanager
def old_code(tmp: Path, ref: str):
    """git revision `ref` of this repository in a temporary worktree, removed afterwards: yields
    (the PYTHONPATH under which `tiltlab` is that revision, the worktree, its short hash)."""
    wt = tmp / "old-worktree"
    try:
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "-q", "--detach", str(wt), ref], check=True)
        shutil.rmtree(tmp / "old-path", ignore_errors=True)  # an earlier --*-against's links, if any
        pkg = tmp / "old-path" / "tiltlab"
        pkg.mkdir(parents=True)
        for sub in ("engine", "drivers", "reports", "testing"):  # pyproject's package-dir, as the install maps it
            (pkg / sub).symlink_to(wt / sub)
        rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", ref], capture_output=True,
                             text=True).stdout.strip()
        yield str(pkg.parent), wt, rev
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(wt)], capture_output=True)


def with_bytecode_caches() -> dict:
    """This environment without PYTHONDONTWRITEBYTECODE: tiltlab's modules cached, as installed (see bench_check)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def bench_scan(tmp: Path, runs: int, against: str | None = None) -> float:
    proc = eight_step(tmp)

    def line(rows):
        med = statistics.median(x["ratio"] for x in rows)
        share = statistics.median(x["writer"] / x["wall"] for x in rows)
        each = ", ".join(f"{x['ratio']:.0f}" for x in rows)
        return med, (f"median {med:.0f} x (runs {each}; "
                     f"wall {statistics.median(x['wall'] for x in rows) * 1e3:.0f} ms, sample writer {share:.0%} of it)")

    new, new_line = line(scan_child(proc, tmp / "scan-new", runs, True))
    every, every_line = line(scan_child(proc, tmp / "scan-every", runs, False))
    rows = scan_child(proc, tmp / "scan-new", 1, True)
    print(f"scan      virtual-time 8-step, 60 s dwells, scan loop only: {new_line}; "
          f"{rows[0]['station_s']:.0f} s of station time, {rows[0]['scans']} scans   target >= 1500 x")
    print(f"            every scan run (no quiet-scan skip): {every_line}: the skip {new / every:.1f} x faster")
    if against:
        with old_code(tmp, against) as (path, _, rev):
            old, old_line = line(scan_child(proc, tmp / "scan-old", runs, True, path))
        print(f"            {against} ({rev}): {old_line}: this code {new / old:.1f} x faster")
    return rows[0]["station_s"]


def bench_run(tmp: Path, runs: int, station_s: float) -> None:
    """With Python's bytecode caches, as an installed tiltlab runs (see bench_check); without them too
    when the shell sets PYTHONDONTWRITEBYTECODE (tiltlab's modules then compile on every run)."""
    cached = with_bytecode_caches()
    wall(SCRIPT + ["run", str(eight_step(tmp)), "--out", str(tmp / "run-warm")], env=cached)  # writes the caches
    shutil.rmtree(tmp / "run-warm")
    variants = [("", cached)]
    if "PYTHONDONTWRITEBYTECODE" in os.environ:
        variants.append((" without bytecode caches (PYTHONDONTWRITEBYTECODE)", dict(os.environ)))
    for what, env in variants:
        walls = []
        for i in range(runs):
            walls.append(wall(SCRIPT + ["run", str(eight_step(tmp)), "--out", str(tmp / f"run{i}")], env=env))
            shutil.rmtree(tmp / f"run{i}")
        w = statistics.median(walls)
        print(f"run       `tiltlab run` 8-step end to end{what}: median {station_s / w:.0f} x real time "
              f"({w:.2f} s wall; runs {', '.join(f'{x:.2f}' for x in walls)})   target >= 500 x")


def run_against(tmp: Path, ref: str, runs: int, station_s: float) -> None:
    """`tiltlab run` of the 8-step by this code and by git revision `ref`, fresh processes taking turns
    (both see the machine's drift alike), with bytecode caches: wall and CPU (user + system of the
    command and every process it forks: the figure worker and its child)."""
    cached = with_bytecode_caches()
    proc = eight_step(tmp)

    def one(env, cmd) -> tuple[float, float]:
        out = tmp / "run-against"
        timed = wall_and_cpu(cmd + ["run", str(proc), "--out", str(out)], env=env)
        shutil.rmtree(out)
        return timed

    with old_code(tmp, ref) as (path, tree, rev):
        variants = {"this": (cached, SCRIPT), ref: (dict(cached, PYTHONPATH=path), script(tree))}
        for env, cmd in variants.values():  # bytecode caches written, as installed
            one(env, cmd)
        rows: dict[str, list[tuple[float, float]]] = {k: [] for k in variants}
        for _ in range(max(runs, 5)):
            for name, (env, cmd) in variants.items():
                rows[name].append(one(env, cmd))

    def said(name):
        walls, cpus = [w for w, _ in rows[name]], [c for _, c in rows[name]]
        w = statistics.median(walls)
        return (f"median {w:.2f} s ({station_s / w:.0f} x), min {min(walls):.2f} s, CPU {statistics.median(cpus):.2f} s", w)

    (new, w_new), (old, w_old) = said("this"), said(ref)
    print(f"            against {ref} ({rev}), in turns: this code {new}; {ref} {old} "
          f"(this code {w_new / w_old:.2f} x the time)")


def bench_rss(tmp: Path, dwell_s: float) -> None:
    rows = []
    for d in (60.0, dwell_s):
        r = child_run(eight_step(tmp, d), tmp / f"rss{d:g}")
        assert r["status"] == "completed", r
        shutil.rmtree(tmp / f"rss{d:g}")
        rows.append(f"{d:g} s dwells {r['hwm'] / 1e6:.0f} MB ({r['samples']} samples, "
                    f"{r['station_s'] / r['wall_s']:.0f} x)")
    print(f"rss       peak RSS, 8-step, scan loop: {';  '.join(rows)}   target <= 150 MB, flat in the dwell")


def bench_folder(tmp: Path) -> Path:
    out = tmp / "staircase"
    t = wall(SCRIPT + ["run", str(STAIRCASE), "--out", str(out)], cwd=REPO)
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    files = sorted(((f.stat().st_size, f.relative_to(run_dir)) for f in run_dir.rglob("*") if f.is_file()), reverse=True)
    total = sum(s for s, _ in files)
    big = ", ".join(f"{name} {s / 1e6:.0f} MB" for s, name in files[:3])
    old = ""
    rec = run_dir / "samples.rec"
    if rec.exists():  # the same samples as the folder held them before: samples.csv and its 48-B-a-row twin
        csv = tmp / "staircase.csv"
        subprocess.run(SCRIPT + ["export", str(run_dir), "-o", str(csv)], check=True)
        twin = rec.stat().st_size - 128
        old = (f"; before samples.rec: {(total - rec.stat().st_size + csv.stat().st_size + twin) / 1e6:.0f} MB "
               f"(samples.csv {csv.stat().st_size / 1e6:.0f} MB + samples.bin {twin / 1e6:.0f} MB)")
    print(f"folder    run folder of the shipped staircase: {total / 1e6:.0f} MB ({big}; run {t:.1f} s wall){old}"
          f"   target <= 125 MB")
    return run_dir


def bench_export(tmp: Path, run_dir: Path, runs: int) -> None:
    import numpy as np

    from tiltlab.engine.record import run_folder as rf

    out = tmp / "export.csv"
    walls = [wall(SCRIPT + ["export", str(run_dir), "-o", str(out)]) for _ in range(runs)]
    w = statistics.median(walls)
    mb = out.stat().st_size / 1e6
    n = rf.sample_count(run_dir / "samples.rec")
    # The scan loop's writer for the same samples, 200 a block (a second at 200 Hz): old and new
    s = rf.read_samples(run_dir)
    accel = np.column_stack([s["ax"], s["ay"], s["az"]])
    cost = {}
    for name, make in (("csv+bin", lambda d: rf.CsvSampleWriter(d / "samples.csv")),
                       ("rec", lambda d: rf.SampleWriter(d / "samples.rec"))):
        best = float("inf")
        for i in range(runs):
            d = tmp / f"writer-{name}-{i}"
            d.mkdir()
            wr = make(d)
            t0 = time.perf_counter()
            for k in range(0, n, 200):
                wr.add(s["seq"][k:k + 200], s["t"][k:k + 200], accel[k:k + 200], s["temp"][k:k + 200])
                wr.flush()
            wr.close()
            best = min(best, time.perf_counter() - t0)
            shutil.rmtree(d)
        cost[name] = best
    print(f"export    `tiltlab export` of the staircase ({n} samples) to CSV: median {w:.2f} s wall, "
          f"{mb / w:.0f} MB/s ({mb:.0f} MB; runs {', '.join(f'{x:.2f}' for x in walls)});  "
          f"scan-loop writer for them: old csv+bin {cost['csv+bin']:.2f} s, samples.rec {cost['rec']:.3f} s "
          f"({cost['csv+bin'] / cost['rec']:.0f} x less)")


def bench_check(runs: int) -> None:
    """With Python's bytecode caches, as an installed tiltlab runs (pip writes them; an editable install
    writes them on its first run): with PYTHONDONTWRITEBYTECODE set in the shell, tiltlab's own modules
    would be compiled from source on every run while numpy, yaml, lark and click (installed with their
    caches) are not, which is not the import floor the ratio compares with. That figure is printed too."""
    floor = [PY, "-c", "import numpy, yaml, lark, click"]
    check = SCRIPT + ["check", str(EIGHT)]
    cached = with_bytecode_caches()
    wall(check, cwd=REPO, env=cached)  # writes the bytecode caches and the parser's cache
    variants = [("", cached)]
    if "PYTHONDONTWRITEBYTECODE" in os.environ:
        variants.append((" without bytecode caches (PYTHONDONTWRITEBYTECODE)", dict(os.environ)))
    for what, env in variants:
        fl, ch = [], []
        # the floor in the command's own environment: engine/cli/entry.py puts OpenBLAS on one thread
        floor_env = dict(env, OPENBLAS_NUM_THREADS=env.get("OPENBLAS_NUM_THREADS", "1"))
        for _ in range(max(runs, 5)):  # interleaved: both sides see the same load
            fl.append(wall(floor, env=floor_env))
            ch.append(wall(check, cwd=REPO, env=env))
        f, c = statistics.median(fl), statistics.median(ch)
        print(f"check     `tiltlab check` 8-step wall / import floor{what}: {c / f:.2f} ({c * 1e3:.0f} ms / "
              f"{f * 1e3:.0f} ms)   target <= 1.15")


def bench_checksize(runs: int) -> None:
    """`tiltlab check` of 10,000, 40,000 and 100,000 generated statements and of the 8-step, whole
    processes taking turns (bench_check_size.py)."""
    sys.path.insert(0, str(REPO / "bench"))
    import bench_check_size as bcs

    sizes = [10_000, 40_000, 100_000]
    with tempfile.TemporaryDirectory() as tmp:
        bcs.report(bcs.measure(sizes, max(runs, 3), Path(tmp)), sizes)


CHECK10K_CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])  # bench/, for the generator: the same text for either code
import bench_check as bc
from tiltlab.engine.model.station import load_station

station = load_station(sys.argv[2])
text = bc.generate(10_000)
bc.fresh_parse_and_check(text, "bench.yaml", station)  # warm-up: the parser's tables, lazy imports
rows = []
for _ in range(int(sys.argv[3])):
    _, _, tp, tc = bc.fresh_parse_and_check(text, "bench.yaml", station)
    rows.append(tp + tc)
print(json.dumps(rows))
"""


def check10k_against(tmp: Path, ref: str, runs: int) -> None:
    """This code and revision `ref`, each in fresh processes taking turns (the machine's speed drifts
    from minute to minute: the two see the same drift), the minimum and median of all their runs."""
    import json

    rows: dict[str, list[float]] = {"this": [], ref: []}
    with old_code(tmp, ref) as (path, _, rev):
        for _ in range(max(runs, 3)):
            for name, pp in (("this", None), (ref, path)):
                env = dict(os.environ)
                if pp:
                    env["PYTHONPATH"] = pp
                p = subprocess.run([PY, "-c", CHECK10K_CHILD, str(REPO / "bench"), str(STATION), "3"],
                                   capture_output=True, text=True, env=env)
                if p.returncode:
                    raise RuntimeError(p.stderr)
                rows[name] += json.loads(p.stdout.strip().splitlines()[-1])
    new, old = rows["this"], rows[ref]
    print(f"            against {ref} ({rev}), in turns: this code min {min(new):.2f} s, median "
          f"{statistics.median(new):.2f} s; {ref} min {min(old):.2f} s, median {statistics.median(old):.2f} s "
          f"(this code {statistics.median(new) / statistics.median(old):.2f} x the time)")


def rec_twin(run_dir: Path) -> Path:
    """The same run in today's layout: samples.rec (what a run writes) instead of bench_reports'
    older samples.csv + samples.bin, made once beside it."""
    import numpy as np

    from tiltlab.reports.analysis.samples import COLUMNS, RECORD, write_rec

    twin = run_dir.with_name(run_dir.name + "-rec")
    if (twin / "samples.rec").exists():
        return twin
    twin.mkdir(parents=True, exist_ok=True)
    for name in ("journal.jsonl", "procedure.yaml", "station.yaml"):
        shutil.copyfile(run_dir / name, twin / name)
    m = np.fromfile(run_dir / "samples.bin", dtype=RECORD).reshape(-1, len(COLUMNS))
    write_rec(twin, m[:, 0].astype(np.int64), m[:, 1], m[:, 2:5], m[:, 5])
    return twin


def bench_analysis(runs: int, n: int) -> None:
    sys.path.insert(0, str(REPO / "bench"))
    import bench_reports as br

    run_dir = REPO / "bench" / "out" / "reports" / f"run-{n}"
    if not (run_dir / "result.json").exists() and not (run_dir / "samples.bin").exists():
        run_dir.mkdir(parents=True, exist_ok=True)
        br.make(run_dir, n)
    twin = rec_twin(run_dir)
    env = dict(os.environ)
    res = [br.child("bin", twin, env) for _ in range(runs)]
    secs = statistics.median(r["seconds"] for r in res)
    peak = max(r["peak_rss_mib"] for r in res)
    each = ", ".join(f"{r['seconds']:.2f}" for r in res)
    print(f"analysis  analysis of {n:.0e} samples ({res[0]['source']}): median {secs:.2f} s "
          f"(runs {each}), peak {peak:.0f} MiB   target < 0.7 s, < 500 MiB")


def bench_jitter(seconds: float = 10.0) -> None:
    sys.path.insert(0, str(REPO / "bench"))
    import bench_realtime as brt

    p99 = {name: st["wake_late_ms"]["p99"] for name, st in brt.cases(seconds, 10, 4)}
    print(f"jitter    real-time 10 ms scan on the Modbus emulator, p99 wake-up lateness: SCHED_FIFO "
          f"{p99['fifo']:.2f} ms, with 4 hogs {p99['fifo+4 hogs']:.2f} ms (default policy {p99['default']:.2f} ms, "
          f"with 4 hogs {p99['default+4 hogs']:.2f} ms)   target <= 1 ms, also with 4 hogs")


def hundred_repeats() -> Path:
    """The 8-step with `repeat: 100` on both measures, run once (no reports) and kept: its run folder."""
    text = eight_step(Path(tempfile.gettempdir())).read_text(encoding="utf-8")
    for axes in ("axes: [x, y]", "axes: [z]"):
        assert text.count(axes) == 1
        text = text.replace(axes, f"{axes}\n    repeat: 100", 1)
    base = REPO / "bench" / "out" / "report100"
    done = base / "run-folder.txt"
    if done.exists() and Path(done.read_text().strip()).is_dir():
        return Path(done.read_text().strip())
    shutil.rmtree(base, ignore_errors=True)
    base.mkdir(parents=True)
    proc = base / "8step-repeat100.yaml"
    proc.write_text(text, encoding="utf-8")
    r = child_run(proc, base / "runs")
    assert r["status"] == "completed", r
    (run_dir,) = [p for p in (base / "runs").iterdir() if p.is_dir()]
    done.write_text(str(run_dir))
    return run_dir


def bench_report100(runs: int) -> None:
    run_dir = hundred_repeats()
    cmd = SCRIPT + ["report", str(run_dir)]
    serial = dict(os.environ, TILTLAB_REPORT_PARALLEL="0")
    walls: dict[str, list[float]] = {"plots": [], "one process": [], "no plots": []}
    for _ in range(runs):  # interleaved: each variant sees the same load
        walls["plots"].append(wall(cmd))
        walls["one process"].append(wall(cmd, env=serial))
        walls["no plots"].append(wall(cmd + ["--no-plots"]))
    med = {k: statistics.median(v) for k, v in walls.items()}
    print(f"report100 `tiltlab report` of a 100-repeat run (200 measurements): median {med['plots']:.2f} s with "
          f"plots (runs {', '.join(f'{x:.2f}' for x in walls['plots'])}); figures on one process "
          f"{med['one process']:.2f} s; --no-plots {med['no plots']:.2f} s   target <= 4 s with plots")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rss-dwell", type=float, default=3 * 3600.0, help="dwell of the peak-RSS run, s")
    ap.add_argument("--analysis-samples", type=int, default=10_000_000)
    ap.add_argument("--scan-against", metavar="REF", help="also time the scan loop of git revision REF (e.g. main)")
    ap.add_argument("--run-against", metavar="REF",
                    help="also time `tiltlab run` of the 8-step by git revision REF, in turns with this code")
    ap.add_argument("--check-against", metavar="REF",
                    help="also time the check of 10,000 statements of git revision REF, in turns with this code")
    ap.add_argument("--skip", nargs="*", default=[],
                    choices=["scan", "run", "rss", "folder", "export", "check", "checksize", "analysis", "jitter", "report100"])
    a = ap.parse_args()
    from importlib.metadata import version

    # the run row moves with matplotlib's release (README, "Dependencies"): said with the figures
    print(f"tiltlab commands bench, {os.cpu_count()} cores, load average {load()}, Python {sys.version.split()[0]}, "
          f"matplotlib {version('matplotlib')}")
    with tempfile.TemporaryDirectory(prefix="bench-commands-") as d:
        tmp = Path(d)
        station_s = None
        if "scan" not in a.skip or "run" not in a.skip:
            station_s = bench_scan(tmp, a.runs, a.scan_against)
        if "run" not in a.skip:
            bench_run(tmp, a.runs, station_s)
            if a.run_against:
                run_against(tmp, a.run_against, a.runs, station_s)
        if "rss" not in a.skip:
            bench_rss(tmp, a.rss_dwell)
        if "folder" not in a.skip or "export" not in a.skip:
            folder = bench_folder(tmp)
            if "export" not in a.skip:
                bench_export(tmp, folder, a.runs)
        if "check" not in a.skip:
            bench_check(a.runs)
        if "checksize" not in a.skip:
            bench_checksize(a.runs)
            if a.check_against:
                check10k_against(tmp, a.check_against, a.runs)
        if "analysis" not in a.skip:
            bench_analysis(a.runs, a.analysis_samples)
        if "jitter" not in a.skip:
            bench_jitter()
        if "report100" not in a.skip:
            bench_report100(a.runs)
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
