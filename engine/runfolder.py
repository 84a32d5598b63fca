"""The run folder (docs/run-folder.md): the raw record a run leaves on disk as it goes.

`journal.jsonl` gets one JSON object per event, written through to the OS at once (a SIGKILL loses
nothing already written) and fsynced at every step boundary and fault (a power cut loses at most the
current step). `samples.csv` gets the IMU's samples in blocks: the runtime hands over the arrays of
each scan's batch and the writer formats a block at a time, flushed at least once a second of station
time. Both files are only ever appended to; `repair()` cuts a line that a kill left half-written, so
that `tiltlab resume` appends to whole lines.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from . import events as journal_events
from .diagnostics import Diagnostic, DiagnosticError, Loc

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock, the rest works
    fcntl = None

JOURNAL = "journal.jsonl"
SAMPLES = "samples.csv"
SAMPLES_BIN = "samples.bin"  # binary twin of samples.csv for the reports (docs/run-folder.md)
BIN_ROW = 48  # six little-endian float64
SAMPLES_HEADER = "seq,t_s,ax_g,ay_g,az_g,temp_degC\n"
_ROW = "%d,%.6f,%.10g,%.10g,%.10g,%.3f\n"


def utc_stamp(now: datetime | None = None) -> str:
    return (now or datetime.now(timezone.utc)).strftime("%Y%m%dT%H%M%SZ")


def wall_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def new_run_dir(out: str | Path, procedure: str, now: datetime | None = None) -> Path:
    """`out/<UTC time>-<procedure>/`, created; a second run in the same second gets `-2`, `-3`, …"""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", procedure).strip("-") or "procedure"
    base = f"{utc_stamp(now)}-{safe}"
    for n in range(1, 1000):
        path = out / (base if n == 1 else f"{base}-{n}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise OSError(f"cannot create a run folder under {out}")


def copy_sources(run_dir: Path, procedure_file: str | Path, station_file: str | Path) -> None:
    """Byte-exact copies, so a run folder says exactly what ran and on what."""
    shutil.copyfile(procedure_file, run_dir / "procedure.yaml")
    shutil.copyfile(station_file, run_dir / "station.yaml")


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, tuple)):
        return list(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _finite(o):
    """JSON has no NaN/inf; the journal writes them as null rather than producing invalid JSON."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    return o


class RunFolderBusy(OSError):
    """Another process is writing this run folder (its journal is locked)."""


def _lock(f, path) -> None:
    if fcntl is None:
        return
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise RunFolderBusy(f"{path}: another tiltlab process is writing this run") from None


def is_busy(run_dir: str | Path) -> bool:
    """True while a run writes to the folder. The lock dies with its process, SIGKILL included."""
    path = Path(run_dir) / JOURNAL
    if fcntl is None or not path.exists():
        return False
    with open(path, "a", encoding="utf-8") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return False


