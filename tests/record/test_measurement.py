"""One measurement, one record: what `tiltlab check` predicts is the plan the runtime journals and
the one the reports analyse (engine/record/measurement.py)."""

from __future__ import annotations

from tiltlab.engine.record.measurement import PlannedMeasurement


def test_an_older_event_reads_as_the_reports_always_read_it():
    old = {"event": "measurement", "id": 0, "step": 2, "line": 6, "label": None, "repeat": 1, "axes": ["x"],
           "pose_deg": {"outer": 0.0, "middle": 90.0, "inner": 0.0}, "move_deg": {"inner": 2 / 3600},
           "expected_g": {"x": 9.7e-6, "y": 0.0, "z": 0.0}, "before": [1.0, 2.0], "after": [3.0, 4.0]}
    p = PlannedMeasurement.from_journal(old)
    assert (p.id, p.design, p.history, p.approach_deg, p.axes) == (0, "before-after", {}, {}, ("x",))
    assert p.move_deg == {"inner": 2 / 3600}  # as written: a step on the frames the event names
    assert PlannedMeasurement.from_journal({**old, "back": [5.0, 6.0]}).design == "before-after-back"
    assert PlannedMeasurement.from_journal(p.journal()) == p
