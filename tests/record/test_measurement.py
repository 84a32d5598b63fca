"""One measurement, one record: what `tiltlab check` predicts is the plan the runtime journals and
the one the reports analyse (engine/record/measurement.py)."""

from __future__ import annotations

from runtime_helpers import events, run, write_procedure

from tiltlab.engine.app import session
from tiltlab.engine.record.measurement import PlannedMeasurement
from tiltlab.reports.analysis.measurements import analyse

STEPS = """\
  - start imu
  - move middle to 90 deg
  - measure: step inner by 2 arcsec, middle by 2 arcsec
    axes: [x, y]
    label: corner
    repeat: 2
    dwell: 0.5 s
    settle: 0.2 s
    approach: true
  - measure: step middle by -2 arcsec
    axes: [z]
    dwell: 0.5 s
    settle: 0.2 s
    design: before-after-back
"""


def test_the_check_the_journal_and_the_reports_hold_the_same_planned_measurement(tmp_path):
    path = write_procedure(tmp_path, STEPS, params="{bound: 1 g}")
    proc, station = session.load(str(path))
    predicted = session.check(proc, station)
    assert not predicted.errors, [d.message for d in predicted.errors]
    result, *_ = run(path, tmp_path / "runs")
    assert result.status == "completed", result.reason
    journalled = events(result.run_dir, "measurement")

    checked = [m.planned for m in predicted.measurements]
    read_back = [PlannedMeasurement.from_journal(e) for e in journalled]
    analysed = [m.planned for m in analyse(result.run_dir).measurements]
    assert len(checked) == 3
    assert checked == read_back == analysed
    assert [p.id for p in checked] == [1, 2, 3]
    assert checked[0].approach_deg and checked[0].history == {"x": "first-step", "y": "first-step"}
    assert checked[2].design == "before-after-back" and checked[2].move_deg == {"outer": 0.0, "middle": -2 / 3600,
                                                                               "inner": 0.0}
    # the event is the plan's journal() with the windows added: the same keys, the same values
    for p, e in zip(checked, journalled):
        assert {k: e[k] for k in p.journal()} == p.journal()


def test_the_check_output_still_names_only_the_frames_the_move_names(tmp_path):
    path = write_procedure(tmp_path, STEPS, params="{bound: 1 g}")
    proc, station = session.load(str(path))
    first = session.check(proc, station).to_json()["measurements"][0]
    assert list(first["move_deg"]) == ["inner", "middle"]
    assert first["increments_g"] == session.check(proc, station).measurements[0].planned.expected_g


def test_an_older_event_reads_as_the_reports_always_read_it():
    old = {"event": "measurement", "id": 0, "step": 2, "line": 6, "label": None, "repeat": 1, "axes": ["x"],
           "pose_deg": {"outer": 0.0, "middle": 90.0, "inner": 0.0}, "move_deg": {"inner": 2 / 3600},
           "expected_g": {"x": 9.7e-6, "y": 0.0, "z": 0.0}, "before": [1.0, 2.0], "after": [3.0, 4.0]}
    p = PlannedMeasurement.from_journal(old)
    assert (p.id, p.design, p.history, p.approach_deg, p.axes) == (0, "before-after", {}, {}, ("x",))
    assert p.move_deg == {"inner": 2 / 3600}  # as written: a step on the frames the event names
    assert PlannedMeasurement.from_journal({**old, "back": [5.0, 6.0]}).design == "before-after-back"
    assert PlannedMeasurement.from_journal(p.journal()) == p
