"""What the runtime does for a `calibrate:` statement (docs/calibration.md, docs/run-folder.md).

The interpreter (engine/core/calibrate.py) moves the table to each position and settles; the runtime's
`calibration` primitive journals the start (`started`), its `calibration_window` primitive samples
the dwell and journals a `calibration_position` event with the pose, the model's input a and the
window (`window`). The fit is not done here: the reports (reports/analysis/calibration.py) recompute every
mean from samples.rec and fit, so `tiltlab report` regenerates it and a run cut short keeps every
completed position.
"""

from __future__ import annotations

import math

from tiltlab.engine.core.check.calibrate_check import scheme_text
from tiltlab.engine.model.gimbal import AXES, FRAMES, reading


def started(x, spec) -> None:
    """`x` is the runtime's Executor."""
    s = spec.stmt
    cid = getattr(x, "calibration_id", 0) + 1  # numbered from 1, as measurements are (docs/decisions.md)
    x.calibration_id = cid
    x._j("calibration_start", id=cid, step=x.step_index, line=s.loc.line, label=s.label, scheme=scheme_text(s),
         fit=list(s.fit), positions=len(spec.positions), dwell_s=spec.dwell, settle_s=spec.settle)


def window(x, spec, k: int):
    s = spec.stmt
    p = spec.positions[k]
    w = yield from x._window(spec.dwell)
    a = reading(x.geometry, p.pose)
    mean = w.mean()
    rec = {"calibration": x.calibration_id, "index": k + 1, "label": p.label, "step": x.step_index,
           "line": s.loc.line, "pose_deg": {f: math.degrees(float(p.pose[i])) for i, f in enumerate(FRAMES)},
           "input_g": {ax: float(a[i]) for i, ax in enumerate(AXES)},
           "window": w.span, "n": w.n, "missing": w.missing, "seq": [w.first_seq, w.last_seq],
           "mean_g": ({ax: float(mean[i]) for i, ax in enumerate(AXES)} if w.n and all(map(math.isfinite, mean))
                      else None)}
    # samples first, then the event, then fsync: as for a measurement (a killed run keeps the position)
    x._flush_samples()
    x._j("calibration_position", **rec)
    x._fsync_journal()
    if k == len(spec.positions) - 1:
        x._j("calibration_end", id=x.calibration_id, step=x.step_index, positions=len(spec.positions))
