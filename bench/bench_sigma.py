"""One noise model for the dry run and the verdict (issue 10, item 2): for every shipped procedure on
the paper station, the σ that `tiltlab check` predicts for each measurement and measured axis against
the σ the report gives after a simulated run (seed 0). Both come from engine/model/noise.py on the station's
noise model (imu.noise); the check estimates the dead time of the move and settle, the report takes it
from the journal's window times, and takes the windows' own σ instead when it exceeds the model's by
1.5×. Prints the ratio report/check per procedure (must lie within 0.8–1.2) and the windows' σ over the
model's (the cross-check: above 1.5 flags noise or drift beyond the model).

    python bench/bench_sigma.py [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from tiltlab.engine.app import session
from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.reports.analysis.run import analyse_run

ROOT = Path(__file__).resolve().parent.parent


def ratios(path: Path, seed: int, work: Path) -> tuple[list[float], list[float]]:
    proc = dsl.load_procedure(str(path))
    station = checker.resolve_station(proc, None)
    predicted = checker.check(proc, station).measurements
    res = session.start(str(path), out=str(work), seed=seed, reports=False)
    run_dir = Path(res.run_dir) if hasattr(res, "run_dir") else max(work.iterdir(), key=lambda p: p.stat().st_mtime)
    _, _, an, _ = analyse_run(run_dir, cache=False)
    out, cross = [], []
    for m, c in zip(an.measurements, predicted):
        for a in m.planned.axes:
            r = m.results[a]
            if r.sigma_g and c.sigma_axes_g.get(a):
                out.append(r.sigma_g / c.sigma_axes_g[a])
            if r.sigma_windows_g and r.sigma_model_g:
                cross.append(r.sigma_windows_g / r.sigma_model_g)
    return out, cross


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    ok = True
    print(f"{'procedure':28s} {'n':>4s} {'report/check σ':>22s} {'windows/model σ':>22s}")
    for path in sorted((ROOT / "procedures").glob("*.yaml")):
        if path.stem == "noise-allan":
            continue  # a static hold: no difference to predict
        with tempfile.TemporaryDirectory() as work:
            rs, cross = ratios(path, args.seed, Path(work))
        if not rs:
            print(f"{path.stem:28s} {0:4d}  (no σ: the station has no noise model)")
            continue
        good = all(0.8 <= r <= 1.2 for r in rs)
        ok &= good
        print(f"{path.stem:28s} {len(rs):4d} {min(rs):10.3f} – {max(rs):8.3f}  {min(cross):10.3f} – {max(cross):8.3f}"
              + ("" if good else "   OUTSIDE 0.8–1.2"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
