"""Wording and rules of the checker's W451 and W458 findings and of the fixes its hints propose.

A hint must lead to a file that passes: a pose that gives an increment of half the bound is worth
nothing if the dwell at that pose is too short for the noise (W452 next), so the pose and the dwell
are proposed together. Pure functions on numbers; engine/core/check/checker.py calls them.
"""

from __future__ import annotations

import math

# The paper's own case, for which its eq. (17) and (18) are printed: a 2″ step of each moved frame
# against a 1 µg bound (k = bound / (g·Δθ) ≈ 0.1). Another bound or step has other ranges; there the
# exact check of the increments against the procedure's own bound (E410, W451) judges the pose.
PAPER_STEP_RAD = math.radians(2.0 / 3600.0)
PAPER_BOUND_G = 1e-6


def paper_ranges_apply(bound_g: float, move_rad: dict[str, float]) -> bool:
    """Whether W458 (the pose against the paper's printed ranges) means anything for this measure: only
    in the paper's case, the 1 µg bound and 2″ steps."""
    steps = [abs(v) for v in move_rad.values() if v]
    return (math.isclose(bound_g, PAPER_BOUND_G, rel_tol=1e-6) and bool(steps)
            and all(math.isclose(v, PAPER_STEP_RAD, rel_tol=1e-6) for v in steps))


def nice_dwell(seconds: float) -> tuple[float, str]:
    """A dwell at least `seconds`, rounded up to what a person writes: (value in s, DSL text)."""
    if seconds <= 120:
        s = max(1, math.ceil(seconds))
        return float(s), f"{s} s"
    if seconds <= 600:
        s = math.ceil(seconds / 10) * 10
        return float(s), f"{s} s"
    m = math.ceil(seconds / 60)
    return m * 60.0, f"{m} min"


NO_DWELL = "none"  # no dwell decides it: the station's drift grows with the dwell


def choose_dwell(need_s: float, decides) -> str:
    """The `dwell:` to propose where the noise rule needs at least `need_s`: 1.5 times that rounded up
    (the report judges with the σ it measures, which scatters about the model's and also sees drift),
    else 1.2 times, else the threshold rounded up, the first that `decides(seconds)` accepts (with a
    drift σ grows again with the dwell, so longer is not always better)."""
    for factor in (1.5, 1.2, 1.0):
        value, text = nice_dwell(factor * need_s)
        if decides(value):
            return text
    return nice_dwell(need_s)[1]


def pose_and_dwell(found: list[str], target_g: float, axis: str, dwell: str | None, need_s: float | None,
                   design: str | None = None) -> str:
    """W451/E410's hint for one measured axis: the pose, and where the noise needs them the dwell (and
    the design) to give the measure with it."""
    text = f"{' or '.join(found)} (the others held) gives {target_g:+.3g} g on {axis} (half the bound) with this move"
    if dwell == NO_DWELL:
        text += ("; no dwell decides that increment against this station's noise, even with `design: "
                 "before-after-back`: a larger step or a larger bound")
    elif dwell is not None:
        keys = (f"`design: {design}` and " if design else "") + f"`dwell: {dwell}`"
        why = (" (its drift grows with the dwell; this design cancels a linear drift)" if design else "")
        text += (f"; with it give this measure {keys} (at that increment the noise needs more than "
                 f"{_minutes(need_s)}{why})")
    return text + "; or see tiltlab region --target"


def _minutes(s: float | None) -> str:
    if s is None:
        return "?"
    return f"{s:.3g} s" if s < 120 else f"{s / 60:.3g} min"


def degenerate_hint(second_order: bool, floor_g: float, bound_g: float) -> str:
    """W451's hint where no pose can be proposed: true to the case, second-order at the centre of the
    effective range, or first-order and only below the floor of a large bound."""
    if second_order:
        return ("the pose is at (or next to) the centre of the effective range, where the increment of a small "
                "step nearly vanishes; choose the pose for a target increment with tiltlab region --target")
    return (f"the increment is first order, but below the floor {floor_g:.3g} g (1 % of the bound {bound_g:.3g} g): "
            "a larger step, a pose where this move gives more (tiltlab region --target), or a bound of the "
            "resolution class under test")


__all__ = ["paper_ranges_apply", "nice_dwell", "choose_dwell", "NO_DWELL", "pose_and_dwell", "degenerate_hint",
           "PAPER_STEP_RAD", "PAPER_BOUND_G"]
