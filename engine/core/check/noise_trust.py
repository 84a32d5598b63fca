"""Whether a procedure's σ can be trusted before the run: the checker's W462 and what its fix costs,
and W463, the before-after design on a station that declares no drift.

The report's σ comes from the station's noise model unless the run's own data test it
(reports/analysis/sigma/repeats.py: the scatter of first-step repeats). A model with only a white term,
undated, or older than `max_age_days` (when one is given) says nothing about a drift the station may have; if then no
measure has first-step repeats, nothing in the run can catch it, and the figures may be false with
nothing saying so. W462 says so and prices the fix: enough first-step repeats (`approach: true`,
`repeat: REPEATS_FOR_SIGMA`) on every measure, in station time from the check's own timeline.
W463: with first-step repeats the report's σ is true whatever the drift, but the before-after
design lets a drift the model does not declare act over two whole windows and the dead time between
them, so the repeats' σ is large and most steps inconclusive (the truth bench,
bench/bench_truth_undeclared.py: a bracket in 5-6 of 20 seeds against 20 of 20 with before-after-back;
docs/decisions.md). A measure that names no design takes before-after-back there
(engine/core/interpreter.py, `design_of`); W463 is for one that asks for before-after.
Pure functions on the checker's Measurement records; engine/core/check/checker.py calls them.
"""

from __future__ import annotations

import datetime as dt

from tiltlab.engine.base.frozen import frozen

# No age limit unless one is asked for (`tiltlab check --noise-age DAYS`): a default limit would turn
# every check of a file against a dated station into a different one as the calendar moves on, with
# nothing in the files changed (docs/decisions.md).
MAX_AGE_DAYS = None

# Repeats per measure the fix proposes: four steps of five give ν = 16 degrees of freedom, which
# widens k = 3 to 3.54 (docs/results.md); fewer leave the Student-t factor large.
REPEATS_FOR_SIGMA = 5

# The in-run test of σ W462 asks for: with ν = 8 the χ² test at the report's 1 % rejects a σ three times
# too small (the undeclared drift) with probability 0.97; with ν = 3 only 0.74.
MIN_DOF = 8


def model_doubts(model, today: dt.date | None, max_age_days: float | None = MAX_AGE_DAYS) -> list[str]:
    """Why a noise model cannot vouch for the station's drift, in words (empty: it can)."""
    out = []
    if model.empty:
        return ["the station declares no noise model"]
    if model.white_only:
        out.append(f"it has a white term only ({model.describe()}): no drift is declared")
    if not model.date:
        out.append("it is undated")
    elif max_age_days is not None and today is not None:
        try:
            when = dt.date.fromisoformat(str(model.date)[:10])
        except ValueError:
            out.append(f"its date {model.date!r} is not a date (YYYY-MM-DD)")
        else:
            age = (today - when).days
            if age > max_age_days:
                out.append(f"it is {age} days old (more than {max_age_days:g})")
    return out


@frozen
class InRunSigma:
    """The run's own test of σ as the check predicts it, for the axis with the fewest degrees of
    freedom: the first-step repeats' ν, the null differences (reports/analysis/sigma/repeats.py) and the
    station time the repeats beyond each measure's first take (null differences take none)."""

    repeats_dof: int = 0
    null_pairs: int = 0
    cost_s: float = 0.0

    @property
    def dof(self) -> int:
        return self.repeats_dof + self.null_pairs

    def to_json(self) -> dict:
        return {"dof": self.dof, "repeats_dof": self.repeats_dof, "null_pairs": self.null_pairs, "cost_s": self.cost_s}

    def text(self) -> str:
        """The check's line for it (engine/cli/check.py)."""
        if not self.dof:
            return "in-run test of σ: none (no first-step repeats, no null differences): σ is the model's or the windows' alone"
        cost = (f"about {duration_words(self.cost_s)} of station time (the repeats beyond each measure's first)"
                if self.cost_s > 0 else "no station time (null differences use windows the run takes anyway)")
        return (f"in-run test of σ: ν = {self.dof} ({self.repeats_dof} from first-step repeats, {self.null_pairs} null "
                f"differences); it costs {cost}")


def repeat_groups(measurements) -> list[list]:
    """The repeats of each measure (and loop iteration), in run order."""
    groups: dict[tuple, list] = {}
    for m in measurements:
        groups.setdefault((m.file, m.planned.line, m.column, m.loop), []).append(m)
    return list(groups.values())


def _null_pair(m0, m1, axis: str) -> bool:
    """Whether m0's after window and m1's before window are a null difference of `axis`: the report's
    rule (reports/analysis/sigma/repeats.py `null_pairs`) on the check's timeline."""
    p0, p1 = m0.planned, m1.planned
    if not (p0.design == p1.design == "before-after" and axis in p0.axes and axis in p1.axes):
        return False
    if any(p1.approach_deg.values()) or abs(m0.dwell_s - m1.dwell_s) > 0.01 * m0.dwell_s:
        return False
    frames = set(p0.pose_deg) | set(p1.pose_deg)
    if any(abs(p0.pose_deg.get(k, 0.0) + p0.move_deg.get(k, 0.0) - p1.pose_deg.get(k, 0.0)) > 1e-9 for k in frames):
        return False
    gap = m1.t_s - (m0.t_s + 2.0 * m0.dwell_s + m0.dead_s)
    return -1e-6 <= gap <= m0.dead_s + 1e-6


