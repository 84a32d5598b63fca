"""Peak memory of the whole `tiltlab run` (the command and every process it starts: the figure worker
and its child) of the 8-step with 1 min dwells and with longer ones, taking turns.

    python bench/bench_run_memory.py [--rounds 2] [--dwell 3600] [--interval 0.01]

Each run is a fresh process of the `tiltlab` script's own path (engine/cli/entry.py). While it runs,
the bench reads the command's and each descendant's memory from /proc every --interval seconds:
"largest process" is the largest VmHWM among them (the kernel's own high-water mark of one process,
read at each poll so that a child that ends is counted), "all processes" the largest sum of their
Pss seen at one reading (the figure worker is forked: summing RSS would count the pages it shares
with the command twice; Pss shares them out).
Target: with 1 h dwells at most 1.5 x that with 1 min dwells, and at most 150 MB.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
EIGHT = REPO / "procedures" / "paper-triaxial-8step.yaml"
STATION = REPO / "procedures" / "stations" / "paper.yaml"
SCRIPT = [sys.executable, "-m", "tiltlab.engine.cli.entry"]


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def eight_step(tmp: Path, dwell_s: float) -> Path:
    """The shipped 8-step, its station by absolute path, every dwell set to `dwell_s`."""
    text = EIGHT.read_text(encoding="utf-8").replace("station: stations/paper.yaml", f"station: {STATION}")
    assert "dwell: 60 s" in text
    path = tmp / f"8step-{dwell_s:g}s.yaml"
    path.write_text(text.replace("dwell: 60 s", f"dwell: {dwell_s:g} s"), encoding="utf-8")
    return path


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    return kids


def _tree(root: int) -> list[int]:
    kids, out, todo = _children(), [], [root]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += kids.get(p, [])
    return out


def _kb(pid: int, key: str, file: str = "status") -> int:
    try:
        for line in Path(f"/proc/{pid}/{file}").read_text().splitlines():
            if line.startswith(key):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def peak_of(cmd: list[str], interval: float) -> tuple[float, float, float]:
    """(wall s, peak MB of Pss summed over the process tree, peak MB of its largest process) of one run."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    total = largest = 0
    while p.poll() is None:
        pids = _tree(p.pid)
        total = max(total, sum(_kb(q, "Pss:", "smaps_rollup") for q in pids))
        largest = max([largest] + [_kb(q, "VmHWM:") for q in pids])
        time.sleep(interval)
    w = time.perf_counter() - t0
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}")
    return w, total / 1e3, largest / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--dwell", type=float, default=3600.0)
    ap.add_argument("--interval", type=float, default=0.01)
    a = ap.parse_args()
    print(f"load average before: {load()}")
    rows: dict[float, list] = {60.0: [], a.dwell: []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for _ in range(a.rounds):  # in turns: both see the same load
            for d in rows:
                out = tmp / f"out{d:g}"
                rows[d].append(peak_of(SCRIPT + ["run", str(eight_step(tmp, d)), "--out", str(out)], a.interval))
                shutil.rmtree(out)
    for d, rs in rows.items():
        print(f"runmemory `tiltlab run` 8-step, {d:g} s dwells: peak Pss over all its processes median "
              f"{statistics.median(r[1] for r in rs):.0f} MB, largest process peak {statistics.median(r[2] for r in rs):.0f} MB, "
              f"wall {statistics.median(r[0] for r in rs):.1f} s (runs "
              + ", ".join(f"{r[1]:.0f}" for r in rs) + " MB)")
    for i, what in ((1, "Pss over all processes"), (2, "largest process")):
        ratio = statistics.median(b[i] / s[i] for s, b in zip(rows[60.0], rows[a.dwell]))
        print(f"runmemory {a.dwell:g} s / 60 s dwells, peak {what}, same rounds: {ratio:.2f} x"
              "   target <= 1.5 x and <= 150 MB")
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
