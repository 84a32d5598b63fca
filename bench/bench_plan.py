"""`tiltlab plan` on the paper station at 10 µg (issue 30, item 5): the plan's station time against the
shipped procedures/triaxial-resolution.yaml's (3122 s, tiltlab check's estimate) and its expected one
(a sequential test's window at its mean length), the bracket its ladder gives around 10 µg against
(8, 12.5] µg, the predicted p_bracket (the reports' bracket contains the truth) and p_tight (it is that
narrowest bracket) per axis, the observed frequencies of both over a dozen seeds of the station's
simulation (must lie within 0.15 of the predictions), and the steps of 0.8 r or less called resolved
(must be 0). Also the wall time of the planning and of the runs.

    python bench/bench_plan.py [--seeds 12] [--resolution 10ug] [--design auto]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from tiltlab.engine.app.check import check_file
from tiltlab.engine.app.plan.build import Request, make_plan
from tiltlab.engine.app.plan.verify import verify
from tiltlab.engine.lang import units as u

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "procedures" / "stations" / "paper.yaml"
SHIPPED = ROOT / "procedures" / "triaxial-resolution.yaml"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--resolution", default="10ug")
    ap.add_argument("--design", default="auto", choices=["auto", "before-after", "before-after-back"])
    args = ap.parse_args()
    value = u.in_g(u.parse_quantity(args.resolution, u.ACCELERATION))
    ok = True
    with tempfile.TemporaryDirectory() as work:
        out = Path(work) / "plan.yaml"
        t0 = time.perf_counter()
        plan = make_plan(Request(str(PAPER), value, ("x", "y", "z"), design=args.design, out_path=str(out)))
        t_plan = time.perf_counter() - t0
        out.write_text(plan.text, encoding="utf-8")
        shipped = check_file(str(SHIPPED)).duration_s
        checked = check_file(str(out))
        print(f"tiltlab plan --station procedures/stations/paper.yaml --resolution {args.resolution}: "
              f"planned in {t_plan:.1f} s wall, {plan.design}")
        print(f"  station time {checked.duration_s:.0f} s at most (shipped triaxial-resolution.yaml: {shipped:.0f} s; must be <=),"
              f" {checked.expected_duration_s:.0f} s expected (the sequential tests' windows at their mean)"
              f"; tiltlab check: {len(checked.errors)} errors, {len(checked.warnings)} warnings")
        ok &= checked.ok and checked.duration_s <= shipped
        t0 = time.perf_counter()
        v = verify(plan, str(out), args.seeds)
        t_runs = time.perf_counter() - t0
        n = v.runs - len(v.failures)
        print(f"  {n} seeds of the simulation in {t_runs:.1f} s wall (the simulated triad: {v.true_g * 1e6:.4g} µg)")
        for a in ("x", "y", "z"):
            _, rungs = plan.axis_rungs(a)
            es = [abs(r.increments_g[a]) for r in rungs]
            below = max(e for e in es if e < value)
            above = min(e for e in es if e >= value)
            narrow = below >= value / 1.25 * (1 - 1e-9) and above <= value * 1.25 * (1 + 1e-9)
            c = v.axes[a]
            tight = sum(lo is not None and hi is not None and math.isclose(lo, below, rel_tol=1e-6)
                        and math.isclose(hi, above, rel_tol=1e-6) for lo, hi in c.brackets)
            seen = sorted({(round(lo * 1e6, 3) if lo else None, round(hi * 1e6, 3) if hi else None)
                           for lo, hi in c.brackets}, key=str)
            pb, pt = plan.p_bracket(a), plan.p_tight(a)
            print(f"  {a}: ladder's bracket ({below * 1e6:.4g}, {above * 1e6:.4g}] µg (must lie within (8, 12.5]); "
                  f"p_bracket predicted {pb:.4f}, observed {c.bracketed}/{n}; p_tight predicted {pt:.4f}, "
                  f"observed {tight}/{n}; steps <= 0.8 r resolved: {c.small_resolved}")
            print(f"     brackets seen (µg): {seen}")
            ok &= (narrow and pb >= 0.95 and abs(c.bracketed / n - pb) <= 0.15 and abs(tight / n - pt) <= 0.15
                   and c.small_resolved == 0)
    print("all figures within their targets" if ok else "SOME FIGURE MISSES ITS TARGET")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
