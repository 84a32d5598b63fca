"""A station's `imu.noise` section: the noise model that `tiltlab check` and the reports share.

```yaml
imu:
  noise:
    density: 2 ug/sqrt(Hz)            # white noise (the simulator generates it)
    bias_instability: 0.05 ug         # optional terms of the fitted model (engine/model/noise.py)
    random_walk: 0.004 ug/sqrt(s)
    quantisation: 0 ug*s
    gauss_markov: {sigma: 0.5 ug, tau: 1800 s}
    date: 2026-12-15                  # when the model was measured
    source: "noise-allan run, seed 0" # free text: where it comes from
    from: noise/paper.json            # or: a noise result (result.json of a noise-allan run), per axis
```

`from:` (relative to the station file) reads `noise.<axis>` of a result.json (docs/results.md) and
takes its fitted density, bias instability, random walk, quantisation and Gauss–Markov drift per axis; its run's start
date dates the model unless `date:` is given. Inline terms apply to every axis and are replaced by
the file's where it has them. Only `density` drives the simulator; the other terms describe the
sensor for the σ of a difference (the simulator's own drift is `imu.sim.drift`).
"""

from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError
from tiltlab.engine.lang.signals import AXES
from tiltlab.engine.model.noise import NoiseModel

KEYS = ("density", "bias_instability", "random_walk", "quantisation", "gauss_markov", "date", "source", "from")
RANDOM_WALK = (Fraction(1), Fraction(-5, 2), Fraction(0), Fraction(0))  # (m/s²)/√s
QUANTISATION = (Fraction(1), Fraction(-1), Fraction(0), Fraction(0))  # (m/s²)·s
G = u.STANDARD_GRAVITY


def read_noise(noise, station_file: str, noise_from: str | None = None) -> tuple[NoiseModel, dict[str, NoiseModel]]:
    """(the section's own model, the model of each axis) from a `Settings` of `imu.noise` (marks every
    key it knows as used). Each axis's model is the section's own, the very record, unless `from:`
    gives the axis a fit. `noise_from`: the file to read for `from:` instead of the one it names (a
    run folder's copy)."""
    density_si = noise.quantity("density", u.ACCEL_DENSITY, "0 ug/sqrt(Hz)")
    density = density_si / G
    bias = noise.quantity("bias_instability", u.ACCELERATION, "0 g") / G
    rw = noise.quantity("random_walk", RANDOM_WALK, "0 ug/sqrt(s)") / G
    q = noise.quantity("quantisation", QUANTISATION, "0 ug*s") / G
    gm_sigma = gm_tau = 0.0
    if noise.has("gauss_markov"):
        gm = noise.section("gauss_markov")
        gm_sigma = gm.quantity("sigma", u.ACCELERATION, required=True) / G
        gm_tau = gm.quantity("tau", u.TIME, required=True)
        gm.done()
        if gm_tau <= 0:
            raise gm.error("tau", "E206", f"{gm.where}.tau must be positive")
    for key, v in (("density", density), ("bias_instability", bias), ("random_walk", rw), ("quantisation", q)):
        if v < 0 or not math.isfinite(v):
            raise noise.error(key, "E206", f"{noise.where}.{key} must be a finite value, not negative")
    if gm_sigma < 0:
        raise noise.error("gauss_markov", "E206", f"{noise.where}.gauss_markov.sigma must not be negative")
    date = noise.raw("date")
    date = None if date is None else str(date)
    source = noise.raw("source")
    source = None if source is None else str(source)
    base = NoiseModel(density=density, bias_instability=bias, random_walk=rw, quantisation=q,
                      gm_sigma=gm_sigma, gm_tau=gm_tau, date=date, source=source)
    models = {a: base for a in AXES}
    ref = noise.raw("from")
    if ref is not None:
        models = _from_result(noise, str(ref), station_file, base, noise_from)
    noise.within("density", density_si, "noise.density")
    return base, models


def from_path(ref: str, station_file: str) -> Path:
    """Where `imu.noise.from: REF` of the station file `station_file` points."""
    return Path(station_file).parent / ref


def _from_result(noise, ref: str, station_file: str, base: NoiseModel, noise_from: str | None = None) -> dict[str, NoiseModel]:
    path = Path(noise_from) if noise_from is not None else from_path(ref, station_file)
    try:
        import json  # start-up: only for a station whose noise comes `from:` a result file

        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise DiagnosticError(Diagnostic.at(noise.loc_of("from"), "error", "E210",
                                            f"{noise.where}.from: cannot read the noise result {str(path)!r} ({e})",
                                            "give the result.json of a noise-allan run, relative to the station file"))
    per_axis = data.get("noise") if isinstance(data, dict) else None
    if not isinstance(per_axis, dict) or not per_axis:
        raise DiagnosticError(Diagnostic.at(noise.loc_of("from"), "error", "E210",
                                            f"{noise.where}.from: {str(path)!r} has no `noise` section",
                                            "run procedures/noise-allan.yaml and give its result.json"))
    date = base.date or ((data.get("header") or {}).get("start_wall") or "")[:10] or None
    models = {}
    for a in AXES:
        fit = per_axis.get(a)
        if not isinstance(fit, dict):
            models[a] = base
            continue

        def val(key, default):
            v = fit.get(key)
            return float(v) if isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 else default
        models[a] = NoiseModel(density=val("white_density_g_rtHz", base.density),
                               bias_instability=val("bias_instability_g", base.bias_instability),
                               random_walk=val("random_walk_g_rts", base.random_walk),
                               quantisation=val("quantisation_g_s", base.quantisation),
                               gm_sigma=val("gauss_markov_sigma_g", base.gm_sigma),
                               gm_tau=val("gauss_markov_tau_s", base.gm_tau), date=date,
                               source=base.source or str(ref))
    return models
