"""Whether a procedure's σ can be trusted before the run: the checker's W462 and what its fix costs,
and W463, the default design on a station that declares no drift.

The report's σ comes from the station's noise model unless the run's own data test it
(reports/analysis/repeat_sigma.py: the scatter of first-step repeats). A model with only a white term,
undated, or older than `max_age_days` (when one is given) says nothing about a drift the station may have; if then no
measure has first-step repeats, nothing in the run can catch it, and the figures may be false with
nothing saying so. W462 says so and prices the fix: enough first-step repeats (`approach: true`,
`repeat: REPEATS_FOR_SIGMA`) on every measure, in station time from the check's own timeline.
W463: with first-step repeats the report's σ is true whatever the drift, but the default before-after
design lets a drift the model does not declare act over two whole windows and the dead time between
them, so the repeats' σ is large and most steps inconclusive (the truth bench,
bench/bench_truth_undeclared.py: a bracket in 5-6 of 20 seeds against 20 of 20 with before-after-back
at a third of the dwell; docs/decisions.md). The design stays the language's default (the paper's);
W463 names the one that works without a drift model.
Pure functions on the checker's Measurement records; engine/core/check/checker.py calls them.
"""

from __future__ import annotations

import datetime as dt

# No age limit unless one is asked for (`tiltlab check --noise-age DAYS`): a default limit would turn
# every check of a file against a dated station into a different one as the calendar moves on, with
# nothing in the files changed (docs/decisions.md).
MAX_AGE_DAYS = None

# Repeats per measure the fix proposes: four steps of five give ν = 16 degrees of freedom, which
# widens k = 3 to 3.54 (docs/results.md); fewer leave the Student-t factor large.
REPEATS_FOR_SIGMA = 5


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


def measures_own_noise(measurements) -> bool:
    """Whether some measure has two or more repeats that are all first steps on the dead band on
    every axis it measures: then the run tests σ by their scatter."""
    groups: dict[tuple, list] = {}
    for m in measurements:
        groups.setdefault((m.file, m.planned.line, m.column, m.loop), []).append(m)
    for ms in groups.values():
        firsts = [m for m in ms
                  if all(m.planned.history.get(a, "first-step") == "first-step" for a in m.planned.axes)]
        if len(firsts) >= 2 and max(m.repeats for m in ms) >= 2:
            return True
    return False


def repeats_cost_s(measurements, repeats: int = REPEATS_FOR_SIGMA) -> float:
    """Station time the fix adds, about: per measure, a repeat takes its windows and dead times, and
    `approach` adds an excursion out and back to each (taken as twice the move's dead time where the
    measure has none yet); the measure then has max(repeats, its own) repeats."""
    extra = 0.0
    for m in measurements:
        if m.planned.repeat != 1:
            continue
        windows = 3 if m.planned.design == "before-after-back" else 2
        one = windows * m.dwell_s + m.dead_s + m.back_dead_s
        excursion = 0.0 if m.planned.approach_deg else 2.0 * m.dead_s
        n = max(repeats, m.repeats)
        extra += n * (one + excursion) - m.repeats * one
    return extra


def warning(models: dict, measurements, today: dt.date | None, max_age_days: float | None = MAX_AGE_DAYS):
    """(message, hint) of W462, or None when the model vouches for itself or the run tests it."""
    measured = sorted({a for m in measurements for a in m.planned.axes})
    if not measured or measures_own_noise(measurements):
        return None
    doubts = {}
    for a in measured:
        for why in model_doubts(models[a], today, max_age_days):
            doubts.setdefault(why, []).append(a)
    if not doubts:
        return None
    why = "; ".join(f"{text} ({', '.join(axes)})" for text, axes in doubts.items())
    cost = repeats_cost_s(measurements)
    message = ("the station's noise model cannot vouch for a drift: " + why + "; and no measure has first-step "
               "repeats whose scatter would test σ, so a drift it does not declare would make the report's σ too "
               "small and its verdicts false, with nothing saying so")
    hint = (f"measure the noise: `repeat: {REPEATS_FOR_SIGMA}` and `approach: true` on the measures (the repeats' "
            f"scatter then tests σ at the measurement's own dwell; about {_duration(cost)} more station time), "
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
        message = (f"the default before-after design on a station whose noise model declares no drift "
                   f"({', '.join(bare)}): a drift it does not declare acts over both windows and the dead time "
                   "between them, so σ (measured by first-step repeats, or false without them) grows with the dwell "
                   "and steps near the resolution may come out inconclusive")
        hint = ("`design: before-after-back` on the measures: its weights cancel a linear drift and its windows "
                "can be shorter, which leaves a slower drift less time; or declare the drift measured on this "
                "station (procedures/noise-allan.yaml, `imu.noise.from`)")
        return m, message, hint
    return None


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


__all__ = ["MAX_AGE_DAYS", "REPEATS_FOR_SIGMA", "model_doubts", "measures_own_noise", "repeats_cost_s", "warning", "design_warning"]