def in_run_sigma(measurements) -> InRunSigma:
    """The run's own test of σ (the report's, reports/analysis/sigma/repeats.py) on the axis where it
    has the fewest degrees of freedom."""
    found = []
    for a in sorted({a for m in measurements for a in m.planned.axes}):
        dof, cost = 0, 0.0
        for g in repeat_groups(measurements):
            if len(g) >= 2 and all(a in m.planned.axes and m.planned.history.get(a) == "first-step" for m in g):
                dof += len(g) - 1
                cost += g[-1].t_s - g[0].t_s  # (n − 1) repeats, each with its approach
        nulls = sum(_null_pair(m0, m1, a) for m0, m1 in zip(measurements, measurements[1:]))
        found.append(InRunSigma(dof, nulls, cost))
    return min(found, key=lambda f: f.dof) if found else InRunSigma()


def repeats_cost_s(measurements, repeats: int = REPEATS_FOR_SIGMA, design: str | None = None) -> float:
    """Station time the fix adds, about: per measure, a repeat takes its windows and dead times, and
    `approach` adds an excursion out and back to each (taken as twice the move's dead time where the
    measure has none yet); the measure then has max(repeats, its own) repeats, in `design` where the
    fix sets one (W466's `spread` keeps before-after, so a before-after-back measure gives up its third
    window), else in its own."""
    extra = 0.0
    for m in measurements:
        if m.planned.repeat != 1:
            continue
        excursion = 0.0 if m.planned.approach_deg else 2.0 * m.dead_s
        now = _repeat_s(m, m.planned.design)
        fixed = now if design is None else _repeat_s(m, design)
        extra += max(repeats, m.repeats) * (fixed + excursion) - m.repeats * now
    return extra


def _repeat_s(m, design: str) -> float:
    """One repeat of measurement `m` in `design`: its windows and dead times."""
    back = design == "before-after-back"
    return (3 if back else 2) * m.dwell_s + m.dead_s + (m.back_dead_s if back else 0.0)


def warning(models: dict, measurements, today: dt.date | None, max_age_days: float | None = MAX_AGE_DAYS):
    """(message, hint) of W462, or None when the model vouches for itself or the run tests it."""
    measured = sorted({a for m in measurements for a in m.planned.axes})
    own = in_run_sigma(measurements)
    if not measured or own.dof >= MIN_DOF:
        return None
    doubts = {}
    for a in measured:
        for why in model_doubts(models[a], today, max_age_days):
            doubts.setdefault(why, []).append(a)
    if not doubts:
        return None
    why = "; ".join(f"{text} ({', '.join(axes)})" for text, axes in doubts.items())
    cost = repeats_cost_s(measurements)
    tested = ("no measure has first-step repeats whose scatter would test σ, nor null differences" if not own.dof else
              f"the run's own test of σ has only {own.dof} degrees of freedom (fewer than {MIN_DOF})")
    message = ("the station's noise model cannot vouch for a drift: " + why + "; and " + tested + ", so a drift it "
               "does not declare would make the report's σ too small and its verdicts false, with nothing saying so")
    hint = (f"measure the noise: `repeat: {REPEATS_FOR_SIGMA}` and `approach: true` on the measures (the repeats' "
            f"scatter then tests σ at the measurement's own dwell; about {duration_words(cost)} more station time), "
            "or a dated model measured on this station (procedures/noise-allan.yaml, `imu.noise.from`)")
    return message, hint


def design_warning(models: dict, measurements):
    """(measurement, message, hint) of W463 at the first before-after measurement of an axis whose
    model declares no drift, or None."""
    for m in measurements:
        if m.planned.design != "before-after":
            continue
        bare = [a for a in m.planned.axes if models[a].white_only and not models[a].empty]
        if not bare:
            continue
        message = (f"the before-after design on a station whose noise model declares no drift "
                   f"({', '.join(bare)}): a drift it does not declare acts over both windows and the dead time "
                   "between them, so σ (measured by the run's repeats or null differences, or false without them) grows "
                   "with the dwell and steps near the resolution may come out inconclusive")
        hint = ("`design: before-after-back` on the measures: its weights cancel a linear drift and its windows "
                "can be shorter, which leaves a slower drift less time; or declare the drift measured on this "
                "station (procedures/noise-allan.yaml, `imu.noise.from`)")
        return m, message, hint
    return None


def duration_words(s: float) -> str:
    """A station time as the hints name it: whole seconds, minutes, or hours to a tenth."""
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


__all__ = ["MAX_AGE_DAYS", "MIN_DOF", "REPEATS_FOR_SIGMA", "InRunSigma", "duration_words", "model_doubts",
           "in_run_sigma", "repeat_groups", "repeats_cost_s", "warning", "design_warning"]
