"""Commands and poses compared with a tolerance on their angles (docs/testing.md).

An angle goes through radians and back (30 deg comes out as 29.999999999999996), so exact equality
fails for most angles; these compare every angle field (`angle_deg`, `delta_deg`, `rate_deg_s`, and a
pose's frames) to `tol_deg`, the other fields exactly, and fail with a sentence that names the field.
"""

from __future__ import annotations

import math

ANGLE_FIELDS = ("angle_deg", "delta_deg", "rate_deg_s")
DEFAULT_TOL_DEG = 1e-9


def _num(v) -> str:
    return f"{v:.10g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else repr(v)


def commands_differ(got: list[dict], expected: list[dict], tol_deg: float = DEFAULT_TOL_DEG) -> str:
    """"" when the commands agree; else a sentence: which command and field, expected, got."""
    if len(got) != len(expected):
        return (f"commands: expected {len(expected)} ({[c.get('command') for c in expected]}), "
                f"got {len(got)} ({[c.get('command') for c in got]})")
    for k, (g, e) in enumerate(zip(got, expected), start=1):
        if set(g) != set(e):
            return f"command {k}: expected the fields {sorted(e)}, got {sorted(g)}"
        for name in e:
            gv, ev = g[name], e[name]
            if name in ANGLE_FIELDS:
                if not (isinstance(gv, (int, float)) and math.isclose(gv, ev, rel_tol=0.0, abs_tol=tol_deg)):
                    return f"command {k} {name}: expected {_num(ev)} deg, got {_num(gv)} deg (tolerance {tol_deg:g} deg)"
            elif gv != ev:
                return f"command {k} {name}: expected {ev!r}, got {gv!r}"
    return ""


def assert_commands(got: list[dict], expected: list[dict], *, tol_deg: float = DEFAULT_TOL_DEG) -> None:
    """The commands `got` (one driver's, as StepResult.commands holds them) are `expected`, angles to
    `tol_deg`; an AssertionError with a sentence otherwise."""
    why = commands_differ(got, expected, tol_deg)
    if why:
        raise AssertionError(why)


def assert_pose(got: dict[str, float], expected: dict[str, float], *, tol_deg: float = DEFAULT_TOL_DEG) -> None:
    """Every frame named in `expected` is at its angle in `got` (deg) to `tol_deg`."""
    for frame, want in expected.items():
        if frame not in got:
            raise AssertionError(f"{frame}: expected {_num(want)} deg, the pose has no {frame} ({sorted(got)})")
        if not math.isclose(got[frame], want, rel_tol=0.0, abs_tol=tol_deg):
            raise AssertionError(f"{frame}: expected {_num(want)} deg, got {_num(got[frame])} deg "
                                 f"(tolerance {tol_deg:g} deg)")
