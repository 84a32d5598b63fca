"""Shared by the runtime's tests: small procedures, station variants, and reading a run folder back.

Everything here drives the real parts: the parser, the simulated station (drivers/sim_*.py) on a
virtual clock, and the run folder on disk.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PAPER_STATION = REPO / "procedures" / "stations" / "paper.yaml"
EIGHT_STEP = REPO / "procedures" / "paper-triaxial-8step.yaml"
TILTLAB = [sys.executable, "-m", "tiltlab.engine.cli.entry"]


def write_procedure(dirpath: Path, steps: str, *, name: str = "t", params: str = "{step: 2 arcsec, dwell: 5 s, settle: 1 s}",
                    interlocks: str = '["not table.fault"]', station: Path = PAPER_STATION) -> Path:
    """A procedure file in `dirpath` whose steps are the YAML block `steps` (indented by two)."""
    text = (f"tiltlab: 1\nprocedure: {name}\ntitle: test {name}\nstation: {station}\n"
            f"params: {params}\ninterlocks: {interlocks}\nsteps:\n{steps}")
    path = Path(dirpath) / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def station_variant(dirpath: Path, name: str, replace: dict[str, str]) -> Path:
    """paper.yaml with some lines' text replaced (each key must occur exactly once)."""
    text = PAPER_STATION.read_text(encoding="utf-8")
    for old, new in replace.items():
        assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in paper.yaml"
        text = text.replace(old, new)
    path = Path(dirpath) / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def sim_drivers(station, seed: int = 0, t0: float = 0.0):
    from tiltlab.drivers.clock import VirtualClock
    from tiltlab.drivers.sim.imu import SimImu
    from tiltlab.drivers.sim.table import SimTurntable

    clock = VirtualClock(t0)
    table = SimTurntable(station, clock, seed=seed)
    return table, SimImu(station, table, clock, seed=seed), clock


def run(proc_path: Path, out: Path, *, station_path: Path | None = None, observer=None, seed: int = 0,
        reports: bool = False):
    """Parse and run on the simulated station; returns (result, table, imu, clock)."""
    from tiltlab.engine.app import session

    proc, station = session.load(str(proc_path), str(station_path) if station_path else None)
    table, imu, clock = sim_drivers(station, seed)
    result = session.start(str(proc_path), out=out, observer=observer, reports=reports, proc=proc, station=station,
                           drivers=(table, imu, clock), seed=seed)
    return result, table, imu, clock


def events(run_dir: Path, kind: str | None = None) -> list[dict]:
    from tiltlab.engine.record.run_folder import read_journal

    ev = read_journal(Path(run_dir) / "journal.jsonl")
    return [e for e in ev if kind is None or e["event"] == kind]


def samples(run_dir: Path) -> dict[str, np.ndarray]:
    from tiltlab.engine.record.run_folder import read_samples

    return read_samples(Path(run_dir))  # samples.rec (or an older folder's samples.csv)


def segments(run_dir: Path) -> list[dict[str, np.ndarray]]:
    """The run's samples cut where a resumed run restarted its device (seq back to 0)."""
    s = samples(run_dir)
    cuts = [0] + [int(i) + 1 for i in np.flatnonzero(np.diff(s["seq"]) < 0)] + [len(s["seq"])]
    return [{k: v[a:b] for k, v in s.items()} for a, b in zip(cuts[:-1], cuts[1:])]


def window_mean(s: dict[str, np.ndarray], t0: float, t1: float) -> tuple[np.ndarray, int]:
    """Mean of the samples with t0 <= t <= t1, from samples.csv alone (independent of the runtime)."""
    m = (s["t"] >= t0) & (s["t"] <= t1)
    return np.array([s["ax"][m].mean(), s["ay"][m].mean(), s["az"][m].mean()]), int(m.sum())


