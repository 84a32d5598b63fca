"""A run folder's samples in another format, for `tiltlab export` (docs/run-folder.md "Export").

CSV is samples.csv as runs wrote it before samples.rec: the same header, columns and formats
(engine/record/sample_file.py CSV_ROW). The records are formatted a block at a time from the memory map, so
memory stays flat whatever the run's length.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from tiltlab.engine.record import sample_file as samplefile
from tiltlab.reports.analysis.samples import load_samples

FORMATS = ("csv",)
CHUNK_ROWS = 65536  # ~3.6 MB of CSV a block: large enough that formatting dominates, small enough to stay flat


def csv_chunks(run_dir: str | Path, rows: int = CHUNK_ROWS) -> Iterator[bytes]:
    """samples.csv's bytes, header first, a block of `rows` samples at a time."""
    s = load_samples(run_dir)
    yield samplefile.CSV_HEADER.encode("ascii")
    for i in range(0, len(s), rows):
        a = np.asarray(s.accel[i : i + rows])
        yield samplefile.format_csv(s.seq[i : i + rows], s.t[i : i + rows], a[:, 0], a[:, 1], a[:, 2],
                                    s.temp[i : i + rows]).encode("ascii")
