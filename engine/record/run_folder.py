"""The run folder (docs/run-folder.md): the raw record a run leaves on disk as it goes.

`journal.jsonl` gets one JSON object per event, written through to the OS at once as one whole line
(a SIGKILL loses nothing already written; a full disk loses the events it refuses, never a part of one).
In real time it is also fsynced at every step boundary, measurement and fault (a power cut loses at
most the current step); in virtual time only when the folder is closed, since a simulated run is
repeated in seconds (docs/decisions.md). `samples.rec` (engine/record/sample_file.py) gets the IMU's samples as fixed binary records in
blocks: the runtime hands over the arrays of each scan's batch and the writer packs a block at a time,
flushed at least once a second of station time. Both files are only ever appended to, in whole lines
and whole records; `repair()` cuts a line or record that a kill left half-written, so that `tiltlab
resume` appends to whole ones. A run folder made before samples.rec (samples.csv, perhaps with its
binary twin samples.bin) is read as it is and resumed in its own format (CsvSampleWriter).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from tiltlab.engine.base.strict_json import finite
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc
from tiltlab.engine.lang.source_yaml import read_source
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import load_station, parse_station
from tiltlab.engine.record import events as journal_events
from tiltlab.engine.record import sample_file as samplefile

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock, the rest works
    fcntl = None

JOURNAL = "journal.jsonl"
SAMPLES = samplefile.NAME  # samples.rec: the sample file a run writes (docs/run-folder.md)
# a station with several units (`imus:`): units/<name>/samples.rec holds each unit's after the first
UNITS_DIR = "units"
# Run folders made before samples.rec: the CSV was the record, samples.bin its headerless twin
SAMPLES_CSV = "samples.csv"
SAMPLES_BIN = "samples.bin"
BIN_ROW = 48  # the twin's record: six little-endian float64
SAMPLES_HEADER = samplefile.CSV_HEADER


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


def copy_sources(run_dir: Path, procedure_file: str | Path, station_file: str | Path,
                 inputs: dict | None = None) -> None:
    """Byte-exact copies, so a run folder says exactly what ran and on what: the procedure, the
    station, and the files the station names ({role: path}, as the caller finds them: the session's
    station_inputs), as STATION_INPUTS."""
    shutil.copyfile(procedure_file, run_dir / "procedure.yaml")
    shutil.copyfile(station_file, run_dir / "station.yaml")
    for role, path in (inputs or {}).items():
        shutil.copyfile(path, run_dir / STATION_INPUTS[role])


def run_copies(run_dir: str | Path) -> dict:
    """{role: path} of the run folder's copies of its station's files (a folder from before them: {})."""
    run_dir = Path(run_dir)
    return {role: run_dir / name for role, name in STATION_INPUTS.items() if (run_dir / name).is_file()}


def load_run_station(run_dir: str | Path):
    """The run folder's station copy, reading the files it names from the folder's copies of them
    (STATION_INPUTS) where the run made them; a folder from before them resolves them as written.
    There a relative `imu.noise.from:` names a file beside the original station, not beside the
    copy: when the copy's own place cannot resolve it (E210), the copy is read as if it stood where
    the run found it (run_start's `station_file`). DiagnosticError when it does not load."""
    run_dir = Path(run_dir)
    copies = run_copies(run_dir)
    try:
        return load_station(run_dir / "station.yaml", copies=copies)
    except DiagnosticError as e:
        if "noise_from" in copies or not any(d.code == "E210" for d in e.diagnostics):
            raise
        original = _original_station_file(run_dir)
        if original is None:
            raise
        try:
            return parse_station(read_source(run_dir / "station.yaml"), original, copies=copies)
        except DiagnosticError:
            raise e from None  # the copy's own diagnostic: the original place does not resolve it either


def _original_station_file(run_dir: Path) -> str | None:
    """The station file the run read (its first run_start's `station_file`), None when unknown."""
    try:
        with open(run_dir / JOURNAL, encoding="utf-8") as f:
            start = json.loads(f.readline())
    except (OSError, ValueError):
        return None
    original = start.get("station_file") if isinstance(start, dict) else None
    return str(original) if original else None


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, tuple)):
        return list(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


class RunFolderBusy(OSError):
    """Another process is writing this run folder (its journal is locked)."""


def _lock(fd: int, path) -> None:
    if fcntl is None:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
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


class _AppendFile:
    """A file appended to in whole records: a record is written entirely or not at all. A write
    that fails part-way (a full disk) is cut back to the end of the last whole record, so the file
    never holds a torn record that later records would follow (docs/run-folder.md)."""

    def __init__(self, path: Path):
        self.path = path
        self.fd: int | None = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        self.size = os.fstat(self.fd).st_size

    def append(self, data: bytes) -> None:
        view = memoryview(data)
        try:
            while view:
                n = os.write(self.fd, view)
                view = view[n:]
        except OSError:
            try:
                os.ftruncate(self.fd, self.size)
            except OSError:
                pass
            raise
        self.size += len(data)

    @property
    def closed(self) -> bool:
        return self.fd is None

    def sync(self) -> None:
        if self.fd is not None:
            os.fsync(self.fd)

    def close(self) -> None:
        if self.fd is not None:
            fd, self.fd = self.fd, None
            os.close(fd)


class _AppendWriter:
    """A writer of one _AppendFile (`self._file`): `sync()` puts it on the disk, `close()` syncs and
    closes it, once."""

    _file: _AppendFile

    def sync(self) -> None:
        """On the disk, not only in the page cache (the journal at step boundaries and faults)."""
        self._file.sync()

    def close(self) -> None:
        if not self._file.closed:
            try:
                self.sync()
            finally:
                self._file.close()


class Journal(_AppendWriter):
    """Append-only JSON-lines event log. Every event is written through to the OS immediately, as
    one whole line: an event that cannot be written (a full disk) leaves no part of itself, is
    listed in `lost`, and the write raises OSError.

    The writer holds an exclusive lock on the file while it is open, so that `tiltlab resume` can
    tell a run that is still going from one that was killed.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._file = _AppendFile(self.path)
        _lock(self._file.fd, self.path)
        self.events = 0
        self.last: dict | None = None  # the last event written whole
        self.lost: list[str] = []  # names of the events that could not be written
        self.error: str | None = None  # why (the first failure)

    def write(self, event: str, t: float, **fields) -> dict:
        journal_events.check(event, fields)  # every event is one of engine/record/events.py, with its fields
        record = {"t": round(float(t), 6), "wall": wall_iso(), "event": event, **fields}
        line = json.dumps(finite(record), default=_json_default, ensure_ascii=False) + "\n"  # NaN/inf as null
        try:
            self._file.append(line.encode("utf-8"))
        except OSError as e:
            self.lost.append(event)
            self.error = self.error or (e.strerror or str(e))
            raise
        self.events += 1
        self.last = record
        return record

    def losses(self) -> list[str]:
        """What this writer could not write, for the run summary's NOT RECORDED."""
        if not self.lost:
            return []
        names = ", ".join(self.lost[:6]) + (f", … {len(self.lost) - 6} more" if len(self.lost) > 6 else "")
        return [f"{JOURNAL}: {len(self.lost)} event(s) not written ({names}): {self.error}"]


class _SampleBlocks(_AppendWriter):
    """What both sample writers share: the scan's batches kept by reference until a flush, a block
    appended whole or not at all, and the count of what a full disk refused."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.name = self.path.name
        self._pending: list[tuple] = []
        self.count = 0  # samples handed over by this writer (this process)
        self.written = 0  # samples on disk (flushed)
        self.lost = 0  # samples handed over that could not be written
        self.lost_span: list[float] | None = None  # [first, last] t_s of the lost samples
        self.error: str | None = None

    def add(self, seq: np.ndarray, t: np.ndarray, accel: np.ndarray, temp: np.ndarray,
            gyro: np.ndarray | None = None) -> None:
        """One batch; `gyro` (rad/s) is recorded where the file's layout has gyro fields."""
        n = seq.shape[0]
        if n:
            # references only: the arrays are new per batch, and the block is built at flush time
            self._pending.append((seq, t, accel, temp, gyro))
            self.count += n

    def _append(self, data: bytes, n: int, t_first: float, t_last: float) -> None:
        """One block of n samples, written whole or not at all (then counted lost; OSError raised)."""
        try:
            self._file.append(data)
        except OSError as e:
            self.lost += n
            self.lost_span = [t_first if self.lost_span is None else self.lost_span[0], t_last]
            self.error = self.error or (e.strerror or str(e))
            raise
        self.written += n

    def sync(self) -> None:
        self.flush()
        self._file.sync()

    def losses(self) -> list[str]:
        if not self.lost:
            return []
        a, b = self.lost_span
        return [f"{self.name}: {self.lost} sample(s) received and not written (t {a:.3f}–{b:.3f} s): {self.error}"]


class SampleWriter(_SampleBlocks):
    """samples.rec, appended in blocks of fixed binary records (engine/record/sample_file.py). `add()` is
    called once per scan with that scan's batch; `flush()` packs the pending batches into one block
    and appends it with one write.

    A block is written whole or not at all (a full disk): its samples are counted in `lost` (with
    their time span), the file is cut back to its last whole record, and flush raises OSError."""

    def __init__(self, path: str | Path, gyro: bool = False):
        """`gyro`: a new file gets the gyro fields (v2, a station with a gyro triad); an existing one
        keeps its own layout, so a resumed run appends records like those before."""
        super().__init__(path)
        self.layout = samplefile.V2 if gyro else samplefile.V1
        new = not self.path.exists() or self.path.stat().st_size == 0
        if not new:
            # appending after a torn record would shift every later one: cut it (resume's repair()
            # already has; this keeps any other caller from misaligning the file)
            _cut_torn_record(self.path)
            layout, n = samplefile.layout_and_count(self.path)
            if n == 0:  # no record yet (a kill in the first write): the header is this writer's
                with open(self.path, "rb+") as f:
                    f.write(self.layout.header)
                    f.truncate(samplefile.HEADER_BYTES)
            else:
                self.layout = layout
        self._file = _AppendFile(self.path)
        if new:
            self._file.append(self.layout.header)

    def flush(self) -> None:
        if not self._pending:
            return
        p, self._pending = self._pending, []
        gyro = None
        if len(p) == 1:
            seq, t, accel, temp, gyro = p[0]
        else:
            seq, t, accel, temp = (np.concatenate([x[k] for x in p]) for k in range(4))
            if self.layout.gyro and any(x[4] is not None for x in p):
                # a batch without gyro readings (a link that sent none) is recorded as NaN
                gyro = np.concatenate([x[4] if x[4] is not None else np.full((x[0].shape[0], 3), np.nan) for x in p])
        self._append(samplefile.pack(seq, t, accel, temp, gyro, self.layout), seq.shape[0],
                     round(float(t[0]), 6), round(float(t[-1]), 6))


class CsvSampleWriter(_SampleBlocks):
    """samples.csv, appended in blocks: the writer of run folders made before samples.rec, which
    `tiltlab resume` continues in their own format. `add()` is called once per scan with its batch.

    A block is written whole or not at all (a full disk): its rows are counted in `lost` (with their
    time span), the file keeps only whole rows, and flush raises OSError. samples.bin follows the
    CSV; if the twin cannot be written it is no longer written (readers then use the CSV)."""

    def __init__(self, path: str | Path):
        super().__init__(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._file = _AppendFile(self.path)
        if new:
            self._file.append(SAMPLES_HEADER.encode("ascii"))
        # The binary twin is kept only if it holds every row from the first on: a run folder that
        # has none (made before it existed) does not get one that starts half-way.
        bin_path = self.path.with_name(SAMPLES_BIN)
        self._bin = _AppendFile(bin_path) if new or bin_path.exists() else None

    def flush(self) -> None:
        if not self._pending:
            return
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
        text = samplefile.format_csv(*rows.T)
        self._append(text.encode("ascii"), n, float(rows[0, 1]), float(rows[-1, 1]))
        if self._bin is not None:  # after the CSV: the CSV is the record, the twin follows it
            try:
                self._bin.append(rows.astype("<f8").tobytes())
            except OSError:
                self._bin.close()
                self._bin = None

    def close(self) -> None:
        was_open = not self._file.closed
        try:
            super().close()
        finally:
            if was_open and self._bin is not None:
                self._bin.close()


def samples_path(run_dir: str | Path) -> Path:
    """The folder's sample file: samples.rec, or samples.csv in a folder made before it (one that
    has samples.csv and no samples.rec); samples.rec for a new folder."""
    run_dir = Path(run_dir)
    rec, csv = run_dir / SAMPLES, run_dir / SAMPLES_CSV
    return csv if csv.exists() and not rec.exists() else rec


def open_sample_writer(run_dir: str | Path, gyro: bool = False):
    """The writer that appends to the folder's samples in its own format: samples.rec (with gyro
    fields for a station with a gyro triad, `gyro`, when the folder has none yet), or (a folder made
    before it, resumed) samples.csv and its twin (docs/decisions.md), which have no gyro fields."""
    path = samples_path(run_dir)
    return CsvSampleWriter(path) if path.name == SAMPLES_CSV else SampleWriter(path, gyro=gyro)


def _is_csv(path: Path) -> bool:
    return path.suffix == ".csv"


def sample_count(path: str | Path) -> int:
    """Whole samples in a sample file (samples.rec or samples.csv); 0 when it does not exist."""
    path = Path(path)
    if not path.exists():
        return 0
    return _csv_rows(path) if _is_csv(path) else samplefile.count(path)


def describe_kept(run_dir: str | Path) -> list[str]:
    """What the run folder holds, read back from the disk: for the summary of a run whose record is
    not complete, so that it says exactly what was kept."""
    run_dir = Path(run_dir)
    out = []
    path = run_dir / JOURNAL
    if path.exists():
        events, good_end, damage = scan_journal(path)
        size = path.stat().st_size
        if events:
            last = events[-1]
            end = "" if any(e.get("event") == "run_end" for e in events[-1:]) else \
                "; no run_end after it (the reports call the run incomplete)"
            out.append(f"{JOURNAL}: {len(events)} whole event(s), the last `{last.get('event')}` at "
                       f"t {float(last.get('t', 0.0)):.3f} s{end}"
                       + (f"; {size - good_end} byte(s) of a torn tail" if good_end < size else ""))
        else:
            out.append(f"{JOURNAL}: no whole event")
    spath = samples_path(run_dir)
    if spath.exists():
        rows = sample_count(spath)
        t_last = last_sample_time(spath)
        torn = "" if _is_csv(spath) else _torn_bytes(spath)
        out.append(f"{spath.name}: {rows} sample(s)" + (f", the last at t {t_last:.3f} s" if t_last is not None else "")
                   + (f"; {torn} byte(s) of a torn record" if torn else ""))
    for name in REPORTS:
        if (run_dir / name).is_file():
            out.append(f"{name}: written")
    left = sorted(p.name for p in run_dir.glob("*.tmp"))
    if left:
        out.append("left over: " + ", ".join(left))
    return out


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
    """A sample file as arrays: seq (int64), t, ax, ay, az, temp, and gx, gy, gz (deg/s) from a
    samples.rec with gyro fields. samples.rec: its whole records (a torn last one is ignored);
    samples.csv (older folders): its rows, a cut last line ignored. A run folder for `path` reads the
    folder's sample file (samples_path)."""
    path = Path(path)
    if path.is_dir():
        path = samples_path(path)
    if not _is_csv(path):
        r = samplefile.read(path)
        out = {"seq": r["seq"], "t": r["t_s"], "ax": r["ax_g"], "ay": r["ay_g"], "az": r["az_g"],
               "temp": r["temp_degC"]}
        if "gx_dps" in r.dtype.names:
            out.update(gx=r["gx_dps"], gy=r["gy_dps"], gz=r["gz_dps"])
        return out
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
    """Before appending to an interrupted run: drop the half-written last line of the journal and
    the torn last record of samples.rec and of each unit's units/<name>/samples.rec ({file: bytes
    removed}). An older folder's samples.csv loses
    its half-written last line, and its samples.bin is brought back to exactly the CSV's rows (a
    kill may leave it a block behind or a torn record ahead)."""
    run_dir = Path(run_dir)
    spath = samples_path(run_dir)
    out = {JOURNAL: _cut_journal_tail(run_dir / JOURNAL)}
    if _is_csv(spath):
        out[SAMPLES_CSV] = _cut_partial_line(spath)
        _repair_bin(run_dir)
    else:
        out[SAMPLES] = _cut_torn_record(spath)
    # a station with several units: each unit's own samples.rec after the first (docs/run-folder.md)
    for path in sorted((run_dir / UNITS_DIR).glob(f"*/{SAMPLES}")):
        out[f"{UNITS_DIR}/{path.parent.name}/{SAMPLES}"] = _cut_torn_record(path)
    return out


def _torn_bytes(path: Path) -> int:
    """Bytes after the last whole record of samples.rec (a write a kill cut)."""
    size = path.stat().st_size
    if size <= samplefile.HEADER_BYTES:
        return 0
    with open(path, "rb") as f:
        layout = samplefile.check_header(path, f.read(samplefile.HEADER_BYTES))
    return size - samplefile.whole_end(size, layout)


def _cut_torn_record(path: Path) -> int:
    """Truncate samples.rec to its whole records (a header a kill cut is written whole again)."""
    if not path.exists():
        return 0
    size = path.stat().st_size
    with open(path, "rb+") as f:
        layout = samplefile.check_header(path, f.read(samplefile.HEADER_BYTES))
        if size < samplefile.HEADER_BYTES:
            f.seek(0)
            f.write(layout.header)
            return 0
        keep = samplefile.whole_end(size, layout)
        if keep != size:
            f.truncate(keep)
    return size - keep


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
    b, csv = run_dir / SAMPLES_BIN, run_dir / SAMPLES_CSV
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
    """t_s of the last whole sample of a sample file (to continue the clock after it on resume):
    the last whole record of samples.rec, or the last complete row of an older samples.csv."""
    path = Path(path)
    if not path.exists():
        return None
    if not _is_csv(path):
        layout, n = samplefile.layout_and_count(path)
        if n == 0:
            return None
        with open(path, "rb") as f:
            f.seek(samplefile.HEADER_BYTES + (n - 1) * layout.record_bytes)
            rec = np.frombuffer(f.read(layout.record_bytes), dtype=layout.dtype)
        return float(rec["t_s"][0])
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

# the files the station names, copied byte for byte at the start (role -> name in the folder): the
# noise model (`imu.noise.from:`) the run was checked and is reported with, the calibration
# (`imu.calibration:`) its readings were corrected by, whatever becomes of the files they named
STATION_INPUTS = {"noise_from": "noise-from.json", "imu_calibration": "imu-calibration.json"}
SOURCES = {"procedure.yaml": "procedure_sha256", "station.yaml": "station_sha256",
           **{name: f"{role}_sha256" for role, name in STATION_INPUTS.items()}}  # file -> run_start key
REPORTS = ("result.json", "report.md", "report.html")


def sha256_file(path: str | Path) -> str:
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


@dataclass(frozen=True)
class ResumePoint:
    """Where a resumed run starts: after `step`, at the commanded `pose` (rad), IMU on or off."""

    step: int
    pose: tuple[float, float, float] | None
    imu_on: bool
    next_measurement: int = 1  # measurements are numbered from 1, as steps and repeats
    resumed_from: str | None = None
    superseded: tuple[int, ...] = ()
    variables: dict | None = None  # `set` variables at that step's end (the executor's encode_vars form)


def resume_point(run_dir: Path, events: list[dict] | None = None):
    """What the journal says about an interrupted run: (ResumePoint, run_starts, last run_end, last t).
    Reads the journal unless its `events` are given (a damaged journal is a diagnostic, E504)."""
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
    try:
        return read_journal(path)
    except JournalDamaged as e:
        raise DiagnosticError(Diagnostic.at(
            Loc(str(path), e.line, 1), "error", "E504",
            f"the journal is damaged at line {e.line} ({e.why}) and has events after it; "
            "the point to resume from cannot be trusted",
            "a kill only ever cuts the last line: this file was damaged otherwise; start a new run "
            "(`tiltlab report` still reads the folder up to the damage)")) from None