class Journal:
    """Append-only JSON-lines event log. Every event is written through to the OS immediately.

    The writer holds an exclusive lock on the file while it is open, so that `tiltlab resume` can
    tell a run that is still going from one that was killed.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f = open(self.path, "a", encoding="utf-8")
        _lock(self._f, self.path)
        self.events = 0

    def write(self, event: str, t: float, **fields) -> dict:
        journal_events.check(event, fields)  # every event is one of engine/events.py, with its fields
        record = {"t": round(float(t), 6), "wall": wall_iso(), "event": event, **fields}
        self._f.write(json.dumps(_finite(record), default=_json_default, ensure_ascii=False) + "\n")
        self._f.flush()
        self.events += 1
        return record

    def sync(self) -> None:
        """Step boundaries and faults: the journal is on the disk, not only in the page cache."""
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())

    def close(self) -> None:
        if not self._f.closed:
            self.sync()
            self._f.close()


class SampleWriter:
    """samples.csv, appended in blocks. `add()` is called once per scan with that scan's batch."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._f = open(self.path, "a", encoding="ascii", newline="")
        if new:
            self._f.write(SAMPLES_HEADER)
            self._f.flush()
        # The binary twin is kept only if it holds every row from the first on: a run folder that
        # has none (made before it existed) does not get one that starts half-way.
        bin_path = self.path.with_name(SAMPLES_BIN)
        self._bin = open(bin_path, "ab") if new or bin_path.exists() else None
        self._pending: list[tuple] = []
        self.count = 0  # rows handed over by this writer (this process)
        self.written = 0  # rows on disk (flushed)

    def add(self, seq: np.ndarray, t: np.ndarray, accel: np.ndarray, temp: np.ndarray) -> None:
        n = seq.shape[0]
        if n:
            # references only: the arrays are new per batch, and the block is built at flush time
            self._pending.append((seq, t, accel, temp))
            self.count += n

    def flush(self) -> None:
        if self._pending:
            p = self._pending
            n = sum(x[0].shape[0] for x in p)
            rows = np.empty((n, 6))
            rows[:, 0] = np.concatenate([x[0] for x in p])
            rows[:, 1] = np.concatenate([x[1] for x in p])
            rows[:, 2:5] = np.concatenate([x[2] for x in p])
            rows[:, 5] = np.concatenate([x[3] for x in p])
            # t_s to the microsecond, as the CSV prints it, so both files select the same windows
            rows[:, 1] = np.round(rows[:, 1], 6)
            self._pending = []
            # One format operation for the whole block: per-row Python formatting would cost more
            # than the rest of the scan loop together at 200 Hz.
            self._f.write((_ROW * rows.shape[0]) % tuple(rows.ravel().tolist()))
            self.written += rows.shape[0]
            self._f.flush()
            if self._bin is not None:  # after the CSV: the CSV is the record, the twin follows it
                rows.astype("<f8").tofile(self._bin)
                self._bin.flush()
        else:
            self._f.flush()

    def sync(self) -> None:
        self.flush()
        if not self._f.closed:
            os.fsync(self._f.fileno())

    def close(self) -> None:
        if not self._f.closed:
            self.sync()
            self._f.close()
        if self._bin is not None and not self._bin.closed:
            self._bin.close()


# ---------------------------------------------------------------- reading back


class JournalDamaged(ValueError):
    """A journal line that is not a whole JSON event, with whole events after it: the file was
    damaged (not cut by a kill, which only ever tears the last line). `line` is 1-based."""

    def __init__(self, path, line: int, why: str):
        super().__init__(f"{path}:{line}: {why}")
        self.path, self.line, self.why = Path(path), line, why


def scan_journal(path: str | Path) -> tuple[list[dict], int, tuple[int, str] | None]:
    """(events, bytes of whole events from the start, first damaged line followed by a good one).

    The tail after the last whole event (a line a kill cut, or several lines a power cut left as
    garbage) is not damage: `repair()` cuts it. A bad line with a good event after it is damage,
    returned as (line number, why) and never skipped: the events after it cannot be trusted to
    follow from the ones before.
    """
    events: list[dict] = []
    good_end = 0
    bad: tuple[int, str] | None = None
    damage: tuple[int, str] | None = None
    offset = 0
    with open(path, "rb") as f:
        for n, raw in enumerate(f, start=1):
            offset += len(raw)
            ev, why = _parse_event(raw)
            if why == "blank":
                continue
            if ev is None:
                bad = bad or (n, why)
                continue
            if bad is not None and damage is None:
                damage = bad
            events.append(ev)
            good_end = offset
    return events, good_end, damage


def _parse_event(raw: bytes) -> tuple[dict | None, str]:
    if not raw.endswith(b"\n"):
        return None, "the line is cut (no end of line)"
    if not raw.strip():
        return None, "blank"
    try:
        ev = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None, "not a JSON object"
    if not isinstance(ev, dict) or "event" not in ev:
        return None, "not a journal event (a JSON object with an 'event')"
    return ev, ""


def read_journal(path: str | Path) -> list[dict]:
    """All whole events. A torn tail (what a kill or a full disk leaves) is ignored, and repair()
    removes it before appending; a damaged line with events after it raises JournalDamaged."""
    events, _, damage = scan_journal(path)
    if damage is not None:
        raise JournalDamaged(path, *damage)
    return events


def read_samples(path: str | Path) -> dict[str, np.ndarray]:
    """samples.csv as arrays: seq (int64), t, ax, ay, az, temp; a cut last line is ignored."""
    with open(path, encoding="ascii") as f:
        header = f.readline()
        if header != SAMPLES_HEADER:
            raise ValueError(f"{path}: not a tiltlab samples file (header {header!r})")
        text = f.read()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    if not text:
        data = np.empty((0, 6))
    else:
        data = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2)
    return {"seq": data[:, 0].astype(np.int64), "t": data[:, 1], "ax": data[:, 2], "ay": data[:, 3],
            "az": data[:, 4], "temp": data[:, 5]}


