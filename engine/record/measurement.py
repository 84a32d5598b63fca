"""One repeat of one `measure` as planned before its windows are sampled: the record that
`tiltlab check` predicts, the runtime journals and the reports analyse.

The checker's prediction (engine/core/check/checker.py `Measurement`) and the reports' result
(reports/analysis/measurements.py `MeasurementResult`) hold it as their `planned` field; the runtime's
`measurement` event (docs/run-folder.md) is its `journal()` with the windows added. The field names
are the journal's keys, so the event is the record read back (`from_journal`) and an older run folder
reads as it did: what its events lack takes the value the reports always gave it.
"""

from __future__ import annotations

from dataclasses import field

from tiltlab.engine.base.frozen import frozen


@frozen
class PlannedMeasurement:
    id: int  # 1-based in run order (an older run folder's start at 0)
    step: int | None  # the top-level step, 1-based; None: an event that does not say
    line: int | None  # of the `measure` in the procedure
    label: str | None
    repeat: int  # 1-based
    axes: tuple[str, ...]  # the measured axes
    pose_deg: dict[str, float]  # the commanded pose before the move, every frame
    # the commanded step, every frame, 0 where the move names none (a hand-made event may name only those it moves)
    move_deg: dict[str, float]
    expected_g: dict[str, float]  # the model's exact increment, every axis, in the station's output convention
    design: str = "before-after"  # or before-after-back (a third window after an excursion back)
    # measured axis -> first-step | continuation | reversal: the input's path since the last slew
    # (engine/model/deadband.py)
    history: dict[str, str] = field(default_factory=dict)
    approach_deg: dict[str, float] = field(default_factory=dict)  # the excursion before the before window, per frame
    # the measure's `spread` (deg along the step): its repeats' starting points cover it evenly; None: none
    spread_deg: float | None = None

    def journal(self) -> dict:
        """The `measurement` event's fields of the plan (the runtime adds its windows')."""
        out = {"id": self.id, "step": self.step, "line": self.line, "label": self.label, "repeat": self.repeat,
               "axes": list(self.axes), "pose_deg": dict(self.pose_deg), "move_deg": dict(self.move_deg),
               "expected_g": dict(self.expected_g), "design": self.design, "history": dict(self.history)}
        if self.approach_deg:
            out["approach_deg"] = dict(self.approach_deg)
        if self.spread_deg is not None:
            out["spread_deg"] = self.spread_deg
        return out

    @classmethod
    def from_journal(cls, event: dict) -> PlannedMeasurement:
        """The plan of a `measurement` event, of any run folder: a missing `design` is the one its
        windows show (a `back` window: before-after-back), a missing `history` or `approach_deg` empty, a
        missing `spread_deg` none."""
        return cls(
            id=int(event.get("id", 0)), step=event.get("step"), line=event.get("line"), label=event.get("label"),
            repeat=int(event.get("repeat", 1)), axes=tuple(event.get("axes") or ()),
            pose_deg=dict(event.get("pose_deg") or {}), move_deg=dict(event.get("move_deg") or {}),
            expected_g=dict(event.get("expected_g") or {}),
            design=str(event.get("design") or ("before-after-back" if event.get("back") else "before-after")),
            history=dict(event.get("history") or {}), approach_deg=dict(event.get("approach_deg") or {}),
            spread_deg=float(event["spread_deg"]) if event.get("spread_deg") is not None else None)

