"""A series reduced to what a plot can show: per pixel column its lowest and its highest sample.

A figure panel a few hundred pixels wide cannot show more than two values per pixel column (the
line's bottom and top there), so the series is cut into `columns` blocks of consecutive samples and
each block keeps its minimum and its maximum, in time order, plus the first and the last sample.
Drawn as a line this covers exactly the pixels the full series covers at that width, so a spike
(one bad frame, a settling ring) stays as tall as it is. A plain stride (every k-th sample) would
drop it, and block means (what the figures drew before) would flatten it to 1/k of its height: both
would make the data look quieter than it is. (docs/decisions.md, "Figures".)
"""

from __future__ import annotations

import numpy as np


def envelope(t, x, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) of at most 2·columns + 2 samples of the series (a subsequence of it, in order): the first
    and last sample and each block's minimum and maximum. A series of at most 2·columns samples is
    returned whole."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    columns = max(1, int(columns))
    if n <= 2 * columns:
        return t, x
    b = -(-n // columns)  # samples per block
    nb = -(-n // b)
    pad = nb * b - n
    # padding with the last sample repeats a value the series has: no block gains a new extreme
    blocks = (np.concatenate([x, np.full(pad, x[-1])]) if pad else x).reshape(nb, b)
    base = np.arange(nb) * b
    picks = np.concatenate([[0, n - 1], base + blocks.argmin(axis=1), base + blocks.argmax(axis=1)])
    idx = np.unique(np.minimum(picks, n - 1))  # sorted: each block's two extremes in time order
    return t[idx], x[idx]



class EnvelopeStream:
    """`envelope(t, x, columns)` of a series of n samples fed in pieces of any lengths, one after the
    other (`feed`, then `result`): the same samples picked (tests/reports/test_series_stream.py). The
    blocks are those of the whole series (b samples each from its start, b from n); a block cut by a
    piece keeps the first sample of its lowest and of its highest value so far, as argmin and argmax
    do over the whole block. The last block is not padded: its padding repeats its own last sample,
    which can never be an extreme's first occurrence. (NaN, which argmin would pick, is not a sample
    value.)"""

    def __init__(self, n: int, columns: int):
        self.n = int(n)
        columns = max(1, int(columns))
        self.whole = self.n <= 2 * columns
        self.b = max(1, -(-self.n // columns))
        self.at = 0
        self.picks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (index, t, x) of kept samples
        self.cur: list | None = None  # [min x, its index, its t, max x, its index, its t] of the open block

    def feed(self, t, x) -> None:
        t = np.asarray(t, dtype=float)
        x = np.asarray(x, dtype=float)
        m = x.shape[0]
        if m == 0:
            return
        if self.whole or self.at == 0 or self.at + m == self.n:  # every sample, or the first and last
            keep = np.arange(m) if self.whole else np.array([0] * (self.at == 0) + [m - 1] * (self.at + m == self.n))
            if keep.size:
                self.picks.append((self.at + keep, t[keep], x[keep]))
            if self.whole:
                self.at += m
                return
        b, pos = self.b, 0
        while pos < m:
            c = self.at % b
            if c == 0 and m - pos >= b:  # whole blocks at once
                k = (m - pos) // b
                blocks = x[pos : pos + k * b].reshape(k, b)
                base = pos + np.arange(k) * b
                for arg in (blocks.argmin(axis=1), blocks.argmax(axis=1)):
                    local = base + arg
                    self.picks.append((self.at - pos + local, t[local], x[local]))
                pos += k * b
                self.at += k * b
                continue
            e = pos + min(m - pos, b - c)
            lo, hi = pos + int(np.argmin(x[pos:e])), pos + int(np.argmax(x[pos:e]))
            g = self.at - pos  # global index of local 0
            if self.cur is None:
                self.cur = [x[lo], g + lo, t[lo], x[hi], g + hi, t[hi]]
            else:
                if x[lo] < self.cur[0]:
                    self.cur[0:3] = [x[lo], g + lo, t[lo]]
                if x[hi] > self.cur[3]:
                    self.cur[3:6] = [x[hi], g + hi, t[hi]]
            self.at += e - pos
            pos = e
            if self.at % b == 0 or self.at == self.n:
                v0, i0, t0, v1, i1, t1 = self.cur
                self.picks.append((np.array([i0, i1]), np.array([t0, t1]), np.array([v0, v1])))
                self.cur = None

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, x) as `envelope` returns them for the whole series."""
        if not self.picks:
            return np.empty(0), np.empty(0)
        i = np.concatenate([p[0] for p in self.picks])
        t = np.concatenate([p[1] for p in self.picks])
        x = np.concatenate([p[2] for p in self.picks])
        idx, first = np.unique(i, return_index=True)  # sorted, each sample once
        return t[first], x[first]
