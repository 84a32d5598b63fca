"""Speed of the hardware drivers: frame parsing against the wire's limit, round trips, scan jitter.

    python bench/bench_drivers.py [--quick]

1. Frame parsing throughput (frames/s) of both IMU formats, fed as the bytes of one 10 ms scan at a
   time (what the driver sees at 921,600 baud) and in 1 MiB chunks, beside the line's own limit at
   921,600 baud 8N1 (92,160 bytes/s). Target: at least 100 times the wire.
2. Modbus round trips on loopback against the emulator (a real pymodbus server): one status read
   (only mapped registers: 4 requests, 10 registers with the default map) and one move write; the
   same for the SCPI line over TCP.
3. The achieved scan period and its jitter when a 10 ms loop on a RealClock polls the Modbus table and
   reads the serial IMU (binary frames on a pty) each scan, as the runtime does.
4. The same figures for the runtime's own scan loop (engine/core/run/executor.py) against `tiltlab emulate` in
   another process, and its wake-up lateness apart from the work (bench_realtime.py has the cases
   with SCHED_FIFO and CPU hogs).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BAUD_BYTES = 921_600 / 10  # 8N1: 10 bits per byte
REPEATS = 5


def pct(values, p):
    return float(np.percentile(np.asarray(values), p))


def print_round_trips(name: str, fn, n: int) -> None:
    """Time n calls of fn, in ms, after one untimed call (a lazy connect or first-call cost is no round trip)."""
    fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    print(f"   {name:<36} p50 {pct(ts, 50):.3f}  p99 {pct(ts, 99):.3f}  max {max(ts):.3f}")


def bench_parsers(n_frames: int) -> None:
    from tiltlab.drivers import imu_frames as fr

    rng = np.random.default_rng(0)
    seq = np.arange(n_frames)
    accel = rng.normal(0, 0.5, (n_frames, 3))
    temp = 25 + rng.normal(0, 0.1, n_frames)
    print(f"1. frame parsing (frames/s, best of {REPEATS})")
    print(f"   {'format':<13} {'bytes/frame':>11} {'wire limit':>11} {'per-scan chunks':>16} {'x wire':>7} {'1 MiB chunks':>13} {'x wire':>7}")
    # "ascii general" is the ascii parser with its clean-stream fast path switched off: what a noisy
    # line costs, and the figure before the fast path existed.
    for label, fmt, fast in (("ascii", "ascii", True), ("ascii general", "ascii", False), ("binary", "binary", True)):
        data = fr.encode(fmt, seq, seq / 200.0, accel, temp)
        per_frame = len(data) / n_frames
        wire = BAUD_BYTES / per_frame
        results = []
        for chunk in (int(BAUD_BYTES * 0.010), 1 << 20):
            best = math.inf
            for _ in range(REPEATS):  # best of several: the machine is shared
                parser = fr.make_parser(fmt, 200.0)
                if fmt == "ascii":
                    parser.fast = fast
                t0 = time.perf_counter()
                got = 0
                for i in range(0, len(data), chunk):
                    got += len(parser.feed(data[i:i + chunk]))
                best = min(best, time.perf_counter() - t0)
                assert got == n_frames and parser.counters.bad_checksum == 0
            results.append(n_frames / best)
        print(f"   {label:<13} {per_frame:>11.1f} {wire:>11,.0f} {results[0]:>16,.0f} {results[0] / wire:>7.0f} "
              f"{results[1]:>13,.0f} {results[1] / wire:>7.0f}")
    # With 1 % of the bytes corrupted (the acceptance test's stream)
    data = bytearray(fr.encode_binary(seq, accel, temp))
    hit = rng.random(len(data)) < 0.01
    arr = np.frombuffer(data, np.uint8).copy()
    arr[hit] ^= rng.integers(1, 256, int(hit.sum()), dtype=np.uint8)
    data = arr.tobytes()
    parser = fr.BinaryParser(200.0)
    chunk = int(BAUD_BYTES * 0.010)
    t0 = time.perf_counter()
    for i in range(0, len(data), chunk):
        parser.feed(data[i:i + chunk])
    dt = time.perf_counter() - t0
    c = parser.counters
    print(f"   binary with 1 % corrupted bytes, per-scan chunks: {n_frames / dt:,.0f} frames of stream/s "
          f"({c.frames} valid, {c.bad_checksum} bad CRC, {c.dropped} dropped, {c.skipped_bytes} bytes skipped)")


def bench_round_trips(n: int) -> None:
    from tiltlab.drivers.emulators import (
        EmulatedStation,
        ModbusTableServer,
        ScpiTableServer,
    )
    from tiltlab.drivers.modbus_table import ModbusConfig, ModbusTable
    from tiltlab.drivers.scpi_table import ScpiConfig, ScpiTable
    from tiltlab.engine.model.station import load_station

    print("2. round trips on loopback against the emulators (ms)")
    st = load_station(ROOT / "procedures" / "stations" / "lab-modbus.yaml")
    emu = EmulatedStation(st, with_imu=False)
    srv = ModbusTableServer(emu, port=0).start()
    cfg = ModbusConfig.from_settings(st.table)
    table = ModbusTable(st, None, ModbusConfig("tcp", "127.0.0.1", str(srv.port), 0, 1, 1.0, 0, cfg.registers))
    table.enable()
    for name, fn in (("modbus status read (4 requests)", table.status),
                     ("modbus move write (5 registers)", lambda: table.move_by("inner", 1e-9))):
        print_round_trips(name, fn, n)
    table.close()
    srv.stop()

    st = load_station(ROOT / "procedures" / "stations" / "lab-scpi.yaml")
    emu = EmulatedStation(st, with_imu=False)
    srv = ScpiTableServer(emu, port=0).start()
    cfg = ScpiConfig.from_settings(st.table)
    table = ScpiTable(st, None, ScpiConfig(srv.url, 115200, 1.0, 0, cfg.axes, cfg.commands, cfg.bits))
    table.enable()
    for name, fn in (("scpi status (7 queries, one line)", table.status),
                     ("scpi move (3 commands + error queries)", lambda: table.move_by("inner", 1e-9))):
        print_round_trips(name, fn, n)
    table.close()
    srv.stop()


def bench_scan(seconds: float, period: float = 0.010) -> None:
    from tiltlab.drivers.clock import RealClock
    from tiltlab.drivers.emulators import (
        EmulatedStation,
        ImuStreamer,
        ModbusTableServer,
    )
    from tiltlab.drivers.modbus_table import ModbusConfig, ModbusTable
    from tiltlab.drivers.serial_imu import SerialImu, SerialImuConfig
    from tiltlab.engine.model.station import load_station

    print(f"3. a {period * 1e3:.0f} ms scan on a RealClock: Modbus status + serial IMU read (binary, pty) per scan")
    st = load_station(ROOT / "procedures" / "stations" / "lab-modbus.yaml")
    emu = EmulatedStation(st)
    srv = ModbusTableServer(emu, port=0).start()
    streamer = ImuStreamer(emu, fmt="binary", pty=True).start()
    cfg = ModbusConfig.from_settings(st.table)
    clock = RealClock()
    table = ModbusTable(st, clock, ModbusConfig("tcp", "127.0.0.1", str(srv.port), 0, 1, 0.25, 2, cfg.registers))
    imu = SerialImu(st, clock, SerialImuConfig(streamer.url, 921600, "binary", 0.5, 0.5))
    table.enable()
    imu.start()
    table.move_to("middle", math.radians(45))
    starts, work, n_samples = [], [], 0
    t_next = clock.now()
    t_end = t_next + seconds
    while clock.now() < t_end:
        clock.sleep_until(t_next)
        t0 = clock.now()
        starts.append(t0)
        table.status()
        n_samples += len(imu.read())
        work.append(clock.now() - t0)
        t_next += period
        if clock.now() > t_next:  # an overrun: the next scan starts at once, on the grid
            t_next = period * math.ceil(clock.now() / period)
    periods = np.diff(starts) * 1e3
    jitter = np.abs(periods - period * 1e3)
    overruns = int(np.sum(np.asarray(work) > period))
    print(f"   scans {len(starts)}, samples {n_samples} ({n_samples / seconds:.0f}/s), overruns {overruns}")
    print(f"   period p50 {pct(periods, 50):.3f} ms  p99 {pct(periods, 99):.3f} ms   "
          f"jitter p50 {pct(jitter, 50):.3f} ms  p99 {pct(jitter, 99):.3f} ms   "
          f"work per scan p50 {pct(work, 50) * 1e3:.3f} ms  p99 {pct(work, 99) * 1e3:.3f} ms")
    imu.close()
    table.close()
    streamer.stop()
    srv.stop()


RUNTIME_PROCEDURE = """\
tiltlab: 1
procedure: bench-scan
station: lab-modbus.yaml
interlocks: ["not table.fault"]
steps:
  - start imu
  - move middle to 45 deg nowait
  - wait {seconds} s
