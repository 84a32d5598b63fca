"""Real-time jitter of the 10 ms scan on the Modbus emulator, with and without SCHED_FIFO, with and
without CPU hogs (issue 13 item 6).

    python bench/bench_realtime.py [--seconds 10] [--hogs 4] [--priority 10] [--cases NAME ...]

Each case is `tiltlab emulate table-modbus imu --pty` in one process and `tiltlab run --realtime` of
a procedure that starts the IMU, sets a move going and waits --seconds, in another (the shipped
procedures/stations/lab-modbus.yaml, its watchdog_overruns raised to 1000000 so that a loaded case
is measured for its whole length instead of faulting: Modbus TCP on loopback, binary IMU frames on a
pty), read back from the journal's `run_end.scan_timing` (engine/core/run/scan_timing.py). One line per case,
with the scans and the overruns (scans that ended after the next was due):

  wake-up lateness   when the sleep returned minus when the scan was due: the scheduler's jitter,
                     the figure SCHED_FIFO is for                                target p99 <= 1 ms
  scan period        from one wake-up to the next (what sample times see)
  work               from a wake-up to the next sleep: the drivers' round trips, logic, outputs

Cases: `default` and `fifo` (both processes under SCHED_FIFO --priority), each alone and with --hogs
busy loops (`python -c "while True: pass"`, one per process) running beside it (`default+hogs`,
`fifo+hogs`). The hogs die with this script whatever happens (killed in `finally`, and each asks the
kernel to kill it when its parent dies). Prints the load average before and after: quote it with the
figures. Figures are drawn off (TILTLAB_REPORT_PLOTS=0): the reports are not what is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STATION = REPO / "procedures" / "stations" / "lab-modbus.yaml"
TILTLAB = [sys.executable, "-m", "tiltlab.engine.cli.entry"]
CASES = ("default", "fifo", "default+hogs", "fifo+hogs")

PROCEDURE = """\
tiltlab: 1
procedure: bench-realtime
title: a 10 ms real-time scan against the Modbus emulator
station: {station}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move middle to 45 deg nowait
  - wait {seconds} s
"""

# A busy loop that dies with its parent: PR_SET_PDEATHSIG (prctl option 1) SIGKILL, then a check that
# the parent is still the one that started it (it may have died before the prctl).
HOG = """\
import ctypes, os, signal, sys
ctypes.CDLL(None).prctl(1, signal.SIGKILL)
if os.getppid() != int(sys.argv[1]):
    sys.exit()
while True:
    pass
