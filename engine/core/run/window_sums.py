"""A sampling window kept as running sums, so that its memory does not grow with its length.

The scan loop hands every open window each batch the IMU delivered (`add`). Batches are held only
until FOLD samples have gathered, then folded, vectorised, into what the window reports: the count
of samples inside [t0, t1], the sum of their accelerations, the first and last of them (sequence
number and time) with their neighbours outside the window, and the running count of sequence gaps.
That is everything `window_samples.lost_samples` and the mean need, so a 3 h window costs the same few
kilobytes as a 1 s one. The result equals the one from concatenating every batch (integers exactly,
the mean to float rounding: tests/core/test_window_sums.py proves it on random batch sequences).

The accelerations inside the window are summed in blocks of exactly FOLD samples counted from the
window's first sample inside, whatever the batches were: the mean is then the same bit for bit
however the stream was cut into batches (one per scan, or one per run of skipped scans: the scan
loop's virtual-time skip in engine/core/run/executor.py relies on it).
"""

from __future__ import annotations

import numpy as np

from tiltlab.engine.model.window_samples import edge_losses

# Samples held before folding: large enough that folding costs what one concatenation at the end
# cost (a few vectorised passes per 4096 samples), small enough to stay at ~160 kB per window.
FOLD = 4096


class WindowSums:
    __slots__ = ("t0_us", "t1_us", "pending", "pending_n", "n", "_sum", "_comp", "_rows", "_rows_n",
                 "first_seq", "last_seq",
                 "t_first_us", "t_last_us", "seq_before", "seq_after", "_after_open", "_prev_seq",
                 "_gaps", "_gaps_at_first", "_gaps_at_last")

    def __init__(self, t0_us: int, t1_us: int):
        self.t0_us, self.t1_us = t0_us, t1_us
        self.pending: list[tuple] = []
        self.pending_n = 0
        self.n = 0
        self._sum = np.zeros(3)
        self._comp = np.zeros(3)  # Neumaier compensation across blocks: the sum stays as exact as one pass
        self._rows: list[np.ndarray] = []  # accelerations inside, not yet summed (fewer than FOLD + a batch)
        self._rows_n = 0
        self.first_seq: int | None = None
        self.last_seq: int | None = None
        self.t_first_us = self.t_last_us = 0
        self.seq_before: int | None = None
        self.seq_after: int | None = None
        self._after_open = False  # the last sample inside is the last one seen: its neighbour is still to come
        self._prev_seq: int | None = None
        self._gaps = self._gaps_at_first = self._gaps_at_last = 0

    def add(self, chunk: tuple) -> None:
        """One batch `(t [s], seq, accel [n×3])`, in the order received."""
        self.pending.append(chunk)
        self.pending_n += len(chunk[1])
        # a batch reaching past t1 is held unfolded: a sequential window may still be extended past it
        # (engine/core/run/executor.py, Window.extend), and its samples beyond t1 would then be inside
        if self.pending_n >= FOLD and not (len(chunk[0]) and round(float(chunk[0][-1]) * 1e6) > self.t1_us):
            self.fold()

    def fold(self) -> None:
        chunks, self.pending, self.pending_n = self.pending, [], 0
        if not chunks:
            return
        if len(chunks) == 1:
            t, seq, accel = chunks[0]
        else:
            t = np.concatenate([c[0] for c in chunks])
            seq = np.concatenate([c[1] for c in chunks])
            accel = np.concatenate([c[2] for c in chunks])
        if not len(seq):
            return
        seq = np.asarray(seq, dtype=np.int64)
        t_us = np.rint(t * 1e6).astype(np.int64)
        # The gap before each sample (0 unless seq jumps forward), summed along the stream: the gaps
        # between the first and the last sample inside are the difference of two of these sums.
        d = np.diff(seq, prepend=seq[0] if self._prev_seq is None else self._prev_seq)
        cum = np.cumsum(np.where(d > 1, d - 1, 0)) + self._gaps
        m = (t_us >= self.t0_us) & (t_us <= self.t1_us)
        idx = np.flatnonzero(m)
        if idx.size:
            first, last = int(idx[0]), int(idx[-1])
            if self.first_seq is None:
                self.first_seq, self.t_first_us = int(seq[first]), int(t_us[first])
                self.seq_before = int(seq[first - 1]) if first > 0 else self._prev_seq
                self._gaps_at_first = int(cum[first])
            self.last_seq, self.t_last_us = int(seq[last]), int(t_us[last])
            self._gaps_at_last = int(cum[last])
            self._after_open = last + 1 == len(seq)
            self.seq_after = None if self._after_open else int(seq[last + 1])
            self.n += idx.size
            self._rows.append(accel if idx.size == len(seq) else accel[m])
            self._rows_n += idx.size
            if self._rows_n >= FOLD:
                self._sum_blocks()
        elif self._after_open:
            self.seq_after, self._after_open = int(seq[0]), False
        self._prev_seq = int(seq[-1])
        self._gaps = int(cum[-1])

    def _sum_blocks(self) -> None:
        """Add every whole block of FOLD rows to the sum; the rest waits for more rows (or the end)."""
        rows = self._rows[0] if len(self._rows) == 1 else np.concatenate(self._rows)
        whole = (rows.shape[0] // FOLD) * FOLD
        for a in range(0, whole, FOLD):
            self._add(rows[a:a + FOLD])
        rest = rows[whole:]
        self._rows = [rest] if rest.shape[0] else []
        self._rows_n = rest.shape[0]

    def _add(self, block: np.ndarray) -> None:
        # The same block of values gives the same bits: a contiguous (k, 3) array, summed down.
        x = np.ascontiguousarray(block, dtype=float).sum(axis=0)
        s = self._sum
        total = s + x
        self._comp += np.where(np.abs(s) >= np.abs(x), (s - total) + x, (x - total) + s)
        self._sum = total

    def mean(self) -> np.ndarray:
        """Mean acceleration of the samples inside (NaN when there are none)."""
        self.fold()
        if not self.n:
            return np.full(3, np.nan)
        if self._rows_n:  # the last, partial block: summed last, as if the window went on
            self._add(self._rows[0] if len(self._rows) == 1 else np.concatenate(self._rows))
            self._rows, self._rows_n = [], 0
        comp = np.where(np.isfinite(self._comp), self._comp, 0.0)  # an infinite sample stays infinite
        return (self._sum + comp) / self.n

    def missing(self, rate: float | None) -> int:
        """Samples lost inside the window, by `window_samples.lost_samples`' rule (there must be one inside)."""
        self.fold()
        return (self._gaps_at_last - self._gaps_at_first) + edge_losses(
            self.first_seq, self.last_seq, self.t_first_us, self.t_last_us, self.seq_before, self.seq_after,
            self.t0_us, self.t1_us, rate)
