"""The effective-angle map as a picture (`tiltlab region --plot`): where the map's axes stay within
the bound over its two frames, with eq. (17) and (18) as printed drawn over the paper's chain.

matplotlib is imported in the function: `tiltlab region` without --plot never pays for it.
"""

from __future__ import annotations

import math

import numpy as np

from tiltlab.engine.model import gimbal as model
from tiltlab.engine.model.region import PRINTED_EQ17, PRINTED_EQ18, RegionMap, wrap

AXIS_COLOURS = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4"}


def plot_region_map(rmap: RegionMap, path, *, station: str = "", paper: bool = False, pose=None,
                    move: dict | None = None, points=None, travel: dict | None = None) -> None:
    """Draw where the map's axes (those asked for) stay within the bound over its two frames (SVG or
    PNG by suffix); `travel` (frame -> (lo, hi) rad) draws a limited frame's travel limits.

    With `paper` (eq. (1)'s chain, map over middle = α and inner = β) the printed eq. (17) and (18)
    are drawn over it, so the gap between them and the exact region is visible. `points` are extra
    poses (outer, middle, inner) in rad to mark, e.g. the measured poses of a run.
    """
    # the object API on an Agg canvas: no pyplot, so no global figure registry and no GUI backend
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # start-up: draws
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    a_deg, b_deg = np.degrees(rmap.a), np.degrees(rmap.b)
    fig = Figure(figsize=(11.0, 7.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    handles = []
    for k, name in enumerate(model.AXES):
        if name not in rmap.axes:  # an axis not asked for is no part of the question
            continue
        mask = rmap.within[..., k].T.astype(float)
        if mask.any():
            ax.contourf(a_deg, b_deg, mask, levels=[0.5, 1.5], colors=[AXIS_COLOURS[name]], alpha=0.28)
        handles.append(Patch(color=AXIS_COLOURS[name], alpha=0.4, label=f"|Δf_{name}| <= {rmap.bound_g:.3g} g"))
    if rmap.ok.any() and not rmap.ok.all():
        ax.contour(a_deg, b_deg, rmap.ok.T.astype(float), levels=[0.5], colors="k", linewidths=1.2)
        handles.append(Line2D([], [], color="k", lw=1.2, label="all of " + ", ".join(rmap.axes)))
    frames = (rmap.first, rmap.second)
    if paper and set(frames) == {"middle", "inner"}:
        _overlay_paper(ax, frames, handles, Line2D)
    if pose is not None:
        p = model.as_pose(pose)
        i, j = model.FRAME_INDEX[rmap.first], model.FRAME_INDEX[rmap.second]
        ax.plot([np.degrees(wrap(p[i]))], [np.degrees(wrap(p[j]))], marker="*", ms=13, color="k", ls="none")
        handles.append(Line2D([], [], marker="*", color="k", ls="none", ms=10, label="the pose"))
    if points is not None:
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        i, j = model.FRAME_INDEX[rmap.first], model.FRAME_INDEX[rmap.second]
        ax.plot(np.degrees(wrap(pts[:, i])), np.degrees(wrap(pts[:, j])), "o", mfc="none", mec="k")
        handles.append(Line2D([], [], marker="o", mfc="none", mec="k", ls="none", label="measured poses"))
    for frame, limits in (travel or {}).items():
        if limits is None or frame not in (rmap.first, rmap.second):
            continue
        draw = ax.axvline if frame == rmap.first else ax.axhline
        for edge in limits:
            draw(np.degrees(wrap(edge)), color="0.25", ls="--", lw=1.4)
        handles.append(Line2D([], [], color="0.25", ls="--", lw=1.4, label=f"travel of {frame}"))
    ax.set_xlim(-180, 180)
    ax.set_ylim(-180, 180)
    ax.set_xticks(range(-180, 181, 45))
    ax.set_yticks(range(-180, 181, 45))
    sym = {"middle": " (α)", "inner": " (β)", "outer": " (γ)"} if paper else {}
    ax.set_xlabel(f"{rmap.first}{sym.get(rmap.first, '')} [deg]")
    ax.set_ylabel(f"{rmap.second}{sym.get(rmap.second, '')} [deg]")
    what = ", ".join(f"{f} by {np.degrees(v) * 3600:.3g}″" for f, v in (move or {}).items() if v)
    ax.set_title(f"Effective region{' on ' + station if station else ''}: {what}\n"
                 f"exact increments, bound {rmap.bound_g:.3g} g", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.set_aspect("equal")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path)


def _overlay_paper(ax, frames, handles, Line2D) -> None:
    """Eq. (17) and (18) as printed, in degrees, on the (α, β) plane (either orientation)."""
    alpha_is_x = frames[0] == "middle"
    span = np.array([-400.0, 400.0])
    shifts = [-2, -1, 0, 1, 2]

    def sum_line(c_rad, **kw):  # α + β = c (+kπ)
        for n in shifts:
            c = np.degrees(c_rad + n * math.pi)
            ax.plot(span, c - span, **kw)

    def alpha_line(c_rad, **kw):
        for n in shifts:
            c = np.degrees(c_rad + n * math.pi)
            (ax.axvline if alpha_is_x else ax.axhline)(c, **kw)

    def beta_line(c_rad, **kw):
        for n in shifts:
            c = np.degrees(c_rad + n * math.pi)
            (ax.axhline if alpha_is_x else ax.axvline)(c, **kw)

    style17 = dict(color="#9467bd", lw=0.9, ls="--")
    for c in (PRINTED_EQ17[0][1], PRINTED_EQ17[0][2]):
        alpha_line(c, **style17)
        sum_line(c, **dict(style17, ls=":"))
    for c in (PRINTED_EQ17[1][1], PRINTED_EQ17[1][2]):
        beta_line(c, **dict(style17, lw=0.6))
    style18 = dict(color="#ff7f0e", lw=0.9, ls="-.")
    for c in (PRINTED_EQ18[0][1], PRINTED_EQ18[0][2]):
        sum_line(c, **style18)
    handles.append(Line2D([], [], **style17, label="eq. (17) as printed: α, β bounds (--), α+β (··)"))
    handles.append(Line2D([], [], **style18, label="eq. (18) as printed: |α+β| <= 0.102 (+π)"))
