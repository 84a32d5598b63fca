"""The calibration's truth and speed figures: spread over seeds against the reported σ, fit and check time.

    python bench/bench_calibration.py [SEEDS] [RUNS] [--table]

On the paper station's 24-position tumble (procedures/calibration-tumble.yaml's scheme), with known bias
(tens of µg), scale factor (hundreds of ppm), misalignment (arcseconds) and K2 (tens of µg/g²) and
N = 2 µg/√Hz over a 60 s dwell, per-position means are drawn from the noise model SEEDS times (default
2000; the test suite does 200). For every parameter it prints the empirical spread of the estimates over
the σ the fit reports (1 within ±15 % is the issue's criterion), the largest |estimate − truth|/σ, and
then the time of one fit and of `tiltlab check` on the shipped procedure (best and median of repeats:
the machine is shared). With RUNS > 0 (default 0) it also runs the 24-position tumble end to end RUNS
times on the simulated paper station with K2 and without drift (10 s dwells: runtime, samples.rec,
reports; ~2 s of wall time a run) and prints the same spread against σ for the whole chain. With
--table it does the first part for the fit with the table's errors (engine/model/calibration_table.py):
means from the exact chain of a table with 20/−10 arcsec tilt and 15/−8 arcsec non-orthogonality on
the tumble and its twin with the outer frame turned 90° (48 positions, 19 unknowns), and the time of
one joint fit and of its check.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from bench_model import timed  # run as `python bench/…`: bench/ is on sys.path

from tiltlab.engine.core.check import checker
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.model import calibration_fit as cal
from tiltlab.engine.model import calibration_table as ct
from tiltlab.engine.model import orientation_schemes as schemes
from tiltlab.engine.model.station import load_station

ARCSEC = math.pi / 180 / 3600
BIAS = np.array([35e-6, -22e-6, 48e-6])
SCALE = np.array([320e-6, -180e-6, 260e-6])
MIS = np.array([[0, 8, -5], [4, 0, 6], [-7, 3, 0]]) * ARCSEC
K2 = np.array([25e-6, -15e-6, 40e-6])
TILT = (20 * ARCSEC, -10 * ARCSEC)
NON_ORTHOGONALITY = (15 * ARCSEC, -8 * ARCSEC)
TABLE_NAMES = ["tilt x", "tilt y", "non-orth om", "non-orth mi"]
NAMES = ["bias x", "bias y", "bias z", "s x", "s y", "s z", "M xy", "M xz", "M yx", "M yz", "M zx", "M zy",
         "K2 x", "K2 y", "K2 z"]


def flat(values: dict) -> np.ndarray:
    return np.array([v for g in ("bias_g", "scale_factor", "misalignment_rad", "k2_per_g") for v in values[g].values()],
                    dtype=float)


def main(seeds: int) -> None:
    station = load_station("procedures/stations/paper.yaml")
    geom = station.geometry
    a = np.array([schemes.reading(geom, schemes.solve_up(geom, d)) for d in schemes.tumble_directions(24)])
    sigma = cal.mean_sigma(2e-6, 200.0, 60 * 200 + 1)
    y0 = BIAS + a @ (np.diag(1 + SCALE) @ (np.eye(3) + MIS)).T + K2 * a ** 2
    truth = np.concatenate([BIAS, SCALE, [MIS[0, 1], MIS[0, 2], MIS[1, 0], MIS[1, 2], MIS[2, 0], MIS[2, 1]], K2])
    rng = np.random.default_rng(1)
    est, sig = [], []
    for _ in range(seeds):
        f = cal.fit(a, y0 + sigma * rng.standard_normal(a.shape), sigma)
        est.append(flat(f.values_json()))
        sig.append(flat(f.sigma))
    est, sig = np.array(est), np.array(sig)
    ratio = est.std(axis=0, ddof=1) / sig.mean(axis=0)
    worst = np.max(np.abs(est - truth) / sig, axis=0)
    print(f"24-position tumble, {seeds} seeds, σ of a position's mean {sigma:.3e} g")
    print(f"{'parameter':<10} {'σ reported':>12} {'spread/σ':>9} {'max |err|/σ':>12}")
    for n, s, r, w in zip(NAMES, sig.mean(axis=0), ratio, worst):
        print(f"{n:<10} {s:12.3e} {r:9.3f} {w:12.2f}")
    print(f"spread/σ over all parameters: {ratio.min():.3f} … {ratio.max():.3f} (criterion: within 0.85 … 1.15)")
    best, med = timed(lambda: cal.fit(a, y0, sigma), 200)
    print(f"one fit (24 positions, 15 parameters): best {best * 1e3:.3f} ms, median {med * 1e3:.3f} ms")
    proc = dsl.load_procedure("procedures/calibration-tumble.yaml")
    best, med = timed(lambda: checker.check(proc, station), 10)
    print(f"check of procedures/calibration-tumble.yaml (24 poses solved, design, σ): best {best * 1e3:.1f} ms, "
          f"median {med * 1e3:.1f} ms")


def end_to_end(runs: int) -> None:
    import tempfile
    from pathlib import Path

    from tiltlab.drivers.clock import VirtualClock
    from tiltlab.drivers.sim.imu import ImuSimParams, SimImu
    from tiltlab.drivers.sim.table import SimTurntable
    from tiltlab.engine.app import session
    from tiltlab.reports.render.write import write_all

    tmp = Path(tempfile.mkdtemp(prefix="bench-cal-"))
    text = Path("procedures/stations/paper.yaml").read_text(encoding="utf-8")
    for old, new in (("    drift: {model: gauss-markov, sigma: 0.5 ug, tau: 1800 s}\n", ""),
                     ("    bias_tc: {x: 2 ug/degC, y: -1.5 ug/degC, z: 3 ug/degC}\n",
                      "    k2: {x: 25 ug/g^2, y: -15 ug/g^2, z: 40 ug/g^2}\n")):
        assert old in text
        text = text.replace(old, new)
    (tmp / "truth.yaml").write_text(text, encoding="utf-8")
    proc_path = tmp / "tumble.yaml"
    proc_path.write_text(f"tiltlab: 1\nprocedure: tumble\nstation: {tmp / 'truth.yaml'}\n"
                         "params: {dwell: 10 s, settle: 2 s}\nsteps:\n  - start imu\n  - calibrate: tumble 24\n",
                         encoding="utf-8")
    proc, station = session.load(str(proc_path), None)
    p = ImuSimParams.from_station(station)
    m = p.misalignment
    truth = np.concatenate([p.bias, p.scale_factor, [m[0, 1], m[0, 2], m[1, 0], m[1, 2], m[2, 0], m[2, 1]], p.k2])
    est, sig, chi2 = [], [], []
    t0 = time.perf_counter()
    for seed in range(runs):
        clock = VirtualClock(0.0)
        table = SimTurntable(station, clock, seed=seed)
        imu = SimImu(station, table, clock, seed=seed)
        out = tmp / f"runs-{seed}"
        session.start(str(proc_path), out=out, reports=False, proc=proc, station=station, drivers=(table, imu, clock),
                      seed=seed)
        c = write_all(next(out.iterdir()), formats=("json",))["calibration"]
        est.append(flat(c))
        sig.append(flat(c["sigma"]))
        chi2.append(c["chi2"] / c["dof"])
    est, sig = np.array(est), np.array(sig)
    ratio = est.std(axis=0, ddof=1) / sig.mean(axis=0)
    worst = np.max(np.abs(est - truth) / sig, axis=0)
    print(f"\nend to end on the simulator: {runs} runs of tumble 24 (10 s dwells), "
          f"{(time.perf_counter() - t0) / runs:.2f} s of wall time a run, mean χ²/dof {np.mean(chi2):.3f}")
    print(f"{'parameter':<10} {'σ reported':>12} {'spread/σ':>9} {'max |err|/σ':>12}")
    for n, s_, r, w in zip(NAMES, sig.mean(axis=0), ratio, worst):
        print(f"{n:<10} {s_:12.3e} {r:9.3f} {w:12.2f}")


def with_table(seeds: int) -> None:
    from dataclasses import replace

    from tiltlab.engine.model.gimbal import reading
    from tiltlab.engine.model.table_errors.model import TableErrors

    station = load_station("procedures/stations/paper.yaml")
    geom = station.geometry
    poses, near = [], None
    for d in schemes.tumble_directions(24):
        near = schemes.solve_up(geom, d, near=near)
        poses.append(near)
    poses = np.array(poses)
    twin = poses.copy()
    twin[:, 0] += math.pi / 2
    poses = np.vstack([poses, twin])
    groups = cal.GROUPS + ct.TABLE_GROUPS
    sigma = cal.mean_sigma(2e-6, 200.0, 60 * 200 + 1)
    a = reading(replace(geom, errors=TableErrors(tilt_rad=TILT, non_orthogonality_rad=NON_ORTHOGONALITY)), poses)
    y0 = BIAS + a @ (np.diag(1 + SCALE) @ (np.eye(3) + MIS)).T + K2 * a ** 2
    truth = np.concatenate([BIAS, SCALE, [MIS[0, 1], MIS[0, 2], MIS[1, 0], MIS[1, 2], MIS[2, 0], MIS[2, 1]], K2,
                            TILT, NON_ORTHOGONALITY])

    def both(f, key):
        t = f.table if key == "values" else f.table["sigma"]
        unit = f.values_json() if key == "values" else f.sigma
        return np.concatenate([flat(unit), [*t["tilt_rad"].values(), *t["non_orthogonality_rad"].values()]])

    rng = np.random.default_rng(1)
    est, sig = [], []
    for _ in range(seeds):
        f = ct.fit_with_table(geom, poses, y0 + sigma * rng.standard_normal(y0.shape), sigma, groups)
        est.append(both(f, "values"))
        sig.append(both(f, "sigma"))
    est, sig = np.array(est), np.array(sig)
    ratio = est.std(axis=0, ddof=1) / sig.mean(axis=0)
    worst = np.max(np.abs(est - truth) / sig, axis=0)
    print(f"\nwith the table's errors: the tumble and its outer-turned twin (48 positions, 19 unknowns), {seeds} seeds")
    print(f"{'parameter':<12} {'σ reported':>12} {'spread/σ':>9} {'max |err|/σ':>12}")
    for n, s_, r, w in zip(NAMES + TABLE_NAMES, sig.mean(axis=0), ratio, worst):
        print(f"{n:<12} {s_:12.3e} {r:9.3f} {w:12.2f}")
    print(f"spread/σ over all parameters: {ratio.min():.3f} … {ratio.max():.3f}")
    best, med = timed(lambda: ct.fit_with_table(geom, poses, y0, sigma, groups), 20)
    print(f"one joint fit (48 positions, 19 parameters): best {best * 1e3:.1f} ms, median {med * 1e3:.1f} ms")
    best, med = timed(lambda: ct.identify_with_table(geom, poses[:24], sigma, groups), 10)
    print(f"the check's joint analysis of tumble 24 (aliased, with the separating turn searched): best "
          f"{best * 1e3:.1f} ms, median {med * 1e3:.1f} ms")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seeds", nargs="?", type=int, default=2000, help="noise draws of the spread (default 2000)")
    ap.add_argument("runs", nargs="?", type=int, default=0, help="end-to-end tumbles on the simulator (default 0)")
    ap.add_argument("--table", action="store_true", help="also the fit with the table's tilt and non-orthogonality")
    a = ap.parse_args()
    main(a.seeds)
    if a.runs > 0:
        end_to_end(a.runs)
    if a.table:
        with_table(a.seeds)
