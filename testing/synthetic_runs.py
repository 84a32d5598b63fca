"""Synthetic run folders in the docs/run-folder.md format, from numpy: known increments, white noise,
a resolution dead band, a settling transient, optional gaps. For the reports' tests and benches, so the
analysis can be checked against numbers that are known exactly, independent of the runtime and the
simulator (end-to-end tests use those).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tiltlab.engine.lang.signals import AXES
from tiltlab.reports.analysis.samples import write_bin, write_rec

DEFAULT_PROCEDURE = """tiltlab: 1
procedure: synthetic
title: Synthetic run for the report tests
station: stations/paper.yaml
steps:
  - start imu
  - measure: step inner by 2 arcsec
    axes: [x]
"""

DEFAULT_STATION = """tiltlab: 1
station: synthetic
title: Synthetic station (numpy)
table:
  driver: sim
  frames:
    outer:  {axis: z}
    middle: {axis: x}
    inner:  {axis: y}
imu:
  driver: sim
  output: gravity-vector
  rate: 200 Hz
  resolution: 10 ug
  noise:
    density: 2 ug/sqrt(Hz)
"""


@dataclass
class SynthMeasurement:
    expected_g: dict  # {x, y, z}
    axes: tuple = ("x",)
    baseline_g: tuple = (0.0025, 0.0023, -0.99999)
    pose_deg: dict = field(default_factory=lambda: {"outer": 0.0, "middle": 90.0, "inner": 0.0})
    move_deg: dict = field(default_factory=lambda: {"inner": 2 / 3600})
    repeat: int = 1
    step: int = 2
    line: int = 6
    label: str | None = None
    # The output change actually produced; None = dead band of `resolution_g`: max(0, |e| - r/2).
    observed_g: dict | None = None


@dataclass
class SynthRun:
    measurements: list
    rate: float = 200.0
    dwell: float = 10.0
    settle: float = 2.0
    gap: float = 1.0
    noise_density: float = 2e-6  # g/sqrt(Hz), one-sided
    resolution_g: float = 10e-6
    seed: int = 0
    status: str = "completed"
    procedure_text: str = DEFAULT_PROCEDURE
    station_text: str = DEFAULT_STATION
    drop: list = field(default_factory=list)  # (t0, t1) ranges of samples to leave out (lost frames)
    cut_after: float | None = None  # end the run (faulted) at this time: later samples/events are lost
    # "rec": samples.rec, as the runtime writes; "csv": samples.csv, as a run folder made before
    # samples.rec (with `write_bin`, also its samples.bin twin)
    sample_format: str = "rec"
    write_bin: bool = False
    temp: float = 25.0
    ar1: float = 0.0  # AR(1) coefficient of the noise (correlated noise), 0 = white
    extra_events: list = field(default_factory=list)  # journal events (dicts with t, event, …) to add
    step_text: str = "measure: step inner by 2 arcsec"
    # Sample times lag the grid the windows are laid on by this fraction of a period, as in a real-time
    # run, where a window opens at a scan and the IMU samples on its own clock.
    grid_offset: float = 0.0


def observed(expected: float, r: float) -> float:
    return math.copysign(max(0.0, abs(expected) - r / 2.0), expected)


def make_run(path: str | Path, spec: SynthRun) -> Path:
    """Write the run folder; returns its path. Times start at 0 (the engine clock)."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(spec.seed)
    (path / "procedure.yaml").write_text(spec.procedure_text, encoding="utf-8")
    station_text = spec.station_text
    if station_text == DEFAULT_STATION:  # the station's noise model is the noise this run is made with
        station_text = station_text.replace("density: 2 ug/sqrt(Hz)", f"density: {spec.noise_density * 1e6:.9g} ug/sqrt(Hz)")
    (path / "station.yaml").write_text(station_text, encoding="utf-8")
    sha = hashlib.sha256(spec.procedure_text.encode()).hexdigest()
    ev: list[dict] = []

    def wall(t):
        s = int(t)
        return f"2026-12-12T{7 + s // 3600:02d}:{(s // 60) % 60:02d}:{s % 60:02d}.{int((t - s) * 1e6):06d}Z"

    def add(t, event, **kw):
        ev.append({"t": round(float(t), 6), "wall": wall(t), "event": event, **kw})

    add(0.0, "run_start", procedure="synthetic", procedure_file="procedures/synthetic.yaml",
        procedure_sha256=sha, station="synthetic", station_file="procedures/stations/synthetic.yaml",
        seed=spec.seed, realtime=False, tiltlab_version="0.1.0",
        drivers={"table": {"name": "sim", "version": "0.1.0"}, "imu": {"name": "sim", "version": "0.1.0"}},
        operator=None, resumed_from=None)
    add(0.0, "state", **{"from": "idle", "to": "running", "reason": "start"})

    dt = 1.0 / spec.rate
    sigma = spec.noise_density * math.sqrt(spec.rate / 2.0)
    t = 0.0
    segs_t, segs_a = [], []
    step_open = None
    for i, m in enumerate(spec.measurements, start=1):  # numbered from 1, as the runtime does
        if step_open != m.step:
            if step_open is not None:
                add(t, "step_end", step=step_open, pose_deg=m.pose_deg)
            add(t, "step_start", step=m.step, line=m.line, text=spec.step_text, pose_deg=m.pose_deg)
            step_open = m.step
        base = np.array(m.baseline_g, float)
        obs = m.observed_g or {a: observed(m.expected_g[a], spec.resolution_g) for a in AXES}
        delta = np.array([obs[a] for a in AXES])
        t_b0 = t + spec.gap
        t_b1 = t_b0 + spec.dwell
        t_a0 = t_b1 + spec.settle
        t_a1 = t_a0 + spec.dwell
        t_move = t_b1 + 0.1 * spec.settle
        tt = (np.arange(math.ceil(t / dt - 1e-9), math.floor(t_a1 / dt + 1e-9) + 1) + spec.grid_offset) * dt
        tt = tt[tt > (segs_t[-1][-1] if segs_t else -1.0)]
        a = np.tile(base, (tt.size, 1))
        after = tt >= t_move
        # A settling transient: a damped ringing of 20x the step, over the settle time.
        since = np.maximum(tt - t_move, 0.0)  # before the move the ringing is not evaluated (no overflow)
        ring = np.where(after, np.exp(-since / (0.1 * spec.settle)) * np.cos(2 * math.pi * since / (0.2 * spec.settle)), 0.0)
        a += after[:, None] * delta + ring[:, None] * 20.0 * np.maximum(np.abs(delta), 1e-6)
        segs_t.append(tt)
        segs_a.append(a)
        add(t_b0, "window", step=m.step, measurement=i, repeat=m.repeat, phase="before", t0=t_b0, t1=t_b1)
        add(t_move, "command", step=m.step, command="move_by", args=m.move_deg)
        add(t_a0, "window", step=m.step, measurement=i, repeat=m.repeat, phase="after", t0=t_a0, t1=t_a1)
        if spec.cut_after is None or t_a1 <= spec.cut_after:
            add(t_a1, "measurement", id=i, step=m.step, line=m.line, label=m.label, repeat=m.repeat,
                axes=list(m.axes), pose_deg=m.pose_deg, move_deg=m.move_deg,
                expected_g={a: float(m.expected_g[a]) for a in AXES}, before=[t_b0, t_b1], after=[t_a0, t_a1])
        t = t_a1
    tt = np.concatenate(segs_t) if segs_t else np.empty(0)
    aa = np.concatenate(segs_a) if segs_a else np.empty((0, 3))
    noise = rng.normal(0.0, sigma, aa.shape)
    if spec.ar1:
        # Correlated noise with the same marginal σ: y_i = φ y_{i-1} + sqrt(1-φ²) e_i.
        phi = spec.ar1
        y = np.empty_like(noise)
        y[0] = noise[0]
        c = math.sqrt(1 - phi * phi)
        for k in range(1, y.shape[0]):
            y[k] = phi * y[k - 1] + c * noise[k]
        noise = y
    aa = aa + noise
    seq = np.arange(tt.size, dtype=np.int64)
    keep = np.ones(tt.size, bool)
    for d0, d1 in spec.drop:
        keep &= ~((tt >= d0) & (tt <= d1))
    end_t = t
    if spec.cut_after is not None:
        keep &= tt <= spec.cut_after
        end_t = spec.cut_after
        ev = [e for e in ev if e["t"] <= spec.cut_after]
    tt, aa, seq = tt[keep], aa[keep], seq[keep]
    if step_open is not None and spec.cut_after is None:
        add(end_t, "step_end", step=step_open, pose_deg=spec.measurements[-1].pose_deg)
    for e in spec.extra_events:
        add(e["t"], e["event"], **{k: v for k, v in e.items() if k not in ("t", "event")})
    ev.sort(key=lambda e: e["t"])
    status = spec.status if spec.cut_after is None else "faulted"
    if status != "completed":
        add(end_t, "fault", step=step_open, reason="table: synthetic fault", source="table")
        add(end_t, "safe_state", actions=["stop", "hold"], ok=True)
    add(end_t, "state", **{"from": "running", "to": status, "reason": "end"})
    add(end_t, "run_end", status=status, reason="synthetic" if status == "completed" else "table: synthetic fault",
        samples=int(tt.size), last_completed_step=step_open if status == "completed" else None)
    with open(path / "journal.jsonl", "w", encoding="utf-8") as f:
        for e in ev:
            f.write(json.dumps(e) + "\n")
    if spec.sample_format == "rec" and not spec.write_bin:
        write_rec(path, seq, tt, aa, np.full(tt.size, spec.temp))
        return path
    write_samples_csv(path / "samples.csv", seq, tt, aa, np.full(tt.size, spec.temp))
    if spec.write_bin:
        m = np.column_stack([seq.astype(float), tt, aa, np.full(tt.size, spec.temp)])
        write_bin(path, m)
    return path


_ROW = "%d,%.6f,%.10g,%.10g,%.10g,%.3f\n"  # the runtime's row format (docs/run-folder.md)


def write_samples_csv(path: Path, seq, t, a, temp, chunk: int = 200_000) -> None:
    rows = np.column_stack([np.asarray(seq, float), t, a, temp])
    with open(path, "w", encoding="ascii", newline="") as f:
        f.write("seq,t_s,ax_g,ay_g,az_g,temp_degC\n")
        for i in range(0, rows.shape[0], chunk):
            block = rows[i : i + chunk]
            f.write((_ROW * block.shape[0]) % tuple(block.ravel().tolist()))
