"""Reading a run's IMU samples fast: `samples.rec`, or an older run folder's `samples.csv` (or its
binary twin `samples.bin` when present).

A run writes its samples as fixed binary records (`samples.rec`, engine/record/sample_file.py and
docs/run-folder.md): a 128-byte header, then 48-byte little-endian records of SAMPLE_DTYPE, which
are memory-mapped here at no parsing cost. A numpy user reads one with `read(path)` (or
`np.fromfile(path, dtype=SAMPLE_DTYPE, offset=HEADER_BYTES)`), a pandas user with
`pd.DataFrame(read(path))`.

Run folders made before samples.rec hold `samples.csv` (~700 MB for 10^7 samples, slow to parse
even with numpy's C `loadtxt`) and often `samples.bin`: raw little-endian float64
records of the six CSV columns, used only when it agrees with the CSV's last row (so a stale or torn
side file never silently replaces the data), else the CSV is parsed in chunks.
"""

from __future__ import annotations

import io
import os
from dataclasses import field
from pathlib import Path

import numpy as np

from tiltlab.engine.base.frozen import record
from tiltlab.engine.record import sample_file as samplefile
from tiltlab.engine.record.sample_file import (  # noqa: F401 (the API)
    HEADER_BYTES,
    SAMPLE_DTYPE,
    SampleFileError,
    read,
)
from tiltlab.reports.analysis import timeindex

COLUMNS = samplefile.COLUMNS
REC_NAME = samplefile.NAME
BIN_NAME = "samples.bin"  # older folders: the CSV's headerless twin
CSV_NAME = "samples.csv"
RECORD = np.dtype("<f8")  # one record = len(COLUMNS) of these
RECORD_BYTES = RECORD.itemsize * len(COLUMNS)
CACHE_MIN_ROWS = 200_000  # below this the CSV parses in well under a second; no side file is made


class SamplesError(ValueError):
    """A sample file is unreadable; the message says which file (and line, for a CSV)."""


@record
class Samples:
    """All samples of a run, in arrival order. Arrays may be memory-mapped views (read-only)."""

    seq: np.ndarray  # int64 (samples.rec), or float64 holding integers (an older folder's CSV)
    t: np.ndarray  # s, engine clock
    accel: np.ndarray  # (n, 3) g; may be a strided view of the record matrix
    temp: np.ndarray
    source: str = ""  # "samples.rec" | "samples.bin" | "samples.csv" | "" (no samples)
    notes: list[str] = field(default_factory=list)
    gyro: np.ndarray | None = None  # (n, 3) deg/s from a samples.rec with gyro fields, else None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def empty(cls, note: str = "") -> "Samples":
        m = np.empty((0, 6))
        return cls(m[:, 0], m[:, 1], m[:, 2:5], m[:, 5], "", [note] if note else [])

    @classmethod
    def from_rec(cls, path: Path) -> "Samples":
        """samples.rec memory-mapped: views of its records, nothing copied."""
        try:
            m, seq = samplefile.matrix(path)
        except SampleFileError as e:
            raise SamplesError(str(e)) from None
        return cls(seq, m[:, 1], m[:, 2:5], m[:, 5], REC_NAME, [], m[:, 6:9] if m.shape[1] == 9 else None)

    @classmethod
    def from_matrix(cls, m: np.ndarray, source: str, notes=None) -> "Samples":
        return cls(m[:, 0], m[:, 1], m[:, 2:5], m[:, 5], source, list(notes or []))

    def __reduce_ex__(self, protocol):
        """Pickled as the file it maps where it is samples.rec memory-mapped whole (from_rec): the
        figure worker maps the same records from the page cache instead of receiving 48 bytes a sample
        through a pipe (36 MB for the staircase). Its size and mtime go with it, so a file
        that changed meanwhile refuses to load (the worker then fails and the parent draws the
        figures itself). Any other Samples is pickled by value."""
        mapped = _mapped_rec(self)
        if mapped is None:
            return super().__reduce_ex__(protocol)
        path, rows = mapped
        st = os.stat(path)
        return _reopen_rec, (path, rows, st.st_size, st.st_mtime_ns, list(self.notes))

    def window(self, t0: float, t1: float) -> slice:
        """Index range of the samples with t0 <= t <= t1 (t is non-decreasing in arrival order)."""
        # a few pages of a long memory-mapped column, not a binary search's (timeindex.py)
        i0 = int(timeindex.search(self.t, np.array([t0]), "left")[0])
        i1 = int(timeindex.search(self.t, np.array([t1]), "right")[0])
        return slice(i0, max(i0, i1))

    def rate(self) -> float | None:
        """Median sample rate (Hz) from the time stamps, robust to gaps."""
        n = len(self)
        if n < 3:
            return None
        k = min(n, 100_001)
        dt = np.diff(np.asarray(self.t[:k]))
        dt = dt[dt > 0]
        return float(1.0 / np.median(dt)) if dt.size else None


