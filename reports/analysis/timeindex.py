"""Window bounds in a long time column, reading a few pages per window instead of a binary search's ~24.

`np.searchsorted` on a memory-mapped samples.bin reads pages all over the file for each window (a
binary search of 10^7 samples probes 24 of them, and the kernel maps the pages around each), which for
the thousands of windows of a long run is most of the file. A run samples at a steady rate, so the
index of a time is guessed from the rate, corrected twice from the time found there (lost frames and
pauses move it), and the bound is then counted in a short slice around the guess. The count is exact
when the slice brackets the value (the column is non-decreasing, so nothing outside it can change the
count); where it does not, `np.searchsorted` is used. The result is np.searchsorted's, always.
"""

from __future__ import annotations

import numpy as np

HALF = 64  # samples on either side of the guess (2 × 64 × 48 B of records: one or two pages)


def search(t: np.ndarray, v: np.ndarray, side: str = "left") -> np.ndarray:
    """np.searchsorted(t, v, side) for a non-decreasing t, touching few of its pages."""
    v = np.asarray(v, dtype=np.float64)
    n = t.shape[0]
    if n < 4 * HALF or v.size == 0:
        return np.searchsorted(t, v, side=side)
    t_first, t_last = float(t[0]), float(t[n - 1])
    if not t_last > t_first:
        return np.searchsorted(t, v, side=side)
    rate = (n - 1) / (t_last - t_first)
    g = np.clip(np.round((v - t_first) * rate), 0, n - 1).astype(np.int64)
    for _ in range(2):
        g = np.clip(g + np.round((v - t[g]) * rate).astype(np.int64), 0, n - 1)
    a = np.clip(g - HALF, 0, n - 2 * HALF)
    cols = a[:, None] + np.arange(2 * HALF)
    s = np.asarray(t[cols.ravel()]).reshape(cols.shape)
    first, last = s[:, 0], s[:, -1]
    if side == "left":
        count = (s < v[:, None]).sum(axis=1)
        ok = ((a == 0) | (first < v)) & ((a + 2 * HALF == n) | (last >= v))
    else:
        count = (s <= v[:, None]).sum(axis=1)
        ok = ((a == 0) | (first <= v)) & ((a + 2 * HALF == n) | (last > v))
    out = a + count
    if not ok.all():
        bad = np.flatnonzero(~ok)
        out[bad] = np.searchsorted(t, v[bad], side=side)
    return out
