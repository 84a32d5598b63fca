"""Day-long noise holds: `tiltlab run` of procedures/noise-allan.yaml with a 24 h hold in virtual time,
then `tiltlab report` of its folder, beside allantools' `oadev` of the same three axes, at each IMU
rate asked for (the paper station at 200 Hz, and a copy of it at 1 kHz).

    python bench/bench_day_hold.py [--rates 200 1000] [--hold "24 h"] [--rounds 1] [--interval 0.05]

Each command is a fresh process of the `tiltlab` script's own path (engine/cli/entry.py), its memory
read from /proc as bench_run_memory.py does: "largest process" the largest VmHWM among the command
and its descendants, "all processes" the largest sum of their Pss at one reading; CPU is user +
system of the whole tree. The reference is allantools.oadev(taus="octave") of each axis of the
folder's samples.rec, as the report's noise analysis calls it, in its own fresh process with the
same OPENBLAS_NUM_THREADS as the command (timed around the three calls only). Rounds take turns
between the report and the reference. samples.rec of a 24 h hold is 0.83 GB at 200 Hz and 4.1 GB at
1 kHz, written under --tmp (default: the system's temporary directory).
Targets (200 Hz): the run at most 60 s and 400 MB; its report at most 1.2 x the reference and at
most 400 MB. At 1 kHz: the report within 400 MB.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_run_memory import REPO, SCRIPT, load, peak_of

NOISE = REPO / "procedures" / "noise-allan.yaml"
STATION = REPO / "procedures" / "stations" / "paper.yaml"

REFERENCE = r"""
import sys, time
import numpy as np
import allantools
from tiltlab.engine.record import sample_file
m, _ = sample_file.matrix(sys.argv[1])
rate = float(sys.argv[2])
t0, c0 = time.perf_counter(), time.process_time()
for k in range(3):
    allantools.oadev(np.asarray(m[:, 2 + k], dtype=float), rate=rate, data_type="freq", taus="octave")
print(time.perf_counter() - t0, time.process_time() - c0)
"""


def station_at(tmp: Path, rate_hz: float) -> Path:
    text = STATION.read_text(encoding="utf-8")
    assert "  rate: 200 Hz" in text
    path = tmp / f"paper-{rate_hz:g}Hz.yaml"
    path.write_text(text.replace("  rate: 200 Hz", f"  rate: {rate_hz:g} Hz"), encoding="utf-8")
    return path


def reference(rec: Path, rate_hz: float) -> tuple[float, float]:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    out = subprocess.run([sys.executable, "-c", REFERENCE, str(rec), str(rate_hz)], capture_output=True, text=True,
                         env=env, check=True, cwd=REPO)
    wall, cpu = (float(v) for v in out.stdout.split())
    return wall, cpu


def fmt(r) -> str:
    return f"wall {r[0]:.1f} s, CPU {r[3]:.1f} s, largest process {r[2]:.0f} MB, all processes (Pss) {r[1]:.0f} MB"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", type=float, nargs="+", default=[200.0, 1000.0])
    ap.add_argument("--hold", default="24 h")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--interval", type=float, default=0.05)
    ap.add_argument("--tmp", default=None)
    a = ap.parse_args()
    print(f"load average before: {load()}")
    with tempfile.TemporaryDirectory(dir=a.tmp) as tmp:
        tmp = Path(tmp)
        for rate in a.rates:
            station = STATION if rate == 200.0 else station_at(tmp, rate)
            out = tmp / f"out{rate:g}"
            run = peak_of(SCRIPT + ["run", str(NOISE), "--station", str(station), "--param", f"hold={a.hold}",
                                    "--out", str(out)], a.interval)
            folder = next(p for p in out.iterdir() if p.is_dir())
            rec = folder / "samples.rec"
            n = (rec.stat().st_size - 128) // 48
            print(f"dayhold {rate:g} Hz, {a.hold} hold ({n:,} samples): `tiltlab run` {fmt(run)}   "
                  + ("target <= 60 s and <= 400 MB" if rate == 200.0 else ""))
            reports, refs = [], []
            for _ in range(a.rounds):  # in turns: both see the same load
                reports.append(peak_of(SCRIPT + ["report", str(folder)], a.interval))
                refs.append(reference(rec, rate))
            rep = tuple(statistics.median(r[i] for r in reports) for i in range(4))
            ref_wall = statistics.median(r[0] for r in refs)
            ref_cpu = statistics.median(r[1] for r in refs)
            ratio = statistics.median(r[0] / f[0] for r, f in zip(reports, refs))
            print(f"dayhold {rate:g} Hz: `tiltlab report` {fmt(rep)}; allantools oadev of the three axes "
                  f"wall {ref_wall:.1f} s, CPU {ref_cpu:.1f} s; report / oadev wall {ratio:.2f} x   "
                  + ("target <= 1.2 x and <= 400 MB" if rate == 200.0 else "target <= 400 MB"))
            shutil.rmtree(out)
            time.sleep(0.1)
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
