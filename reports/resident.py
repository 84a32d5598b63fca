"""Giving back the pages of a memory-mapped sample file once the analysis has read them.

samples.bin is memory-mapped (reports/samples.py), so every page the analysis touches stays in the
process's resident set until the mapping closes: a run of 10^7 samples (480 MB) made the analysis
~500 MiB resident although it needs one window at a time. `release` tells the kernel the process no
longer needs the mapped pages (madvise MADV_DONTNEED): they leave the resident set, stay in the page
cache, and a later read of them (a figure's series) maps them again from there without I/O. The data
seen through the arrays does not change (the mapping is read-only and file-backed).
"""

from __future__ import annotations

import mmap

import numpy as np


def _mapping(a) -> mmap.mmap | None:
    while a is not None:
        if isinstance(a, mmap.mmap):
            return a
        a = getattr(a, "base", None)
    return None


def release(*arrays: np.ndarray) -> None:
    """Drop the resident pages of the file mappings under `arrays` (views of an np.memmap); arrays in
    ordinary memory, and systems without MADV_DONTNEED, are left alone."""
    advice = getattr(mmap, "MADV_DONTNEED", None)
    if advice is None:
        return
    seen = set()
    for a in arrays:
        m = _mapping(a)
        if m is None or id(m) in seen or m.closed:
            continue
        seen.add(id(m))
        try:
            m.madvise(advice)
        except (OSError, ValueError):
            pass