def _cut_partial_line(path: Path) -> int:
    """Truncate a file after its last newline; returns the bytes removed."""
    if not path.exists():
        return 0
    size = path.stat().st_size
    if size == 0:
        return 0
    with open(path, "rb+") as f:
        # A kill can only cut the last line, and a line is far shorter than 64 KiB.
        back = min(size, 65536)
        f.seek(size - back)
        tail = f.read(back)
        keep = tail.rfind(b"\n")
        if keep >= 0:
            new_size = size - back + keep + 1
        else:
            new_size = 0 if back == size else size
        if new_size != size:
            f.truncate(new_size)
        return size - new_size


def repair(run_dir: str | Path) -> dict[str, int]:
    """Before appending to an interrupted run: drop half-written last lines of journal and samples,
    and bring samples.bin back to exactly the CSV's rows (a kill may leave it a block behind or a
    torn record ahead)."""
    run_dir = Path(run_dir)
    out = {JOURNAL: _cut_journal_tail(run_dir / JOURNAL), SAMPLES: _cut_partial_line(run_dir / SAMPLES)}
    _repair_bin(run_dir)
    return out


def _cut_journal_tail(path: Path) -> int:
    """Truncate the journal after its last whole event; returns the bytes removed. Refuses (raises
    JournalDamaged) a journal damaged before that, which must not be appended to."""
    if not path.exists():
        return 0
    _, good_end, damage = scan_journal(path)
    if damage is not None:
        raise JournalDamaged(path, *damage)
    size = path.stat().st_size
    if good_end < size:
        with open(path, "rb+") as f:
            f.truncate(good_end)
    return size - good_end


def _csv_rows(path: Path) -> int:
    n = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            n += chunk.count(b"\n")
    return max(0, n - 1)


def _repair_bin(run_dir: Path) -> None:
    b, csv = run_dir / SAMPLES_BIN, run_dir / SAMPLES
    if not b.exists() or not csv.exists():
        return
    n_csv = _csv_rows(csv)
    n_bin = b.stat().st_size // BIN_ROW
    if n_bin >= n_csv:
        with open(b, "rb+") as f:
            f.truncate(n_csv * BIN_ROW)
        return
    with open(csv, encoding="ascii") as f:
        lines = f.readlines()[1 + n_bin:]
    rows = np.loadtxt(lines, delimiter=",", ndmin=2)
    with open(b, "rb+") as f:
        f.truncate(n_bin * BIN_ROW)
        f.seek(0, os.SEEK_END)
        rows.astype("<f8").tofile(f)


def last_sample_time(path: str | Path) -> float | None:
    """t_s of the last complete row of samples.csv (to continue the clock after it on resume)."""
    path = Path(path)
    if not path.exists():
        return None
    with open(path, "rb") as f:
        size = f.seek(0, os.SEEK_END)
        back = min(size, 4096)
        f.seek(size - back)
        lines = f.read(back).split(b"\n")
    lines = [ln for ln in lines[:-1] if ln]  # the part after the last newline may be cut
    for ln in reversed(lines):
        parts = ln.split(b",")
        if len(parts) == 6:
            try:
                return float(parts[1])
            except ValueError:
                return None
    return None


# ---------------------------------------------------------------- what `tiltlab resume` checks

SOURCES = {"procedure.yaml": "procedure_sha256", "station.yaml": "station_sha256"}  # file -> run_start key
REPORTS = ("result.json", "report.md", "report.html")


