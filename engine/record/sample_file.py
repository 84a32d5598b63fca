"""samples.rec, the run folder's sample file (docs/run-folder.md "samples.rec"): a 128-byte ASCII
header, then fixed 48-byte little-endian records `seq int64, t_s, ax_g, ay_g, az_g, temp_degC float64`.

One binary format written in the scan loop: a block of records is one `tobytes()` of a numpy
array, where formatting CSV rows was a large share of the loop. Fixed-size records make validity a
matter of the file size: every whole record after the header is a sample; a partial one at the end
is a write a kill cut, ignored by every reader and cut by `repair`. The CSV of old run folders, and
of `tiltlab export`, is formatted here too, so both have one definition.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "samples.rec"
HEADER_BYTES = 128
# The header says what follows, for a person with `head -c 128` and for a reader checking the format;
# its first line is the format's name and version.
MAGIC = b"TILTLAB SAMPLES v1\n"
_DESCR = b"header 128 B, then 48-byte little-endian records: seq<i8 t_s<f8 ax_g<f8 ay_g<f8 az_g<f8 temp_degC<f8"
HEADER = MAGIC + _DESCR + b" " * (HEADER_BYTES - len(MAGIC) - len(_DESCR) - 1) + b"\n"
assert len(HEADER) == HEADER_BYTES

COLUMNS = ("seq", "t_s", "ax_g", "ay_g", "az_g", "temp_degC")
SAMPLE_DTYPE = np.dtype([("seq", "<i8"), ("t_s", "<f8"), ("ax_g", "<f8"), ("ay_g", "<f8"),
                         ("az_g", "<f8"), ("temp_degC", "<f8")])
RECORD_BYTES = SAMPLE_DTYPE.itemsize  # 48
assert RECORD_BYTES == 48

CSV_HEADER = ",".join(COLUMNS) + "\n"
CSV_ROW = "%d,%.6f,%.10g,%.10g,%.10g,%.3f\n"  # the columns' formats (docs/run-folder.md "samples.csv")


class SampleFileError(ValueError):
    """Not a samples.rec file (its header is not the format's); the message names the file."""


def check_header(path: str | Path, head: bytes) -> None:
    """Raise SampleFileError unless `head` (the file's first bytes) is the v1 header or, for a file
    whose header write was cut, a prefix of it."""
    if head == HEADER[: len(head)]:
        return
    if head.startswith(b"TILTLAB SAMPLES "):
        line = head.split(b"\n", 1)[0].decode("ascii", "replace")
        raise SampleFileError(f"{path}: {line!r} is a newer sample format than this tiltlab reads (v1)")
    raise SampleFileError(f"{path}: not a tiltlab sample file (it does not start with {MAGIC[:-1].decode()!r})")


def whole_records(size: int) -> int:
    """Records a file of `size` bytes holds whole (a shorter header or a torn last record counts none)."""
    return max(0, size - HEADER_BYTES) // RECORD_BYTES


def whole_end(size: int) -> int:
    """Where the last whole record of a file of `size` bytes ends (the header's end when it has none)."""
    return HEADER_BYTES + whole_records(size) * RECORD_BYTES


def count(path: str | Path) -> int:
    """Whole records in the file (its header checked)."""
    path = Path(path)
    with open(path, "rb") as f:
        check_header(path, f.read(HEADER_BYTES))
        size = f.seek(0, 2)
    return whole_records(size)


def read(path: str | Path, *, mmap: bool = False) -> np.ndarray:
    """The file's whole records as a structured array of SAMPLE_DTYPE (`mmap`: a read-only memory map
    instead of a copy). `pandas.DataFrame(read(path))` has the columns of samples.csv."""
    path = Path(path)
    n = count(path)
    if mmap and n:
        return np.memmap(path, dtype=SAMPLE_DTYPE, mode="r", offset=HEADER_BYTES, shape=(n,))
    return np.fromfile(path, dtype=SAMPLE_DTYPE, count=n, offset=HEADER_BYTES)


def matrix(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(m, seq): the records memory-mapped as an (n, 6) float64 matrix (column 0 holds seq's int64
    bits) and seq as an int64 view of column 0 — the reports' zero-copy view (reports/analysis/samples.py)."""
    path = Path(path)
    n = count(path)
    if n == 0:
        m = np.empty((0, 6))
        return m, np.empty(0, np.int64)
    m = np.memmap(path, dtype="<f8", mode="r", offset=HEADER_BYTES, shape=(n, 6))
    return m, m[:, 0].view("<i8")


def pack(seq: np.ndarray, t: np.ndarray, accel: np.ndarray, temp: np.ndarray) -> bytes:
    """The records of one block as bytes. `t` is rounded to the microsecond, the resolution the
    runtime selects windows with (engine/model/window_samples.py), so every reader sees the runtime's times."""
    n = seq.shape[0]
    buf = np.empty((n, 6), "<f8")
    buf[:, 0].view("<i8")[:] = seq
    np.round(t, 6, out=buf[:, 1])
    buf[:, 2:5] = accel
    buf[:, 5] = temp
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
