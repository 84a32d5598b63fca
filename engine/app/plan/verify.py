"""`tiltlab plan --verify N`: the written plan run N times on the station's simulation (virtual time,
seeds 0 … N−1, as `tiltlab test` runs a file) and analysed as its reports would be; the observed
frequency of each verdict beside the one the operating characteristic predicts for the simulated
triad's resolution."""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from tiltlab.engine.app import session
from tiltlab.engine.app.plan.build import Plan, characteristic
from tiltlab.engine.model.plan.oc import axis_characteristic
from tiltlab.reports.analysis.run import analyse_run

SMALL = 0.8  # a step of at most 0.8 r called resolved is a false claim (bench/bench_truth.py's rule)


@dataclass
class RungCount:
    expected_g: float
    predicted_resolved: float
    predicted_failed: float
    resolved: int = 0
    failed: int = 0


@dataclass
class AxisCount:
    axis: str
    true_g: float
    predicted_bracket: float
    rungs: list
    bracketed: int = 0
    small_resolved: int = 0  # measurements of |e| ≤ 0.8 r called resolved
    brackets: list = field(default_factory=list)  # (lower_g, upper_g) per seed


@dataclass
class Verification:
    runs: int
    true_g: float
    axes: dict  # axis -> AxisCount
    failures: list = field(default_factory=list)  # runs that did not complete: (seed, why)


def _predicted(plan: Plan, axis: str, true_g: float):
    gp, rungs = plan.axis_rungs(axis)
    oc = axis_characteristic(gp.oc_rungs(axis), true_g)
    return [RungCount(abs(r.increments_g[axis]), g["resolved"], g["failed"]) for r, g in zip(rungs, oc.groups)]


def verify(plan: Plan, procedure_file: str, runs: int, work: str | None = None, progress=None) -> Verification:
    """Run `procedure_file` (the plan, written) `runs` times; count each rung's verdicts per axis."""
    proc, station = session.load(procedure_file)
    true_g = station.imu_resolution
    counts = {}
    for a in plan.request.axes:
        oc = characteristic(plan.groups, a, [true_g])[0]
        counts[a] = AxisCount(a, true_g, oc.p_bracket, _predicted(plan, a, true_g))
    out = Verification(runs, true_g, counts)
    with tempfile.TemporaryDirectory(prefix="tiltlab-plan-verify-", dir=work) as tmp:
        for seed in range(runs):
            if progress is not None:
                progress(seed)
            res = session.start(procedure_file, out=str(Path(tmp) / f"seed{seed}"), seed=seed, force_sim=True,
                                reports=False, proc=proc, station=station)
            if res.status != "completed":
                out.failures.append((seed, f"{res.status}: {res.reason}"))
                continue
            _, _, an, _ = analyse_run(res.run_dir, cache=False)
            for a, c in counts.items():
                groups = [g for g in an.groups if a in g.axes]
                for rc, g in zip(c.rungs, groups):
                    v = g.per_axis[a].verdict
                    rc.resolved += v == "resolved"
                    rc.failed += v in ("unresolved", "mixed")
                r = an.resolution.get(a)
                if r is not None:
                    c.brackets.append((r.lower_g, r.upper_g))
                    c.bracketed += bool(r.lower_g is not None and r.upper_g is not None
                                        and r.lower_g < true_g <= r.upper_g)
                for m in an.measurements:
                    ar = m.results.get(a)
                    if (ar is not None and a in m.planned.axes and ar.expected_g is not None
                            and abs(ar.expected_g) <= SMALL * true_g * (1 + 1e-9) and ar.verdict == "resolved"):
                        c.small_resolved += 1
    return out


def binomial_sigma(p: float, n: int) -> float:
    return math.sqrt(max(p * (1.0 - p), 0.0) / n) if n else math.inf


def verification_lines(v: Verification) -> list[str]:
    """The observed frequencies beside the predicted ones, per axis and rung, with the binomial σ."""
    n = v.runs - len(v.failures)
    lines = [f"verified on the simulation: {n} runs (seeds 0-{v.runs - 1}), the simulated triad's resolution "
             f"{v.true_g * 1e6:.4g} µg"]
    for seed, why in v.failures:
        lines.append(f"  seed {seed}: {why}")
    for a, c in v.axes.items():
        lines.append(f"{a} axis   rung (µg)   P(resolved) predicted  observed   P(failed) predicted  observed")
        for r in c.rungs:
            lines.append(f"        {r.expected_g * 1e6:>9.4g}   {r.predicted_resolved:>21.4f}  {r.resolved / max(n, 1):>8.3f}"
                         f"   {r.predicted_failed:>19.4f}  {r.failed / max(n, 1):>8.3f}")
        s = binomial_sigma(c.predicted_bracket, n)
        lines.append(f"        bracket contains r: predicted {c.predicted_bracket:.4f}, observed {c.bracketed}/{n} "
                     f"= {c.bracketed / max(n, 1):.3f} (binomial σ {s:.3f}); steps ≤ {SMALL:g} r called resolved: "
                     f"{c.small_resolved}")
    return lines