def sha256_file(path: str | Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class SourceChange:
    """A copy in the run folder that is not what the journal says ran (`now` None: it is gone)."""

    file: str
    recorded: str
    now: str | None

    def describe(self) -> str:
        if self.now is None:
            return f"{self.file} is missing (the journal records sha256 {self.recorded[:12]}…)"
        return (f"{self.file} was changed after the run started: sha256 {self.now[:12]}…, "
                f"the journal records {self.recorded[:12]}…")


def source_changes(run_dir: str | Path, run_start: dict) -> list[SourceChange]:
    """The run folder's procedure.yaml and station.yaml against the hashes of `run_start` (the last
    segment's). A journal from before station_sha256 was recorded is checked on the procedure only."""
    out = []
    for name, key in SOURCES.items():
        recorded = run_start.get(key)
        if not recorded:
            continue
        path = Path(run_dir) / name
        now = sha256_file(path) if path.is_file() else None
        if now != recorded:
            out.append(SourceChange(name, str(recorded), now))
    return out


def _wall_epoch(wall) -> float | None:
    try:
        return datetime.fromisoformat(str(wall).replace("Z", "+00:00")).timestamp()
    except ValueError:
        return None


def stale_outputs(run_dir: str | Path, events: list[dict]) -> dict[str, str]:
    """The reports that do not describe the journal as it stands, with why: missing, written before
    the journal's last event (a kill between `run_end` and the reports, or a resumed segment whose
    reports never got written), or a result.json whose status is not the journal's."""
    run_dir = Path(run_dir)
    ends = [e for e in events if e.get("event") == "run_end"]
    status = str(ends[-1].get("status")) if ends else "incomplete"
    last_wall = _wall_epoch(events[-1].get("wall")) if events else None
    out: dict[str, str] = {}
    for name in REPORTS:
        path = run_dir / name
        if not path.is_file():
            out[name] = "missing"
            continue
        # `wall` is truncated to the millisecond, so a report written after the event is never older
        if last_wall is not None and path.stat().st_mtime < last_wall:
            out[name] = "older than the journal's last event"
            continue
        if name == "result.json":
            try:
                said = json.loads(path.read_text(encoding="utf-8")).get("status")
            except (OSError, ValueError, AttributeError):
                out[name] = "unreadable"
                continue
            if said != status:
                out[name] = f"says {said}, the journal says {status}"
    return out


# ---------------------------------------------------------------- where a run resumes


def resume_point(run_dir: Path, events: list[dict] | None = None):
    """What the journal says about an interrupted run: (ResumePoint, run_starts, last run_end, last t).
    Reads the journal unless its `events` are given (a damaged journal is a diagnostic, E504)."""
    from .runfolder import JOURNAL
    from .runtime import ResumePoint

    path = run_dir / JOURNAL
    if events is None:
        if not path.exists():
            raise not_a_run_folder(run_dir)
        events = read_journal_or_diagnostic(path)
    newer = journal_events.newer_than_known(events)
    if newer is not None:
        raise DiagnosticError(Diagnostic.at(Loc(str(path), 1, 1), "error", "E506",
                                            f"journal format {newer} is newer than this tiltlab resumes "
                                            f"({journal_events.FORMAT})", "resume it with a newer tiltlab"))
    starts = journal_events.of(events, journal_events.RUN_START)
    if not starts:
        raise DiagnosticError(Diagnostic.at(Loc(str(path), 1, 1), "error", "E502",
                                            "the journal has no run_start event"))
    last_start_index = max(i for i, e in enumerate(events) if e.get("event") == "run_start")
    ends = journal_events.of(events[last_start_index:], journal_events.RUN_END)
    step_ends = journal_events.of(events, journal_events.STEP_END)
    measurements = journal_events.of(events, journal_events.MEASUREMENT)
    last = step_ends[-1] if step_ends else None
    step = int(last["step"]) if last else 0
    pose = None
    if last is not None:
        from .model import FRAMES

        pose = tuple(math.radians(last["pose_deg"][f]) for f in FRAMES)
    imu_on = bool(last.get("imu_on", True)) if last else False
    superseded = tuple(int(m["id"]) for m in measurements if int(m["step"]) > step)
    next_id = max((int(m["id"]) for m in measurements), default=0) + 1
    point = ResumePoint(step=step, pose=pose, imu_on=imu_on, next_measurement=next_id,
                        resumed_from=str(run_dir), superseded=superseded,
                        variables=last.get("vars") if last else None)
    t_last = max((float(e.get("t", 0.0)) for e in events), default=0.0)
    return point, starts, ends[-1] if ends else None, t_last


def not_a_run_folder(run_dir) -> DiagnosticError:
    return DiagnosticError(Diagnostic.at(Loc(str(run_dir), 1, 1), "error", "E501",
                                         "not a run folder (no journal.jsonl)"))


def read_journal_or_diagnostic(path: Path) -> list[dict]:
    from .runfolder import JournalDamaged, read_journal

    try:
        return read_journal(path)
    except JournalDamaged as e:
        raise DiagnosticError(Diagnostic.at(
            Loc(str(path), e.line, 1), "error", "E504",
            f"the journal is damaged at line {e.line} ({e.why}) and has events after it; "
            "the point to resume from cannot be trusted",
            "a kill only ever cuts the last line: this file was damaged otherwise; start a new run "
            "(`tiltlab report` still reads the folder up to the damage)")) from None
