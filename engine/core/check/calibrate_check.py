"""What `tiltlab check` does with a `calibrate:` statement (docs/checking.md E470-E473, W471-W473).

The interpreter (engine/core/calibrate.py) expands the positions exactly as the run will
(engine/model/calibration_positions.py) and hands them to the checker's `calibration` primitive (`planned` here). It
knows the inputs a at each, hence the design matrix of the model on the station's chain and mounting
(engine/model/calibration_fit.py). It then

- errors (E470) when the design is rank-deficient for the parameter groups asked for, naming the
  parameters the positions leave undetermined;
- warns (W471) when it is poorly conditioned;
- with the table's groups in `fit:` (table_tilt, table_non_orthogonality), analyses the joint design
  of the unit's and the table's parameters (engine/model/calibration_table.py): errors (E472) when a
  table parameter aliases exactly with another, warns (W473) when their correlation exceeds
  ALIAS_CORRELATION, each naming both and the turn of one frame that would separate them;
- predicts each parameter's σ from the station's noise model and the dwell (the covariance the fit
  will report on data that follow the noise model), shown beside the measurement tables;
- estimates the time: the interpreter's moves and settles, and a dwell per position (`window`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tiltlab.engine.core.calibrate import scheme_text
from tiltlab.engine.lang import expressions as ex
from tiltlab.engine.lang.calibrate_block import TABLE_GROUPS
from tiltlab.engine.model.calibration_fit import POOR_CONDITION, identify
from tiltlab.engine.model.calibration_table import ALIAS_CORRELATION, identify_with_table
from tiltlab.engine.model.calibration_positions import predicted_sigma
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.orientation_schemes import inputs


@dataclass
class CalibrationPlan:
    """One `calibrate:` as the check sees it; `to_json()` is in `tiltlab check --format json`."""

    step: int
    line: int
    scheme: str
    fit: tuple[str, ...]
    positions: list[dict]
    dwell_s: float
    settle_s: float
    sigma_position_g: dict  # {x, y, z}: σ of one position's mean (0: the station gives no noise model)
    rank: tuple[int, int, int]
    needed: tuple[int, int, int]
    condition: tuple[float, float, float]
    unidentified: tuple[str, ...]
    predicted_sigma: dict = field(default_factory=dict)
    dof: int = 0
    t_s: float = 0.0
    duration_s: float = 0.0
    table: dict | None = None  # the joint design with the table's groups (TableIdentifiability.to_json)

    def to_json(self) -> dict:
        return {"step": self.step, "line": self.line, "scheme": self.scheme, "fit": list(self.fit),
                "positions": self.positions, "dwell_s": self.dwell_s, "settle_s": self.settle_s,
                "sigma_position_g": self.sigma_position_g, "rank": list(self.rank), "parameters": list(self.needed),
                "condition": [c if math.isfinite(c) else None for c in self.condition],
                "unidentified": list(self.unidentified), "predicted_sigma": self.predicted_sigma, "dof": self.dof,
                "t_s": self.t_s, "duration_s": self.duration_s, "table": self.table}


def planned(c, spec) -> None:
    """The checker's `calibration` primitive: E473, the design's rank and condition (E470, W471, W472)
    and the predicted σ, recorded for `tiltlab check`'s table. `c` is the checker (engine/core/check/checker.py)."""
    s = spec.stmt
    plans = getattr(c, "calibrations", None)
    if plans is None:
        plans = c.calibrations = []
    if plans:
        raise ex.EvalError(s.loc, "E473", f"a procedure calibrates once; line {plans[0].line} calibrates already",
                           "one `calibrate:` per procedure (its result is result.json's `calibration`)")
    c.still_moving(s.loc, "calibrate")
    positions = spec.positions
    sigma = predicted_sigma(c.station, spec.dwell)
    a = inputs(c.geom, positions)
    known = bool(np.all(sigma > 0))
    idf = identify(a, np.tile(sigma if known else np.ones(3), (len(positions), 1)), s.fit)
    rows = []
    for p, ai in zip(positions, a):
        rows.append({"label": p.label, "pose_deg": {f: math.degrees(float(p.pose[k])) for k, f in enumerate(FRAMES)},
                     "input_g": {x: float(ai[i]) for i, x in enumerate("xyz")}})
    joint = None
    if any(g in TABLE_GROUPS for g in s.fit):
        joint = identify_with_table(c.geom, np.array([p.pose for p in positions]),
                                    np.tile(sigma if known else np.ones(3), (len(positions), 1)), s.fit)
    plans.append(CalibrationPlan(
        step=c.step.index if c.step else 0, line=s.loc.line, scheme=scheme_text(s), fit=s.fit, positions=rows,
        dwell_s=spec.dwell, settle_s=spec.settle, sigma_position_g={x: float(v) for x, v in zip("xyz", sigma)},
        rank=idf.rank, needed=idf.needed, condition=idf.condition, unidentified=idf.unidentified,
        # with the table's terms the unit's σ are the joint design's (wider where they correlate)
        predicted_sigma=(joint.unit_sigma if joint else idf.sigma) if known else {},
        dof=idf.dof - (joint.parameters - sum(idf.needed) if joint else 0), t_s=c.clock.t,
        table=(joint.to_json() if known else {**joint.to_json(), "predicted_sigma": {}}) if joint else None))
    where = s.scheme_loc or s.loc
    if idf.deficient:
        lost = ", ".join(idf.unidentified) or "a combination of parameters"
        c.add(where, "error", "E470",
              f"calibrate {scheme_text(s)}: the {len(positions)} positions cannot identify {lost} "
              f"(rank {sum(idf.rank)} of {sum(idf.needed)} parameters for fit [{', '.join(s.fit)}])",
              "add positions that give these inputs (e.g. `tumble 24`), or leave the group out of `fit:`")
        return
    if joint is not None and _aliases(c, where, s, positions, joint):
        return
    worst = max([*idf.condition, joint.condition if joint else 0.0])
    if worst > POOR_CONDITION:
        c.add(where, "warning", "W471",
              f"calibrate {scheme_text(s)}: the design is poorly conditioned (condition number {worst:.3g}): "
              "small input errors move the parameters by much more than their σ", "spread the positions "
              "over more directions (e.g. `tumble 24`)")
    if plans[-1].dof == 0:
        c.add(where, "warning", "W472",
              f"calibrate {scheme_text(s)}: as many unknowns as means ({3 * len(positions)}): the fit has no "
              "degrees of freedom, so χ² cannot check the noise model", "add positions")