"""


def bench_runtime_scan(seconds: float) -> None:
    """The runtime's own scan loop (engine/core/run/executor.py) in real time against `tiltlab emulate` in
    another process: Modbus table on TCP, IMU binary frames on a pty."""
    import os
    import subprocess

    from tiltlab.drivers.clock import RealClock
    from tiltlab.drivers.factory import make_drivers
    from tiltlab.engine.core.run.executor import Executor, Observer
    from tiltlab.engine.lang.parser import parse_procedure
    from tiltlab.engine.model.station import load_station

    station_file = ROOT / "procedures" / "stations" / "lab-modbus.yaml"
    print(f"4. the runtime's scan loop (engine/core/run/executor.py), {seconds:g} s real time against `tiltlab emulate "
          "table-modbus imu --pty` in its own process")
    emu = subprocess.Popen([sys.executable, "-m", "tiltlab.engine.cli.entry", "emulate", "table-modbus", "imu", "--pty",
                            "--port", "0", "--station", str(station_file)], stdout=subprocess.PIPE, text=True)
    addr = {}
    try:
        for line in emu.stdout:
            if line.strip() == "ready":
                break
            k, _, v = line.strip().partition(" ")
            addr[k] = v
        os.environ["TILTLAB_IMU_PORT"] = addr["imu"]
        os.environ["TILTLAB_TABLE_PORT"] = addr["table-modbus"].rsplit(":", 1)[1]
        station = load_station(station_file)
        clock = RealClock()
        table, imu = make_drivers(station, clock)
        proc = parse_procedure(RUNTIME_PROCEDURE.format(seconds=seconds), str(station_file.parent / "bench-scan.yaml"))

        class Ticks(Observer):
            tick_every, tick_seconds = 1, 0.0

            def __init__(self):
                self.t = []

            def tick(self, ex_):
                self.t.append(time.perf_counter())

        obs = Ticks()
        result = Executor(proc, station, table, imu, clock, realtime=True, observer=obs).run()
        table.close()
        imu.close()
    finally:
        emu.terminate()
        emu.wait(10)
    periods = np.diff(obs.t) * 1e3
    jitter = np.abs(periods - station.scan_period * 1e3)
    print(f"   status {result.status}, scans {result.scans}, overruns {result.overruns}, samples {result.samples}")
    print(f"   period p50 {pct(periods, 50):.3f} ms  p99 {pct(periods, 99):.3f} ms   "
          f"jitter p50 {pct(jitter, 50):.3f} ms  p99 {pct(jitter, 99):.3f} ms")
    st = result.scan_timing  # the scheduler apart from the round trips (engine/core/run/scan_timing.py; bench_realtime.py)
    print(f"   wake-up lateness p50 {st['wake_late_ms']['p50']:.3f} ms  p99 {st['wake_late_ms']['p99']:.3f} ms   "
          f"work p50 {st['work_ms']['p50']:.3f} ms  p99 {st['work_ms']['p99']:.3f} ms  ({st['policy']})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames and a shorter scan run")
    args = ap.parse_args()
    bench_parsers(20_000 if args.quick else 200_000)
    bench_round_trips(200 if args.quick else 2000)
    bench_scan(2.0 if args.quick else 10.0)
    bench_runtime_scan(2.0 if args.quick else 10.0)


if __name__ == "__main__":
    sys.exit(main())
