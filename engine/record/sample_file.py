"""samples.rec, the run folder's sample file (docs/run-folder.md "samples.rec"): a 128-byte ASCII
header, then fixed 48-byte little-endian records `seq int64, t_s, ax_g, ay_g, az_g, temp_degC float64`
(v1), or, where the station has a gyro triad, 72-byte records with `gx_dps, gy_dps, gz_dps float64`
after those (v2). The header says which; the first six fields are the same in both, so a reader of
the accelerometers' columns reads either.

One binary format written in the scan loop: a block of records is one `tobytes()` of a numpy
array, where formatting CSV rows was a large share of the loop. Fixed-size records make validity a
matter of the file size: every whole record after the header is a sample; a partial one at the end
is a write a kill cut, ignored by every reader and cut by `repair`. The CSV of old run folders, and
of `tiltlab export`, is formatted here too, so both have one definition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

NAME = "samples.rec"
HEADER_BYTES = 128
COLUMNS = ("seq", "t_s", "ax_g", "ay_g", "az_g", "temp_degC")
GYRO_COLUMNS = (*COLUMNS, "gx_dps", "gy_dps", "gz_dps")


def _dtype(columns) -> np.dtype:
    return np.dtype([(c, "<i8" if c == "seq" else "<f8") for c in columns])


@dataclass(frozen=True)
class Layout:
    """One version of the format: its header and its records."""

    version: int
    columns: tuple[str, ...]

    @property
    def magic(self) -> bytes:
        return b"TILTLAB SAMPLES v%d\n" % self.version

    @property
    def dtype(self) -> np.dtype:
        return _dtype(self.columns)

    @property
    def record_bytes(self) -> int:
        return self.dtype.itemsize

    @property
    def width(self) -> int:
        """float64s per record (seq's int64 counted as one)."""
        return len(self.columns)

    @property
    def gyro(self) -> bool:
        return "gx_dps" in self.columns

    @property
    def header(self) -> bytes:
        # The header says what follows, for a person with `head -c 128` and for a reader checking the
        # format; its first line is the format's name and version.
        if self.version == 1:
            fields = " ".join(f"{c}<{'i8' if c == 'seq' else 'f8'}" for c in self.columns)
            descr = f"header 128 B, then 48-byte little-endian records: {fields}"
        else:  # the long form does not fit in 128 bytes
            descr = f"header 128 B, then {self.record_bytes}-byte LE records: seq<i8, then <f8 " + " ".join(self.columns[1:])
        head = self.magic + descr.encode("ascii")
        assert len(head) < HEADER_BYTES
        return head + b" " * (HEADER_BYTES - len(head) - 1) + b"\n"


V1 = Layout(1, COLUMNS)
V2 = Layout(2, GYRO_COLUMNS)  # where the station has a gyro triad (docs/gyro.md)
LAYOUTS = (V1, V2)

# v1's, the names readers of the accelerometers' records have always used
MAGIC = V1.magic
HEADER = V1.header
assert len(HEADER) == HEADER_BYTES and HEADER[19:].startswith(b"header 128 B, then 48-byte")
SAMPLE_DTYPE = V1.dtype
GYRO_DTYPE = V2.dtype
RECORD_BYTES = SAMPLE_DTYPE.itemsize  # 48
assert RECORD_BYTES == 48 and GYRO_DTYPE.itemsize == 72

CSV_HEADER = ",".join(COLUMNS) + "\n"
CSV_ROW = "%d,%.6f,%.10g,%.10g,%.10g,%.3f\n"  # the columns' formats (docs/run-folder.md "samples.csv")


class SampleFileError(ValueError):
    """Not a samples.rec file (its header is not the format's); the message names the file."""


def check_header(path: str | Path, head: bytes) -> Layout:
    """The layout whose header `head` (the file's first bytes) is or, for a file whose header write was
    cut, begins (v1 where a cut one could be either: it holds no record); else SampleFileError."""
    for layout in LAYOUTS:
        if head == layout.header[: len(head)]:
            return layout
    if head.startswith(b"TILTLAB SAMPLES "):
        line = head.split(b"\n", 1)[0].decode("ascii", "replace")
        raise SampleFileError(f"{path}: {line!r} is a newer sample format than this tiltlab reads (v1, v2)")
    raise SampleFileError(f"{path}: not a tiltlab sample file (it does not start with {MAGIC[:-9].decode()!r})")


def whole_records(size: int, layout: Layout = V1) -> int:
    """Records a file of `size` bytes holds whole (a shorter header or a torn last record counts none)."""
    return max(0, size - HEADER_BYTES) // layout.record_bytes


def whole_end(size: int, layout: Layout = V1) -> int:
    """Where the last whole record of a file of `size` bytes ends (the header's end when it has none)."""
    return HEADER_BYTES + whole_records(size, layout) * layout.record_bytes


def layout_and_count(path: str | Path) -> tuple[Layout, int]:
    """The file's layout (its header checked) and its whole records."""
    path = Path(path)
    with open(path, "rb") as f:
        layout = check_header(path, f.read(HEADER_BYTES))
        size = f.seek(0, 2)
    return layout, whole_records(size, layout)


def count(path: str | Path) -> int:
    """Whole records in the file (its header checked)."""
    return layout_and_count(path)[1]


def read(path: str | Path, *, mmap: bool = False) -> np.ndarray:
    """The file's whole records as a structured array of SAMPLE_DTYPE, or GYRO_DTYPE for a v2 file
    (`mmap`: a read-only memory map instead of a copy). `pandas.DataFrame(read(path))` has the columns
    of samples.csv (and the gyro's)."""
    path = Path(path)
    layout, n = layout_and_count(path)
    if mmap and n:
        return np.memmap(path, dtype=layout.dtype, mode="r", offset=HEADER_BYTES, shape=(n,))
    return np.fromfile(path, dtype=layout.dtype, count=n, offset=HEADER_BYTES)


def matrix(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(m, seq): the records memory-mapped as an (n, 6) float64 matrix, (n, 9) for a v2 file (column 0
    holds seq's int64 bits, columns 6–8 the gyro's) and seq as an int64 view of column 0 — the
    reports' zero-copy view (reports/analysis/samples.py)."""
    path = Path(path)
    layout, n = layout_and_count(path)
    if n == 0:
        m = np.empty((0, layout.width))
        return m, np.empty(0, np.int64)
    m = np.memmap(path, dtype="<f8", mode="r", offset=HEADER_BYTES, shape=(n, layout.width))
    return m, m[:, 0].view("<i8")


def pack(seq: np.ndarray, t: np.ndarray, accel: np.ndarray, temp: np.ndarray, gyro: np.ndarray | None = None,
         layout: Layout = V1) -> bytes:
    """The records of one block as bytes. `t` is rounded to the microsecond, the resolution the
    runtime selects windows with (engine/model/window_samples.py), so every reader sees the runtime's
    times. A v2 `layout` takes `gyro` in rad/s (NaN where the batch had none) and records deg/s."""
    n = seq.shape[0]
    buf = np.empty((n, layout.width), "<f8")
    buf[:, 0].view("<i8")[:] = seq
    np.round(t, 6, out=buf[:, 1])
    buf[:, 2:5] = accel
    buf[:, 5] = temp
    if layout.gyro:
        if gyro is None:
            buf[:, 6:9] = math.nan
        else:
            np.multiply(gyro, 180.0 / math.pi, out=buf[:, 6:9])
    return buf.tobytes()


def format_csv(seq, t, ax, ay, az, temp) -> str:
    """CSV rows (no header) in samples.csv's formats: one `%` operation for the whole block, since
    per-row Python formatting costs several times more. seq goes through float64, exact below 2^53."""
    n = len(t)
    if n == 0:
        return ""
    rows = np.empty((n, 6))
    rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5] = seq, t, ax, ay, az, temp
    return (CSV_ROW * n) % tuple(rows.ravel().tolist())
