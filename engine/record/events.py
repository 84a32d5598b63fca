"""The journal's events, declared once (docs/run-folder.md, "journal.jsonl").

Every line of journal.jsonl is {"t", "wall", "event", ...fields}. Each kind of event is an `Event`
here: its name (an `Event` is the name's string, so `record["event"] == events.RUN_END` reads as
it says) and the fields it always carries. The writer (engine/record/run_folder.py `Journal.write`)
refuses an event that is not declared or lacks one of its fields; the readers (reports/analysis/journal.py,
run_folder.resume_point, tiltlab.testing, the progress lines) select events by these names.

FORMAT is the journal's format version, written in `run_start` as `journal_format`: a reader
refuses a journal of a newer format than it knows. A field added to an event keeps the format; a
field removed or changed in meaning, or a new event a reader must understand, makes it FORMAT + 1.
"""

from __future__ import annotations

FORMAT = 1


class Event(str):
    """A kind of journal event: its name, and the fields it always carries."""

    required: tuple[str, ...]

    def __new__(cls, name: str, required: tuple[str, ...] = ()):
        obj = super().__new__(cls, name)
        obj.required = tuple(required)
        return obj


RUN_START = Event("run_start", ("journal_format", "procedure"))
STATE = Event("state", ("from", "to", "reason"))
STEP_START = Event("step_start", ("step", "line", "text", "pose_deg"))
STEP_END = Event("step_end", ("step", "pose_deg", "measured_deg", "imu_on", "vars"))
COMMAND = Event("command", ("step", "command", "args"))
WINDOW = Event("window", ("step", "measurement", "repeat", "phase", "t0", "t1", "n", "missing", "seq"))
MEASUREMENT = Event("measurement", ("id", "step", "line", "label", "repeat", "axes", "pose_deg", "move_deg",
                                    "expected_g", "before", "after", "observed_g", "window_n", "window_missing"))
CALIBRATION_START = Event("calibration_start", ("id", "step", "line", "label", "scheme", "fit", "positions",
                                                "dwell_s", "settle_s"))
CALIBRATION_POSITION = Event("calibration_position", ("calibration", "index", "label", "step", "line", "pose_deg",
                                                      "input_g", "window", "n", "missing", "seq", "mean_g"))
CALIBRATION_END = Event("calibration_end", ("id", "step", "positions"))
CHECK = Event("check", ("step", "line", "hard", "passed", "text", "message"))
LOG = Event("log", ("step", "line", "message"))
BRANCH = Event("branch", ("step", "line", "taken"))
IMU_COUNTERS = Event("imu_counters", ())
FAULT = Event("fault", ("step", "reason", "source"))
# a unit of an `imus:` station failed and the procedure said `on_unit_fault: continue`: its record ends
UNIT_FAULT = Event("unit_fault", ("unit", "serial", "reason"))
SAFE_STATE_TRY = Event("safe_state_try", ("action", "try", "ok"))
SAFE_STATE = Event("safe_state", ("actions", "ok"))
RUN_END = Event("run_end", ("status", "reason", "samples", "last_completed_step"))

EVENTS: dict[str, Event] = {e: e for e in (RUN_START, STATE, STEP_START, STEP_END, COMMAND, WINDOW, MEASUREMENT,
                                           CALIBRATION_START, CALIBRATION_POSITION, CALIBRATION_END,
                                           CHECK, LOG, BRANCH, IMU_COUNTERS, FAULT, UNIT_FAULT, SAFE_STATE_TRY, SAFE_STATE, RUN_END)}


def check(event: str, fields: dict) -> None:
    """ValueError for an event that is not declared, or that lacks a field its kind always carries."""
    kind = EVENTS.get(event)
    if kind is None:
        raise ValueError(f"journal event {event!r} is not declared in engine/record/events.py")
    missing = [f for f in kind.required if f not in fields]
    if missing:
        raise ValueError(f"journal event {event!r} lacks {', '.join(missing)}")


def of(records, kind: str) -> list[dict]:
    """The records of one kind, in order."""
    return [r for r in records if r.get("event") == kind]


def newer_than_known(records) -> int | None:
    """The journal format of the first run_start when it is newer than FORMAT, else None."""
    start = next((r for r in records if r.get("event") == RUN_START), None)
    fmt = start.get("journal_format", 1) if start else 1
    return fmt if isinstance(fmt, int) and fmt > FORMAT else None
