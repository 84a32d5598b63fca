"""Truth on simulated tables with known errors (docs/model.md, "The table's errors"): the station
tests/data/stations/table-errors.yaml declares its table's errors (`table.errors`, each term with its
1σ); for each seed a table is drawn from that declaration (every term normal about its declared value
with its σ; the step repeatability the simulator's own draws) and written as `table.sim.errors`, and
tests/data/procedures/table-errors-staircase.yaml is run on it twice:

- on the station itself (10 µg dead band, white noise): the verdicts and the brackets (no step of 0.8 r
  or less resolved, none of 1.25 r or more failed, the bracket contains r), with the errors declared and,
  for comparison, with `table.errors` left out (the verdict then knows only the noise);
- on a perfect linear triad (no dead band, no noise): what it reads of a step is the table's true
  increment, so the spread of (observed − expected) over the seeds is the Monte Carlo spread the
  budget's u(e) must match: the RMS of (observed − expected)/u(e) must lie within 20 % of 1.

    python bench/bench_table_errors.py [--seeds 20] [--repeatability 0.1]

`--repeatability` (arcsec) replaces the station's step repeatability, declared and true alike.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
STATION = ROOT / "tests" / "data" / "stations" / "table-errors.yaml"
PROCEDURE = ROOT / "tests" / "data" / "procedures" / "table-errors-staircase.yaml"
R_G = 10e-6


def arcsec(text: str) -> float:
    value, unit = str(text).split()
    assert unit == "arcsec", text
    return float(value)


def drawn_table(declared: dict, rng) -> dict:
    """`table.sim.errors` drawn from `table.errors`: every value normal about it with its u."""
    out = {"step_repeatability": declared["step_repeatability"]}
    for key, names in (("tilt", ("x", "y")), ("non_orthogonality", ("outer_middle", "middle_inner"))):
        u = arcsec(declared[key]["u"])
        out[key] = {n: f"{arcsec(declared[key][n]) + rng.normal(0, u):.6f} arcsec" for n in names}
    out["angle_error"] = {}
    for frame, hs in declared["angle_error"].items():
        out["angle_error"][frame] = []
        for h in hs:
            a, phase, u = arcsec(h["amplitude"]), math.radians(float(str(h["phase"]).split()[0])), arcsec(h["u"])
            s, c = a * math.cos(phase) + rng.normal(0, u), a * math.sin(phase) + rng.normal(0, u)
            out["angle_error"][frame].append({"harmonic": h["harmonic"], "amplitude": f"{math.hypot(s, c):.6f} arcsec",
                                              "phase": f"{math.degrees(math.atan2(c, s)):.6f} deg"})
    return out


def station_file(base: dict, sim_errors: dict, work: Path, name: str, *, linear: bool, declared: bool) -> Path:
    data = yaml.safe_load(yaml.safe_dump(base))
    data["table"]["sim"]["errors"] = sim_errors
    if not declared:
        del data["table"]["errors"]
    if linear:
        data["imu"]["resolution"] = "0 ug"
        data["imu"]["noise"] = {"density": "0 ug/sqrt(Hz)"}
        data["imu"]["sim"] = {"breakaway_rate": "1 deg/s"}
    path = work / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def analysed(station: Path, seed: int, out: Path):
    from tiltlab.engine.app import session
    from tiltlab.reports.analysis.run import analyse_run

    out.mkdir(parents=True, exist_ok=True)
    res = session.start(str(PROCEDURE), station_opt=str(station), out=str(out), seed=seed, reports=False)
    run_dir = Path(res.run_dir) if hasattr(res, "run_dir") else next(out.iterdir())
    return analyse_run(run_dir, cache=False)[2]


def wrong(an) -> list[str]:
    """What is wrong about an analysis against the configured r."""
    out = []
    res = an.resolution["x"]
    if res.brackets_true is False or (res.lower_g is not None and res.lower_g >= R_G) or (
            res.upper_g is not None and res.upper_g < R_G):
        out.append("bracket misses r")
    for m in an.measurements:
        a = m.results["x"]
        if abs(a.expected_g) <= 0.8 * R_G and a.verdict == "resolved":
            out.append(f"#{m.planned.id} resolved at {abs(a.expected_g) * 1e6:.3g} ug")
        if abs(a.expected_g) >= 1.25 * R_G and a.verdict == "unresolved":
            out.append(f"#{m.planned.id} unresolved at {abs(a.expected_g) * 1e6:.3g} ug")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--repeatability", type=float, default=None, help="arcsec, declared and true (default: the station's)")
    args = ap.parse_args()
    import numpy as np

    base = yaml.safe_load(STATION.read_text(encoding="utf-8"))
    if args.repeatability is not None:
        base["table"]["errors"]["step_repeatability"] = f"{args.repeatability} arcsec"
    t0 = time.perf_counter()
    z, u_e, rel = [], [], []
    counts = {True: [0, 0, 0], False: [0, 0, 0]}  # declared -> [seeds with anything wrong, two-sided brackets, inconclusive]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for seed in range(args.seeds):
            rng = np.random.default_rng(1000 + seed)
            truth = drawn_table(base["table"]["errors"], rng)
            lin = analysed(station_file(base, truth, work, f"lin{seed}", linear=True, declared=True), seed,
                           work / f"lin{seed}")
            for m in lin.measurements:
                a = m.results["x"]
                z.append((a.difference_g - a.expected_g) / a.expected_sigma_g)
                u_e.append(a.expected_sigma_g)
                rel.append(a.expected_sigma_g / abs(a.expected_g))
            for declared in (True, False):
                an = analysed(station_file(base, truth, work, f"s{seed}{declared}", linear=False, declared=declared),
                              seed, work / f"s{seed}{declared}")
                c = counts[declared]
                c[0] += bool(wrong(an))
                if declared and wrong(an):
                    print(f"  seed {seed}, declared: {'; '.join(wrong(an))}")
                c[1] += bool(an.resolution["x"].brackets_true)
                c[2] += sum(m.results["x"].verdict == "inconclusive" for m in an.measurements)
    n = args.seeds
    rms = math.sqrt(float(np.mean(np.square(z))))
    print(f"table-errors staircase, {n} seeds ({time.perf_counter() - t0:.0f} s wall)")
    print(f"  budget u(e): {min(u_e) * 1e6:.3g} to {max(u_e) * 1e6:.3g} ug ({min(rel) * 100:.2g} to {max(rel) * 100:.2g} % "
          "of the expected increment), dominant term step_repeatability")
    print(f"  RMS of (observed - expected)/u(e) on the linear triad over {len(z)} steps: {rms:.3f} "
          f"(the budget's sigma is {abs(1 / rms - 1) * 100:.1f} % from the Monte Carlo spread; must be within 20 %)")
    for declared in (True, False):
        wrong_seeds, two_sided, inconclusive = counts[declared]
        print(f"  {'declared' if declared else 'undeclared'}: seeds with a wrong verdict or bracket: {wrong_seeds} of {n}"
              f"{' (must be 0)' if declared else ''}; two-sided brackets containing r: {two_sided}; "
              f"inconclusive steps: {inconclusive}")
    ok = abs(rms - 1.0) <= 0.2 and counts[True][0] == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
