"""Truth on simulated sensors: a run compared with its noise-free twin.

The simulator is deterministic apart from its noise and drift, which are drawn from the seed: the same
procedure on the same station with `imu.noise.density` 0 and no `imu.sim.drift` (the twin) moves the
table along the same path at the same times, and its window estimates are the true output changes of
the dead band, scale factor and misalignment. Over seeds this gives, per measurement, (observed −
true)/σ, which must scatter like a standard normal if σ covers the noise and the drift, and the
verdicts against the configured resolution r. tests/reports/test_truth.py and bench/bench_truth.py use it.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import yaml


def twin_station(station_file: str | Path, out_dir: str | Path) -> Path:
    """A copy of the station without white noise, without drift and without a temperature ramp (its
    noise model too, so that its own report is not asked to judge noise it does not have): its output
    changes are the input's through the dead band, scale factor and misalignment alone."""
    data = yaml.safe_load(Path(station_file).read_text(encoding="utf-8"))
    imu = data["imu"]
    imu["noise"] = {"density": "0 ug/sqrt(Hz)"}
    sim = imu.get("sim") or {}
    sim.pop("drift", None)
    if isinstance(sim.get("temperature"), dict):
        sim["temperature"].pop("drift", None)
    data["station"] = f"{data['station']}-twin"
    path = Path(out_dir) / f"{Path(station_file).stem}-twin.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return path


def fitted_station(station_file: str | Path, out_dir: str | Path, hold: str = "4 h", seed: int = 999) -> Path:
    """A copy of the station whose noise model is measured, not given: procedures/noise-allan.yaml is
    run on it (its own simulator, `hold` long) and the copy's `imu.noise` names that run's result.json
    (`from:`), keeping only the white density that drives the simulator."""
    from tiltlab.engine.app import session
    from tiltlab.reports.render.write import write_all

    out_dir = Path(out_dir)
    root = Path(__file__).resolve().parent.parent
    text = (root / "procedures" / "noise-allan.yaml").read_text(encoding="utf-8")
    text = text.replace("hold: 8 h", f"hold: {hold}")
    proc = out_dir / "noise-allan.yaml"
    proc.write_text(text, encoding="utf-8")
    runs = out_dir / "noise-runs"
    runs.mkdir(parents=True, exist_ok=True)
    session.start(str(proc), station_opt=str(station_file), out=str(runs), seed=seed, reports=False)
    run_dir = max(runs.iterdir(), key=lambda p: p.stat().st_mtime)
    write_all(run_dir, plots=False)
    (out_dir / "noise.json").write_text((run_dir / "result.json").read_text(encoding="utf-8"), encoding="utf-8")
    data = yaml.safe_load(Path(station_file).read_text(encoding="utf-8"))
    density = data["imu"]["noise"]["density"]
    data["imu"]["noise"] = {"density": density, "from": "noise.json", "source": f"noise-allan, hold {hold}, seed {seed}"}
    path = out_dir / f"{Path(station_file).stem}-fitted.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return path


@dataclass
class SeedResult:
    seed: int
    lower_g: float | None
    upper_g: float | None
    brackets: bool
    resolved_small: list[float]  # |expected| of measurements at or below 0.8 r called resolved
    z: list[float]  # (observed − true)/σ per measurement and measured axis
    statement: str = ""
    z_windows: list[float] = field(default_factory=list)  # the same with the windows' σ alone
    sigma_rejected: bool = False  # the repeats' scatter rejected σ (reports/analysis/sigma/repeats.py)
    ramp_found: bool = False  # a linear drift of the run was found (reports/analysis/sigma/ramp.py)


@dataclass
class TruthFigures:
    station: str
    r_g: float
    seeds: list[SeedResult] = field(default_factory=list)

    @property
    def rms_z(self) -> float:
        z = [v for s in self.seeds for v in s.z]
        return math.sqrt(sum(v * v for v in z) / len(z)) if z else math.nan

    @property
    def bracketed(self) -> int:
        return sum(s.brackets for s in self.seeds)

    @property
    def resolved_small(self) -> int:
        return sum(len(s.resolved_small) for s in self.seeds)


def _run(procedure: str, station: str, out: Path, seed: int):
    from tiltlab.engine.app import session
    from tiltlab.reports.analysis.run import analyse_run

    out.mkdir(parents=True, exist_ok=True)
    res = session.start(procedure, station_opt=station, out=str(out), seed=seed, reports=False)
    run_dir = Path(res.run_dir) if hasattr(res, "run_dir") else max(out.iterdir(), key=lambda p: p.stat().st_mtime)
    return analyse_run(run_dir, cache=False)


def truth_figures(procedure: str | Path, station: str | Path, seeds, work: str | Path | None = None,
                  axis: str = "x", small: float = 0.8) -> TruthFigures:
    """Run `procedure` on `station` for each seed and once on its noise-free twin; compare."""
    tmp = None
    if work is None:
        tmp = tempfile.TemporaryDirectory(prefix="tiltlab-truth-")
        work = tmp.name
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    try:
        twin = twin_station(station, work)
        _, _, truth, twin_st = _run(str(procedure), str(twin), work / "twin", 0)
        true = {m.planned.id: m.results[axis].difference_g for m in truth.measurements}
        r = twin_st.imu_resolution
        out = TruthFigures(str(station), r)
        for seed in seeds:
            _, _, an, _ = _run(str(procedure), str(station), work / f"seed{seed}", seed)
            res = an.resolution[axis]
            z, zw, small_resolved = [], [], []
            for m in an.measurements:
                a = m.results[axis]
                if a.difference_g is not None and a.sigma_g and true.get(m.planned.id) is not None:
                    z.append((a.difference_g - true[m.planned.id]) / a.sigma_g)
                    if a.sigma_windows_g:
                        zw.append((a.difference_g - true[m.planned.id]) / a.sigma_windows_g)
                if a.expected_g is not None and abs(a.expected_g) <= small * r * (1 + 1e-9) and a.verdict == "resolved":
                    small_resolved.append(abs(a.expected_g))
            sc, rc = an.sigma_checks.get(axis), an.ramp_checks.get(axis)
            out.seeds.append(SeedResult(seed, res.lower_g, res.upper_g, bool(res.brackets_true), small_resolved, z,
                                        res.statement, zw, bool(sc and sc.rejected), bool(rc and rc.detected)))
        return out
    finally:
        if tmp is not None:
            tmp.cleanup()