def _group_of(name: str) -> str:
    return "table_tilt" if name.startswith("tilt_rad.") else "table_non_orthogonality"


def _fix(aliases) -> str:
    """How to separate them: the positions that would, or leaving the table's group out."""
    ways = sorted({a.separated_by for a in aliases if a.separated_by})
    groups = sorted({_group_of(n) for a in aliases for n in (a.first, a.second)
                     if n.startswith(("tilt_rad.", "non_orthogonality_rad."))})
    out = ("add " + " or ".join(ways) + " (list them with `calibrate: positions`), or ") if ways else \
        "no turn of one frame added to these positions separates them: "
    return out + f"leave {' or '.join(groups)} out of `fit:`"


def _aliases(c, where, s, positions, joint) -> bool:
    """E472 for the exact aliases of the joint design (True: stop there), W473 for the near ones."""
    exact = [a for a in joint.aliases if a.correlation is None]
    if exact:
        pairs = "; ".join(f"{a.first} from {a.second}" for a in exact)
        c.add(where, "error", "E472",
              f"calibrate {scheme_text(s)}: the {len(positions)} positions cannot separate {pairs} "
              f"(rank {joint.rank} of {joint.parameters} parameters for fit [{', '.join(s.fit)}])",
              _fix(exact))
        return True
    near = [a for a in joint.aliases if a.correlation is not None]
    if near:
        pairs = "; ".join(f"{a.first} and {a.second} (correlation {a.correlation:+.4f}: each one's σ "
                          f"{1 / math.sqrt(1 - a.correlation ** 2):.0f}x what it would be were the other known)"
                          for a in near)
        c.add(where, "warning", "W473",
              f"calibrate {scheme_text(s)}: the positions barely separate {pairs}; above {ALIAS_CORRELATION:g} "
              "the fit tells them apart only by that much wider σ", _fix(near))
    return False


def window(c, spec, k: int):
    """The checker's `calibration_window` primitive: the dwell on the clock, as a `sample` window."""
    yield from c.sample(spec.stmt, spec.dwell, "calibration")
    plans = getattr(c, "calibrations", [])
    if plans and k == len(spec.positions) - 1:
        plans[-1].duration_s = c.clock.t - plans[-1].t_s


def render_plans(plans) -> list[str]:
    """Text lines for `tiltlab check`'s table: the positions and the predicted σ."""
    lines: list[str] = []
    for p in plans:
        lines.append("")
        lines.append(f"step {p.step}  line {p.line}: calibrate {p.scheme}, fit [{', '.join(p.fit)}], "
                     f"{len(p.positions)} positions, dwell {p.dwell_s:g} s, settle {p.settle_s:g} s")
        for i, row in enumerate(p.positions):
            pose = "  ".join(f"{f} {v:8.3f}°" for f, v in row["pose_deg"].items())
            inp = " ".join(f"{v:+.4f}" for v in row["input_g"].values())
            lines.append(f"  {i + 1:3d} {row['label']:<22} {pose}   a = ({inp}) g")
        cond = ", ".join(f"{x:.3g}" if math.isfinite(x) else "inf" for x in p.condition)
        lines.append(f"  rank {sum(p.rank)} of {sum(p.needed)}   condition (x, y, z) {cond}   dof {p.dof}")
        if p.unidentified:
            lines.append("  not identified: " + ", ".join(p.unidentified))
        if p.predicted_sigma:
            spm = sorted(set(f"{v:.3g}" for v in p.sigma_position_g.values()))
            lines.append(f"  predicted σ (σ of a position's mean {'/'.join(spm)} g):")
            for key, unit, scale in (("bias_g", "ug", 1e6), ("scale_factor", "ppm", 1e6),
                                     ("misalignment_rad", "arcsec", 180 / math.pi * 3600), ("k2_per_g", "ug/g^2", 1e6)):
                vals = p.predicted_sigma.get(key, {})
                parts = [f"{k} {v * scale:.3g}" for k, v in vals.items() if v is not None]
                if parts:
                    lines.append(f"    {key:<17} {', '.join(parts)} {unit}")
        else:
            lines.append("  predicted σ: the station gives no noise model (imu.noise.density)")
        if p.table:
            t = p.table
            cond = f"{t['condition']:.3g}" if t["condition"] is not None else "inf"
            lines.append(f"  with the table's errors: rank {t['rank']} of {t['parameters']}   condition {cond}")
            for key, vals in t["predicted_sigma"].items():
                parts = [f"{k} {v * 180 / math.pi * 3600:.3g}" for k, v in vals.items() if v is not None]
                if parts:
                    lines.append(f"    {key:<21} {', '.join(parts)} arcsec")
            for a in t["aliases"]:
                how = "aliases with" if a["correlation"] is None else f"correlated {a['correlation']:+.4f} with"
                lines.append(f"  {a['first']} {how} {a['second']}")
    return lines


__all__ = ["planned", "window", "CalibrationPlan", "render_plans", "scheme_text"]
