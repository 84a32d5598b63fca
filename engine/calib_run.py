"""What the runtime does with a `calibrate:` statement (docs/calibration.md, docs/run-folder.md).

For each position of the plan (engine/calib_plan.py, the checker's own expansion): slew there,
settle, average over the dwell, and journal a `calibration_position` event with the pose, the model's
input a and the window. The fit is not done here: the reports (reports/calibration.py) recompute
every mean from samples.csv and fit, so `tiltlab report` regenerates it and a run cut short keeps
every completed position.
"""

from __future__ import annotations

import math

from . import units as u
from .calib_check import scheme_text
from .calib_plan import plan
from .model import AXES, FRAMES, reading


def run_calibrate(x, s):
    """The statement as a generator of the executor's transitions; `x` is the runtime's Executor."""
    dwell = x._default(s.dwell, "dwell", 60.0)
    settle = x._default(s.settle, "settle", x.station.settle_time)
    positions = plan(s, x.station, x.setpoint.copy(), lambda node: x._eval(node, u.ANGLE, "position angle"))
    cid = getattr(x, "calibration_id", 0)
    x.calibration_id = cid + 1
    x._j("calibration_start", id=cid, step=x.step_index, line=s.loc.line, label=s.label, scheme=scheme_text(s),
         fit=list(s.fit), positions=len(positions), dwell_s=dwell, settle_s=settle)
    for k, p in enumerate(positions):
        target = {f: float(p.pose[i]) for i, f in enumerate(FRAMES) if float(p.pose[i]) != float(x.setpoint[i])}
        if target:
            yield from x._move_abs(target, None, True, "calibration move")
        yield from x._settle(settle)
        w = yield from x._window(dwell)
        a = reading(x.geometry, p.pose)
        mean = w.mean()
        rec = {"calibration": cid, "index": k, "label": p.label, "step": x.step_index, "line": s.loc.line,
               "pose_deg": {f: math.degrees(float(p.pose[i])) for i, f in enumerate(FRAMES)},
               "input_g": {ax: float(a[i]) for i, ax in enumerate(AXES)},
               "window": w.span, "n": w.n, "missing": w.missing, "seq": [w.first_seq, w.last_seq],
               "mean_g": ({ax: float(mean[i]) for i, ax in enumerate(AXES)} if w.n and all(map(math.isfinite, mean))
                          else None)}
        # samples first, then the event, then fsync: as for a measurement (a killed run keeps the position)
        x._flush_samples()
        x._j("calibration_position", **rec)
        if x.journal is not None:
            x.journal.sync()
    x._j("calibration_end", id=cid, step=x.step_index, positions=len(positions))
