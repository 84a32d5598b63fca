"""What the runtime does for a `calibrate:` statement (docs/calibration.md, docs/run-folder.md).

The interpreter (engine/core/calibrate.py) moves the table to each position and settles; the runtime's
`calibration` primitive journals the start (`started`), its `calibration_window` primitive samples
the dwell and journals a `calibration_position` event with the pose, the model's input a and the
window (`window`). Both use the back end's public primitives only (`window`, `record`:
engine/core/interpreter.Backend). The fit is not done here: the reports
(reports/analysis/calibration.py) recompute every mean from samples.rec and fit, so `tiltlab report`
regenerates it and a run cut short keeps every completed position.
"""

from __future__ import annotations

import math

from tiltlab.engine.core.calibrate import scheme_text
from tiltlab.engine.model.gimbal import AXES, FRAMES, reading


def started(x, spec) -> None:
    """`x` is the runtime's back end (the Executor): the calibration is numbered and its start journalled."""
    s = spec.stmt
    x.calibration_id += 1  # numbered from 1, as measurements are (docs/decisions.md)
    x.record("calibration_start", {"id": x.calibration_id, "step": x.step_index, "line": s.loc.line,
                                   "label": s.label, "scheme": scheme_text(s), "fit": list(s.fit),
                                   "positions": len(spec.positions), "dwell_s": spec.dwell, "settle_s": spec.settle})


def window(x, spec, k: int):
    """Position k's dwell, sampled through the back end's `window`, and its calibration_position event
    (and calibration_end after the last)."""
    s = spec.stmt
    p = spec.positions[k]
    w = yield from x.window(spec.dwell)
    a = reading(x.geometry, p.pose)
    mean = w.mean()
    rec = {"calibration": x.calibration_id, "index": k + 1, "label": p.label, "step": x.step_index,
           "line": s.loc.line, "pose_deg": {f: math.degrees(float(p.pose[i])) for i, f in enumerate(FRAMES)},
           "input_g": {ax: float(a[i]) for i, ax in enumerate(AXES)},
           "window": w.span, "n": w.n, "missing": w.missing, "seq": [w.first_seq, w.last_seq],
           "mean_g": ({ax: float(mean[i]) for i, ax in enumerate(AXES)} if w.n and all(map(math.isfinite, mean))
                      else None)}
    # durable, as a measurement: a killed run keeps the position
    x.record("calibration_position", rec, durable=True)
    if k == len(spec.positions) - 1:
        x.record("calibration_end", {"id": x.calibration_id, "step": x.step_index, "positions": len(spec.positions)})
