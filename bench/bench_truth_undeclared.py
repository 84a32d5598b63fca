"""Truth when the station's noise model is incomplete: 20 seeds per case on 10 ug triads.

The stations declare only their white density (tests/data/stations/*-white.yaml) while the sensor
has a Gauss–Markov drift (2 ug, 600 s), a random walk (0.12 ug/sqrt(s)) or a thermal ramp (5 ug/degC
at 10 degC/h); drift-gm declares its drift (the model complete, as a check that nothing changed
there). Each case runs the staircase of 0.5, 0.8, 1.25 and 2 r with five first-step repeats
(`approach: true`): in the before-after design with 60 s dwells, in before-after-back with 20 s dwells,
and with no design named (the station's default, docs/dsl.md: before-after-back on the white-only
stations, before-after on drift-gm) with 60 s dwells. Prints per case how many steps of 0.8 r or less were called resolved (must be 0), in how
many seeds the bracket contains r (must be >= 19 of 20 wherever a bracket forms; a seed without one is
counted apart), how many brackets exclude r (must be 0), the RMS of (observed − true)/sigma (must be
<= 1.5), how often the repeats' scatter rejected sigma (reports/analysis/sigma/repeats.py) and the ramp
was found (reports/analysis/sigma/ramp.py), and which of W462/W463 the dry run gives the case. Then the undithered quantised output (tests/data/stations/
quantised.yaml: LSB 5 ug, 1 ug of noise per sample, r = 7 ug): one seed per starting pose, the poses
spread over one LSB; no bracket may exclude r; and the design W466 proposes, the repeats' starts spread
over one LSB (truth-quantised-spread.yaml): the bracket contains r in at least 19 of 20 seeds. Between them, σ tested by null differences alone
(truth-null-pairs.yaml). The truth is the noise-free twin run (testing/truth.py).

    python bench/bench_truth_undeclared.py [--seeds 20] [--case NAME ...] [--no-quantised]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from tiltlab.engine.app.check import check_file
from tiltlab.testing.truth import truth_figures

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"

CASES = {  # name: (procedure, station)
    "gm-white-before-after": ("truth-repeats-before-after", "drift-gm-white"),
    "rw-white-before-after": ("truth-repeats-before-after", "drift-rw-white"),
    "thermal-white-before-after": ("truth-repeats-before-after", "thermal-white"),
    "gm-declared-before-after": ("truth-repeats-before-after", "drift-gm"),
    "gm-white-default": ("truth-repeats-default", "drift-gm-white"),
    "rw-white-default": ("truth-repeats-default", "drift-rw-white"),
    "thermal-white-default": ("truth-repeats-default", "thermal-white"),
    "gm-declared-default": ("truth-repeats-default", "drift-gm"),
    "gm-white-back": ("truth-repeats-back", "drift-gm-white"),
    "rw-white-back": ("truth-repeats-back", "drift-rw-white"),
    "thermal-white-back": ("truth-repeats-back", "thermal-white"),
    "gm-declared-back": ("truth-repeats-back", "drift-gm"),
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--case", action="append", choices=sorted(CASES), help="only these cases (default: all)")
    ap.add_argument("--no-quantised", action="store_true", help="skip the quantised-output case")
    args = ap.parse_args()
    ok = True
    for name in args.case or list(CASES):
        procedure, station = CASES[name]
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as work:
            f = truth_figures(DATA / "procedures" / f"{procedure}.yaml", DATA / "stations" / f"{station}.yaml",
                              range(args.seeds), work)
        n = len(f.seeds)
        formed = [s for s in f.seeds if s.lower_g is not None and s.upper_g is not None]
        excluded = [s for s in formed if not s.brackets]
        print(f"{name} ({procedure} on {station}): {n} seeds, {time.perf_counter() - t0:.0f} s wall")
        print(f"  steps <= 0.8 r called resolved: {f.resolved_small} (must be 0)")
        print(f"  bracket contains r = {f.r_g * 1e6:g} ug: {f.bracketed} of {n}; no bracket formed: {n - len(formed)}; "
              f"bracket excludes r: {len(excluded)} (must be 0)")
        print(f"  RMS of (observed - true)/sigma: {f.rms_z:.2f} (must be <= 1.5)")
        zw = [z for s in f.seeds for z in s.z_windows]
        if zw:
            print(f"  the same with the windows' sigma alone: {math.sqrt(sum(z * z for z in zw) / len(zw)):.2f}")
        print(f"  the repeats' scatter rejected sigma in {sum(s.sigma_rejected for s in f.seeds)} of {n} seeds; "
              f"a linear drift was found in {sum(s.ramp_found for s in f.seeds)}")
        lows = sorted({round(s.lower_g * 1e6, 3) for s in f.seeds if s.lower_g})
        ups = sorted({round(s.upper_g * 1e6, 3) for s in f.seeds if s.upper_g})
        print(f"  brackets: lower in {lows} ug, upper in {ups} ug")
        checked = check_file(str(DATA / "procedures" / f"{procedure}.yaml"), str(DATA / "stations" / f"{station}.yaml"))
        warned = sorted({d.code for d in checked.diagnostics if d.code in ("W462", "W463")})
        print(f"  the dry run warns: {', '.join(warned) or 'neither W462 nor W463'}")
        ok &= f.resolved_small == 0 and not excluded and f.rms_z <= 1.5
    if not args.case:
        ok &= null_differences(args.seeds)
    if not args.no_quantised:
        ok &= quantised(args.seeds)
    return 0 if ok else 1


def null_differences(n: int) -> bool:
    """truth-null-pairs.yaml: repeats without `approach`, so σ is tested by null differences alone
    (19, reports/analysis/sigma/repeats.py). Its repeats are continuations on the dead band, which really
    pass small steps: only σ's truth is asked of it (RMS of z <= 1.5)."""
    ok = True
    for station in ("drift-gm-white", "drift-rw-white", "thermal-white", "drift-gm"):
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as work:
            f = truth_figures(DATA / "procedures" / "truth-null-pairs.yaml", DATA / "stations" / f"{station}.yaml",
                              range(n), work)
        zw = [z for s in f.seeds for z in s.z_windows]
        rms_w = math.sqrt(sum(z * z for z in zw) / len(zw)) if zw else float("nan")
        print(f"null differences (truth-null-pairs on {station}): {n} seeds, {time.perf_counter() - t0:.0f} s wall")
        print(f"  RMS of (observed - true)/sigma: {f.rms_z:.2f} (must be <= 1.5); with the windows' sigma alone "
              f"{rms_w:.2f}; sigma rejected in {sum(s.sigma_rejected for s in f.seeds)} of {n} seeds")
        ok &= f.rms_z <= 1.5
    return ok


