"""Reading a run folder's journal (docs/run-folder.md) into one record that every report is made from.

The journal may end anywhere: a killed run leaves a torn last line, an aborted one has no `run_end`,
a resumed one has several `run_start`s. None of that is an error here: the record says what is known
and the reports mark the rest.
"""

from __future__ import annotations

import json
from dataclasses import field
from pathlib import Path

from tiltlab.engine.base.frozen import record
from tiltlab.engine.record import events as ev
from tiltlab.engine.record.run_folder import JOURNAL


class RunFolderError(ValueError):
    """RUN_DIR is not a run folder (or its journal is unreadable); the message says why."""


@record
class Run:
    """What the journal says about a run."""

    path: Path
    events: list[dict]
    starts: list[dict]  # run_start events (more than one after `tiltlab resume`)
    end: dict | None  # the last run_end, None while running or after a kill
    measurements: list[dict]  # `measurement` events, in run order
    windows: list[dict]
    steps: list[dict]  # {"step", "line", "text", "t0", "t1", "pose0_deg", "pose1_deg"}
    faults: list[dict]
    checks: list[dict]
    logs: list[dict]
    states: list[dict]
    safe_states: list[dict]
    counters: dict | None
    notes: list[str] = field(default_factory=list)

    @property
    def start(self) -> dict:
        return self.starts[0] if self.starts else {}

    @property
    def status(self) -> str:
        """completed | aborted | faulted from run_end; `incomplete` when the journal has no end."""
        if self.end is not None:
            return str(self.end.get("status", "incomplete"))
        return "incomplete"

    @property
    def t_start(self) -> float | None:
        return self.events[0].get("t") if self.events else None

    @property
    def t_end(self) -> float | None:
        return self.events[-1].get("t") if self.events else None


def read_run(run_dir: str | Path) -> Run:
    path = Path(run_dir)
    if not path.exists():
        raise RunFolderError(f"{path}: no such directory")
    if not path.is_dir():
        raise RunFolderError(f"{path}: not a directory (expected a run folder such as runs/<time>-<procedure>/)")
    jpath = path / JOURNAL
    if not jpath.exists():
        raise RunFolderError(f"{path}: not a run folder (it has no {JOURNAL})")
    events: list[dict] = []
    notes: list[str] = []
    with open(jpath, "rb") as f:
        raw_lines = f.read().split(b"\n")
    for n, raw in enumerate(raw_lines, start=1):
        if not raw.strip():
            continue
        try:
            ev = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            if n >= len(raw_lines) - 1:  # torn last line: the run was killed while writing it
                notes.append(f"{JOURNAL}:{n}: the last line is incomplete (the run was interrupted while writing it); ignored")
                continue
            raise RunFolderError(f"{jpath}:{n}: not a JSON object") from None
        if not isinstance(ev, dict) or "event" not in ev:
            raise RunFolderError(f"{jpath}:{n}: a journal line is a JSON object with an 'event'")
        events.append(ev)
    if not events:
        raise RunFolderError(f"{jpath}: the journal is empty")
    return _build(path, events, notes)


def _build(path: Path, events: list[dict], notes: list[str]) -> Run:
    newer = ev.newer_than_known(events)
    if newer is not None:
        raise RunFolderError(f"{path / JOURNAL}: journal format {newer} is newer than this tiltlab reads "
                             f"({ev.FORMAT}); use a newer tiltlab")
    by = lambda kind: ev.of(events, kind)  # noqa: E731
    steps: dict[tuple, dict] = {}
    order: list[tuple] = []
    start_index = -1
    for e in events:
        kind = e.get("event")
        if kind == ev.RUN_START:
            start_index += 1
        elif kind == ev.STEP_START:
            key = (start_index, e.get("step"))
            steps[key] = {"step": e.get("step"), "line": e.get("line"), "text": e.get("text", ""),
                          "t0": e.get("t"), "t1": None, "pose0_deg": e.get("pose_deg"), "pose1_deg": None,
                          "completed": False}
            order.append(key)
        elif kind == ev.STEP_END:
            key = (start_index, e.get("step"))
            if key in steps:
                steps[key].update(t1=e.get("t"), pose1_deg=e.get("pose_deg"), completed=True)
    counters = None
    for e in by(ev.IMU_COUNTERS):
        counters = {k: v for k, v in e.items() if k not in ("t", "wall", "event")}
    ends = by(ev.RUN_END)
    return Run(
        path=path, events=events, starts=by(ev.RUN_START), end=ends[-1] if ends else None,
        measurements=by(ev.MEASUREMENT), windows=by(ev.WINDOW), steps=[steps[k] for k in order],
        faults=by(ev.FAULT), checks=by(ev.CHECK), logs=by(ev.LOG), states=by(ev.STATE),
        safe_states=by(ev.SAFE_STATE), counters=counters, notes=notes,
    )


def read_text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
