"""Giving back the pages of a memory-mapped sample file once the analysis has read them.

The sample file is memory-mapped (reports/analysis/samples.py), so every page the analysis touches
stays in the process's resident set until the mapping closes: a run of 10^7 samples (480 MB) made
the analysis as large as the file although it needs one window at a time. `release_rows` tells the kernel the process
no longer needs the pages of some rows (madvise MADV_DONTNEED): they leave the resident set, stay in
the page cache, and a later read of them (a figure's series) maps them again from there without I/O.
The data seen through the arrays does not change (the mapping is read-only and file-backed).
"""

from __future__ import annotations

import mmap

import numpy as np

PAGE = mmap.PAGESIZE


def _mapping(a) -> mmap.mmap | None:
    while a is not None:
        if isinstance(a, mmap.mmap):
            return a
        a = getattr(a, "base", None)
    return None


def _address(m: mmap.mmap) -> int:
    view = np.frombuffer(m, dtype=np.uint8, count=1)
    try:
        return int(view.ctypes.data)
    finally:
        del view  # an exported buffer would keep the mapping from closing


def release_rows(arrays, r0: int, r1: int) -> None:
    """Drop the resident pages that rows r0 … r1-1 of `arrays` (views of one np.memmap, first axis =
    rows) occupy; arrays in ordinary memory, and systems without MADV_DONTNEED, are left alone."""
    advice = getattr(mmap, "MADV_DONTNEED", None)
    if advice is None:
        return
    spans: dict[int, tuple[mmap.mmap, int, int]] = {}
    for a in arrays:
        m = _mapping(a)
        if m is None or m.closed or a.shape[0] == 0:
            continue
        lo_row, hi_row = max(0, r0), min(a.shape[0], r1)
        if hi_row <= lo_row:
            continue
        data = a.__array_interface__["data"][0]
        lo = data + lo_row * a.strides[0]
        hi = data + (hi_row - 1) * a.strides[0] + a.itemsize * (a[0].size if a.ndim > 1 else 1)
        key = id(m)
        if key in spans:
            _, l0, h0 = spans[key]
            lo, hi = min(lo, l0), max(hi, h0)
        spans[key] = (m, lo, hi)
    for m, lo, hi in spans.values():
        base = _address(m)
        start = max(0, (lo - base) // PAGE * PAGE)
        stop = min(len(m), -(-(hi - base) // PAGE) * PAGE)
        if stop > start:
            try:
                m.madvise(advice, start, stop - start)
            except (OSError, ValueError):
                pass