def _mapped_rec(s: Samples) -> tuple[str, int] | None:
    """(path, rows) when s is exactly Samples.from_rec(path) of a file of that many records: its four
    arrays the views from_rec makes of one read-only np.memmap of the whole file."""
    m = getattr(s.t, "base", None)
    if s.source != REC_NAME or not isinstance(m, np.memmap) or m.mode != "r" or not m.filename:
        return None
    if m.offset != HEADER_BYTES or m.ndim != 2 or m.shape[1] not in (6, 9) or m.dtype != RECORD:
        return None
    expected = (m[:, 0].view("<i8"), m[:, 1], m[:, 2:5], m[:, 5])
    for a, e in zip((s.seq, s.t, s.accel, s.temp), expected):
        if (a.__array_interface__["data"][0] != e.__array_interface__["data"][0] or a.shape != e.shape
                or a.strides != e.strides or a.dtype != e.dtype):
            return None
    return m.filename, int(m.shape[0])


def _reopen_rec(path: str, rows: int, size: int, mtime_ns: int, notes: list) -> Samples:
    st = os.stat(path)
    if (st.st_size, st.st_mtime_ns) != (size, mtime_ns):
        raise SamplesError(f"{path}: changed since it was read (size or time): its samples are not sent this way")
    s = Samples.from_rec(Path(path))
    if len(s) != rows:
        raise SamplesError(f"{path}: {len(s)} records where {rows} were read")
    s.notes = list(notes)
    return s


def load_samples(run_dir: str | Path, *, cache: bool = False) -> Samples:
    """The run's samples: samples.rec; in an older folder without it, samples.bin when it agrees with
    samples.csv, else samples.csv parsed.

    `cache`: after parsing a large CSV, write samples.bin so that the next report is fast (the check
    against the CSV's last row keeps a cache that a later `tiltlab resume` made stale from being used).
    """
    run_dir = Path(run_dir)
    rec = run_dir / REC_NAME
    if rec.exists():
        return Samples.from_rec(rec)
    csv = run_dir / CSV_NAME
    binf = run_dir / BIN_NAME
    if binf.exists():
        m, note = _try_bin(binf, csv)
        if m is not None:
            return Samples.from_matrix(m, BIN_NAME, [note] if note else [])
        notes = [note]
    else:
        notes = []
    if not csv.exists():
        return Samples.empty(f"{REC_NAME} is missing: no samples were recorded")
    m = parse_csv(csv)
    if cache and m.shape[0] >= CACHE_MIN_ROWS:
        try:
            write_bin(run_dir, m)
            notes.append(f"parsed {CSV_NAME} and wrote {BIN_NAME} beside it, so the next report reads it fast")
        except OSError:
            pass
    return Samples.from_matrix(m, CSV_NAME, notes)


def _try_bin(binf: Path, csv: Path) -> tuple[np.ndarray | None, str]:
    size = binf.stat().st_size
    rows = size // RECORD_BYTES
    if rows == 0:
        return None, f"{BIN_NAME} is empty; read {CSV_NAME}"
    m = np.memmap(binf, dtype=RECORD, mode="r", shape=(rows, len(COLUMNS)))
    note = "" if size % RECORD_BYTES == 0 else f"{BIN_NAME} ends in a torn record; used its {rows} whole rows"
    last = _last_csv_row(csv) if csv.exists() else None
    if last is None:
        return m, note
    # Compare on the printed precision: t_s has 6 decimals, seq is exact.
    b = m[rows - 1]
    if int(b[0]) == int(last[0]) and abs(float(b[1]) - last[1]) <= 1e-6 + 1e-12 * abs(last[1]):
        return m, note
    # The CSV may have one flush more (or less) than the side file: find the CSV's last seq in it.
    return None, (f"{BIN_NAME} does not end where {CSV_NAME} ends (seq {int(b[0])} vs {int(last[0])}); "
                  f"parsed {CSV_NAME} instead")


def _last_csv_row(csv: Path) -> tuple[float, float] | None:
    with open(csv, "rb") as f:
        f.seek(0, os.SEEK_END)
        end = f.tell()
        f.seek(max(0, end - 4096))
        tail = f.read()
    lines = [ln for ln in tail.split(b"\n") if ln.strip()]
    for ln in reversed(lines):
        parts = ln.split(b",")
        if len(parts) == len(COLUMNS):
            try:
                return float(parts[0]), float(parts[1])
            except ValueError:
                continue
    return None