def sigma_difference(station, dwell: float, separation: float) -> float:
    """σ (g) of the difference of two `dwell`-second window means `separation` seconds apart, from
    the noise the simulator was given: white noise of density N (σ = N/√T, docs/checking.md) and the
    Gauss–Markov bias drift of the station's imu.sim section (variance 2σ²(1 − e^(−Δt/τ)))."""
    from tiltlab.drivers.sim.imu import ImuSimParams

    p = ImuSimParams.from_station(station)
    white = p.density / math.sqrt(dwell)
    drift = 0.0
    if p.drift_model == "gauss-markov":
        drift = p.drift_sigma * math.sqrt(2.0 * (1.0 - math.exp(-separation / p.drift_tau)))
    elif p.drift_model == "random-walk":
        drift = p.random_walk * math.sqrt(separation)
    return math.hypot(white, drift)


def wall_clock_reads(monkeypatch, now_s: float) -> None:
    """time.perf_counter and time.monotonic shifted to read `now_s` at this moment, as on a machine
    booted `now_s` seconds ago (on Linux both count from boot): the wall-clock gates must not depend on
    where the clock's origin is. `.ci/run` also runs the tests marked `clock` with the real clocks near
    zero (a time namespace)."""
    for name in ("perf_counter", "monotonic"):
        real = getattr(time, name)
        shift = now_s - real()
        monkeypatch.setattr(time, name, lambda real=real, shift=shift: real() + shift)


def start_cli(args: list[str], cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(TILTLAB + args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def serve_run(proc_path: Path, cwd: Path, pace: float, timeout: float = 60.0) -> tuple[subprocess.Popen, str, str]:
    """`tiltlab run FILE --serve 0 --pace PACE` started in `cwd` (figures off, no history database):
    (the process, the live page's view-only URL, its control URL), once both are printed."""
    env = {k: v for k, v in os.environ.items() if k != "TILTLAB_DB"}
    env.update(PYTHONUNBUFFERED="1", TILTLAB_REPORT_PLOTS="0")
    p = subprocess.Popen(TILTLAB + ["run", str(proc_path), "--serve", "0", "--pace", f"{pace:g}", "--out", "runs"],
                         cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    view = control = None
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and control is None:
        line = p.stdout.readline()
        if not line:
            break
        if line.startswith("live page: "):
            view = line.split()[2]
        if line.startswith("control: "):
            control = line.split()[1]
    assert view and control, p.stderr.read() if p.poll() is not None else "no URLs printed"
    return p, view, control


def run_cli(args: list[str], cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run(TILTLAB + args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


def only_run_dir(out: Path) -> Path:
    dirs = [p for p in Path(out).iterdir() if p.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


# A lab station's frames at 180 deg/s that settle with tau 0.05 s: the tests over real links are about
# the protocols and the faults, not the ringing (0.5 s a move).
FAST_FRAMES = {"max_rate: 20 deg/s, max_accel: 20 deg/s^2": "max_rate: 180 deg/s, max_accel: 720 deg/s^2",
               "settle_tau: 0.2 s": "settle_tau: 0.05 s"}


def fast_frames(text: str) -> str:
    """A station's text with the FAST_FRAMES replacements made (each must occur in it)."""
    for old, new in FAST_FRAMES.items():
        assert old in text, f"{old!r} is not in the station"
        text = text.replace(old, new)
    return text


def wait_for(pred, timeout: float = 30.0, what: str = "condition"):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def wait_for_run_folder(out: Path, timeout: float = 30.0) -> Path:
    """The run folder a `tiltlab run --out OUT` started in the background makes, once it is there."""
    # folders only: the runs folder also holds the run history's tiltlab.sqlite (docs/history.md)
    return wait_for(lambda: next((p for p in out.iterdir() if p.is_dir()), None) if out.exists() else None,
                    timeout, what="run folder")


def journal_lines(run_dir: Path) -> list[dict]:
    """The journal as a separate reader sees it while the run goes (torn last line skipped)."""
    path = Path(run_dir) / "journal.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines(keepends=True):
        if line.endswith("\n"):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return out