def quantised(n: int) -> bool:
    """One seed per starting pose, the poses spread over one 5 ug LSB (1 urad of inner moves x by 1 ug):
    the plain staircase (truth-quantised.yaml: every step `quantised`, no bracket may exclude r), then
    the design W466 proposes (truth-quantised-spread.yaml: each step's five first-step repeats start
    at points spread over one LSB and are judged on their mean; the bracket must contain r in at least
    19 of 20 seeds and never exclude it)."""
    ok = True
    station = DATA / "stations" / "quantised.yaml"
    for name in ("truth-quantised", "truth-quantised-spread"):
        t0 = time.perf_counter()
        text = (DATA / "procedures" / f"{name}.yaml").read_text(encoding="utf-8")
        excluded, formed, contains, brackets = 0, 0, 0, set()
        with tempfile.TemporaryDirectory() as work:
            for seed in range(n):
                start = 5.0 * seed / n
                proc = Path(work) / f"q{seed}.yaml"
                proc.write_text(text.replace("start: 0 urad", f"start: {start:g} urad").replace(
                    "station: ../stations/quantised.yaml", f"station: {station}"), encoding="utf-8")
                f = truth_figures(proc, station, [seed], Path(work) / f"w{seed}")
                s = f.seeds[0]
                if s.lower_g is not None and s.upper_g is not None:
                    formed += 1
                    excluded += not s.brackets
                    contains += s.brackets
                    brackets.add((round(s.lower_g * 1e6, 3), round(s.upper_g * 1e6, 3)))
        print(f"quantised ({name} on quantised, starts over one LSB): {n} seeds, {time.perf_counter() - t0:.0f} s wall")
        print(f"  brackets formed: {formed}; contain r = 7 ug: {contains}; exclude r: {excluded} (must be 0); "
              f"brackets (ug): {sorted(brackets)}")
        ok &= excluded == 0
        if name.endswith("spread"):
            print(f"  the spread design brackets r in {contains} of {n} seeds (must be >= {n - n // 20})")
            ok &= contains >= n - n // 20
    return ok


if __name__ == "__main__":
    sys.exit(main())