def parse_csv(csv: Path, chunk_bytes: int = 32 << 20) -> np.ndarray:
    """Parse samples.csv into an (n, 6) float64 matrix, chunk by chunk.

    The matrix is preallocated from the file size and the first chunk's bytes per row, so peak memory
    is the result plus one chunk (not the result twice, as concatenating blocks would be). A torn last
    line (a run killed mid-write) is dropped. Any other malformed line is an error that names the
    line, since silently skipping samples would bias a window's mean.
    """
    size = csv.stat().st_size
    with open(csv, "rb") as f:
        header = f.readline()
        cols = tuple(c.strip() for c in header.decode("utf-8", "replace").strip().split(","))
        if cols[: len(COLUMNS)] != COLUMNS:
            raise SamplesError(f"{csv}:1: expected the header {','.join(COLUMNS)}, got {header.strip()[:80]!r}")
        out = None
        n = 0
        line_no = 2
        rest = b""
        while True:
            data = f.read(chunk_bytes)
            if not data:
                break
            data = rest + data
            cut = data.rfind(b"\n")
            if cut < 0:
                rest = data
                continue
            body, rest = data[: cut + 1], data[cut + 1 :]
            block = _parse_block(body, csv, line_no)
            line_no += body.count(b"\n")
            if out is None:
                per_row = max(1.0, len(body) / max(1, block.shape[0]))
                out = np.empty((int(size / per_row * 1.02) + block.shape[0] + 16, len(COLUMNS)))
            if n + block.shape[0] > out.shape[0]:
                grown = np.empty((int((n + block.shape[0]) * 1.25) + 16, len(COLUMNS)))
                grown[:n] = out[:n]
                out = grown
            out[n : n + block.shape[0]] = block
            n += block.shape[0]
            del block, body, data
        if rest.strip():
            # No newline at the end: the writer was interrupted inside this line unless it parses whole.
            try:
                block = _parse_block(rest + b"\n", csv, line_no)
            except SamplesError:
                block = None
            if block is not None and block.shape[0]:
                if out is None or n + block.shape[0] > out.shape[0]:
                    grown = np.empty((n + block.shape[0], len(COLUMNS)))
                    if out is not None:
                        grown[:n] = out[:n]
                    out = grown
                out[n : n + block.shape[0]] = block
                n += block.shape[0]
    if out is None:
        return np.empty((0, len(COLUMNS)))
    return out[:n]


def _parse_block(body: bytes, csv: Path, first_line: int) -> np.ndarray:
    try:
        m = np.loadtxt(io.BytesIO(body), delimiter=",", dtype=np.float64, ndmin=2, usecols=range(len(COLUMNS)))
    except ValueError as e:
        # Find the offending line for the message (slow path, only on error).
        for k, ln in enumerate(body.split(b"\n")):
            if not ln.strip():
                continue
            parts = ln.split(b",")
            try:
                if len(parts) < len(COLUMNS):
                    raise ValueError
                [float(p) for p in parts[: len(COLUMNS)]]
            except ValueError:
                raise SamplesError(f"{csv}:{first_line + k}: not a sample row ({ln[:80]!r})") from None
        raise SamplesError(f"{csv}: {e}") from None
    return m


def write_bin(run_dir: str | Path, m: np.ndarray) -> Path:
    """Write (or replace) an older folder's samples.bin from an (n, 6) matrix — `tiltlab report`'s
    cache of a large samples.csv, and tests and benches of such folders."""
    path = Path(run_dir) / BIN_NAME
    np.ascontiguousarray(m, dtype=RECORD).tofile(path)
    return path


def write_rec(run_dir: str | Path, seq, t, accel, temp) -> Path:
    """Write (or replace) samples.rec from arrays, as the runtime appends them — for synthetic run
    folders (testing/synthetic_runs.py), tests and benches."""
    path = Path(run_dir) / REC_NAME
    with open(path, "wb") as f:
        f.write(samplefile.HEADER)
        f.write(samplefile.pack(np.asarray(seq, np.int64), np.asarray(t, float), np.asarray(accel, float),
                                np.asarray(temp, float)))
    return path


def tail_samples(run_dir: str | Path, t0: float, chunk: int = 1 << 20) -> Samples:
    """The samples from just before `t0` on (the live console's verdicts of a measurement that just
    ended, at the end of a file that may hold millions): a slice of samples.rec's memory map, or an
    older folder's samples.csv read from its end."""
    run_dir = Path(run_dir)
    rec = run_dir / REC_NAME
    if rec.exists():
        s = Samples.from_rec(rec)
        i0 = max(0, int(np.searchsorted(s.t, t0, side="left")) - 1)
        return Samples(s.seq[i0:], s.t[i0:], s.accel[i0:], s.temp[i0:], REC_NAME, [])
    csv = run_dir / CSV_NAME
    if not csv.exists():
        return Samples.empty()
    with open(csv, "rb") as f:
        header = f.readline()
        start = len(header)
        f.seek(0, 2)
        size = f.tell()
        pos = size
        while pos > start:
            pos = max(start, pos - chunk)
            f.seek(pos)
            data = f.read(min(chunk, size - pos))
            nl = data.find(b"\n") if pos > start else -1
            first = data[nl + 1:] if pos > start else data
            line = first.split(b"\n", 1)[0]
            try:
                if float(line.split(b",")[1]) < t0:
                    pos = pos + nl + 1 if pos > start else pos
                    break
            except (IndexError, ValueError):
                pass
        f.seek(pos)
        body = f.read(size - pos)
    cut = body.rfind(b"\n")
    body = body[:cut + 1]
    if not body.strip():
        return Samples.empty()
    return Samples.from_matrix(_parse_block(body, csv, 0), CSV_NAME)