"""


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


class Hogs:
    """`with Hogs(n):` n CPU busy loops, each in a process group of its own, killed on the way out."""

    def __init__(self, n: int):
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> "Hogs":
        try:
            for _ in range(self.n):
                self.procs.append(subprocess.Popen([sys.executable, "-c", HOG, str(os.getpid())],
                                                   start_new_session=True))
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for p in self.procs:
            p.wait()
        self.procs = []


def _kill(p: subprocess.Popen | None) -> None:
    if p is None or p.poll() is not None:
        return
    p.terminate()
    try:
        p.wait(5)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()


def bench_station(tmp: Path) -> Path:
    text = STATION.read_text(encoding="utf-8")
    assert text.count("watchdog_overruns: 20\n") == 1
    path = tmp / "lab-modbus-no-watchdog.yaml"
    path.write_text(text.replace("watchdog_overruns: 20\n", "watchdog_overruns: 1000000\n"), encoding="utf-8")
    return path


def run_case(seconds: float, fifo: int | None, hogs: int, tmp: Path) -> dict:
    """One case: the run_end.scan_timing of a real-time run against the Modbus emulator."""
    fifo_args = ["--sched-fifo", str(fifo)] if fifo else []
    station = bench_station(tmp)
    proc = tmp / f"bench-realtime-{fifo or 0}-{hogs}.yaml"
    proc.write_text(PROCEDURE.format(station=station, seconds=f"{seconds:g}"), encoding="utf-8")
    out = tmp / proc.stem
    emu = run = None
    with Hogs(hogs):
        try:
            emu = subprocess.Popen(TILTLAB + ["emulate", "table-modbus", "imu", "--pty", "--port", "0",
                                              "--control-port", "0", "--station", str(station), *fifo_args,
                                              "--duration", f"{seconds + 150:g}"],  # gone even if this script is killed
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
            addr = {}
            for line in emu.stdout:
                if line.strip() == "ready":
                    break
                k, _, v = line.strip().partition(" ")
                addr[k] = v
            else:
                raise SystemExit(f"the emulator did not start: {emu.stderr.read().strip()}")
            threading.Thread(target=emu.stdout.read, daemon=True).start()  # never let its pipe fill
            env = dict(os.environ, TILTLAB_TABLE_PORT=addr["table-modbus"].rsplit(":", 1)[1],
                       TILTLAB_IMU_PORT=addr["imu"], TILTLAB_REPORT_PLOTS="0")
            run = subprocess.Popen(TILTLAB + ["run", str(proc), "--realtime", "--out", str(out), *fifo_args],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, env=env)
            output, _ = run.communicate(timeout=seconds + 120)
        finally:
            _kill(run)
            _kill(emu)
    runs = [p for p in out.iterdir() if p.is_dir()] if out.is_dir() else []
    for line in (runs[0] / "journal.jsonl").read_text().splitlines() if runs else ():
        rec = json.loads(line)
        if rec.get("event") == "run_end" and "scan_timing" in rec:
            # a run that faulted (under load) is still measured up to its end: the line says how it ended
            return {**rec["scan_timing"], "status": rec["status"], "reason": rec["reason"]}
    raise SystemExit(f"the run failed (exit {run.returncode}) without a run_end:\n{output}")


def line(name: str, st: dict) -> str:
    def three(key):
        s = st[key]
        return f"{s['p50']:7.3f} {s['p99']:7.3f} {s['max']:8.3f}"
    return (f"{name:<16} {three('wake_late_ms')}   {three('period_ms')}   {three('work_ms')}   "
            f"{st['wakeups'] + st['behind']:6d} {st['overruns']:5d}  {st['policy']}"
            + ("" if st.get("status", "completed") == "completed" else f"  {st['status'].upper()}: {st['reason']}"))


HEADER = (f"{'case':<16} {'wake-up lateness (ms)':^24}   {'scan period (ms)':^24}   {'work (ms)':^24}   "
          f"{'scans':>6} {'over':>5}  policy\n"
          f"{'':<16} {'p50':>7} {'p99':>7} {'max':>8}   {'p50':>7} {'p99':>7} {'max':>8}   "
          f"{'p50':>7} {'p99':>7} {'max':>8}")


def cases(seconds: float, priority: int, hogs: int, names=CASES):
    """(name, scan_timing) for each named case, in order."""
    with tempfile.TemporaryDirectory(prefix="bench-realtime-") as d:
        for name in names:
            fifo = priority if name.startswith("fifo") else None
            yield (name.replace("hogs", f"{hogs} hogs"), run_case(seconds, fifo, hogs if "hogs" in name else 0, Path(d)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="real time per case (default 10 s)")
    ap.add_argument("--hogs", type=int, default=4, help="CPU busy loops in the +hogs cases (default 4)")
    ap.add_argument("--priority", type=int, default=10, help="SCHED_FIFO priority of the fifo cases (default 10)")
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=CASES)
    a = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))  # `finally` kills the hogs on SIGTERM too
    print(f"real-time 10 ms scan on the Modbus emulator, {a.seconds:g} s per case, {os.cpu_count()} cores, "
          f"load average {load()}")
    print(HEADER)
    for name, st in cases(a.seconds, a.priority, a.hogs, a.cases):
        print(line(name, st), flush=True)
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
