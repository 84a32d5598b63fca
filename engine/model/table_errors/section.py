"""A station's `table.errors` (what the lab believes, with stated uncertainties) and `table.sim.errors`
(the simulator's truth, no uncertainties): read into engine/model/table_errors/model.py's record.

```yaml
table:
  errors:
    step_repeatability: 0.05 arcsec           # 1σ per commanded move; or {outer: …, middle: …, inner: …}
    tilt: {x: 3 arcsec, y: -2 arcsec, u: 1 arcsec}
    non_orthogonality: {outer_middle: 5 arcsec, middle_inner: 0 arcsec, u: 2 arcsec}
    angle_error:                              # harmonics of each frame's angle
      middle: [{harmonic: 1, amplitude: 0.5 arcsec, phase: 30 deg, u: 0.1 arcsec}]
    local_g_uncertainty: 10 ug                # 1σ of imu.local_g
```

Every key is optional and zero by default. Keys and ranges: docs/stations.md, "The table's errors";
a bad value is E203 (unit), E204 (kind), E206 (range), E201 (unknown key), E207 (unknown frame), and
E212 (a term the chain cannot have: non-orthogonality between frames about the same axis, a harmonic
listed twice or of order 0).
"""

from __future__ import annotations

import math

from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError
from tiltlab.engine.lang.source_yaml import YMap, YSeq
from tiltlab.engine.model.table_errors.model import Harmonic, TableErrors, third_axis

FRAMES = ("outer", "middle", "inner")
PAIRS = ("outer_middle", "middle_inner")


def read_table_errors(s, axes: tuple[int, int, int], local_g: float = 1.0, *, stated: bool = True) -> TableErrors:
    """The record of a `Settings` of `table.errors` (`stated`: uncertainties allowed) or of
    `table.sim.errors` (`stated=False`: the truth has none); `axes` the chain's body-axis indices,
    `local_g` in g (for its uncertainty's relative size)."""
    rep = _per_frame(s, "step_repeatability")
    tilt, tilt_u = (0.0, 0.0), 0.0
    if s.has("tilt"):
        t = s.section("tilt")
        tilt = (_angle(t, "x", "table_errors.angle"), _angle(t, "y", "table_errors.angle"))
        tilt_u = _angle(t, "u", "table_errors.u") if stated else 0.0
        t.done()
    non, non_u = (0.0, 0.0), 0.0
    if s.has("non_orthogonality"):
        n = s.section("non_orthogonality")
        non = tuple(_angle(n, p, "table_errors.angle") for p in PAIRS)
        for k, p in enumerate(PAIRS):
            if non[k] and third_axis(axes[k], axes[k + 1]) is None:
                raise n.error(p, "E212", f"{n.where}.{p}: the {FRAMES[k]} and {FRAMES[k + 1]} frames turn about "
                                         "the same axis, so they have no angle between them to be off 90°",
                              "leave it out (0)")
        non_u = _angle(n, "u", "table_errors.u") if stated else 0.0
        n.done()
    harmonics = [(), (), ()]
    if s.has("angle_error"):
        a = s.section("angle_error")
        for key in a.data:
            if key not in FRAMES:
                raise DiagnosticError(Diagnostic.at(a.data.key_loc(key), "error", "E207",
                                                    f"{a.where}: unknown frame {key!r}; frames are outer, middle, inner",
                                                    u.suggest(str(key), FRAMES)))
        for k, frame in enumerate(FRAMES):
            if a.has(frame):
                harmonics[k] = _harmonics(a, frame, stated)
        a.done()
    g_u = 0.0
    if stated:
        g_u = s.ranged("local_g_uncertainty", u.ACCELERATION, "0 g", "table_errors.local_g_uncertainty")
        g_u = g_u / u.STANDARD_GRAVITY / local_g
    s.done()
    return TableErrors(step_repeatability_rad=rep, tilt_rad=tilt, tilt_u_rad=tilt_u, non_orthogonality_rad=non,
                       non_orthogonality_u_rad=non_u, angle_error=tuple(harmonics), local_g_u=g_u)


def _angle(s, key: str, name: str) -> float:
    return s.ranged(key, u.ANGLE, "0 rad", name)


def _per_frame(s, key: str) -> tuple[float, float, float]:
    """`key: 0.05 arcsec` (every frame) or `key: {middle: 0.05 arcsec}` (missing frames 0)."""
    name = "table_errors.u"
    if not s.has(key):
        s.used.add(key)
        return (0.0, 0.0, 0.0)
    if isinstance(s.data[key], YMap):
        sub = s.section(key)
        out = tuple(_angle(sub, f, name) for f in FRAMES)
        sub.done()
        return out  # type: ignore[return-value]
    v = _angle(s, key, name)
    return (v, v, v)


def _harmonics(a, frame: str, stated: bool) -> tuple[Harmonic, ...]:
    raw = a.raw(frame)
    loc = a.loc_of(frame)
    if not isinstance(raw, YSeq):
        raise DiagnosticError(Diagnostic.at(loc, "error", "E204",
                                            f"{a.where}.{frame}: expected a list of harmonics "
                                            "[{harmonic: 1, amplitude: 0.5 arcsec, phase: 0 deg}]"))
    out, seen = [], set()
    for i, item in enumerate(raw):
        if not isinstance(item, YMap):
            raise DiagnosticError(Diagnostic.at(raw.item_loc(i), "error", "E204",
                                                f"{a.where}.{frame}[{i}]: expected a mapping {{harmonic: 1, amplitude: …, phase: …}}"))
        h = type(a)(item, f"{a.where}.{frame}[{i}]", a.file, raw.item_loc(i))
        order = h.whole("harmonic", 1, "harmonic")
        if order in seen:
            raise h.error("harmonic", "E212", f"{h.where}: harmonic {order} of the {frame} frame is listed twice",
                          "give each harmonic once (amplitudes add)")
        seen.add(order)
        amp = _angle(h, "amplitude", "table_errors.angle")
        phase = h.quantity("phase", u.ANGLE, "0 deg")
        if not math.isfinite(phase):
            raise h.error("phase", "E206", f"{h.where}.phase must be a finite angle")
        unc = _angle(h, "u", "table_errors.u") if stated else 0.0
        h.done()
        out.append(Harmonic(order, amp * math.cos(phase), amp * math.sin(phase), unc))
    return tuple(out)

