"""Sample accounting of a sampling window, one rule for the runtime and the reports.

A window is [t0, t1], both ends included, in integer microseconds (the resolution samples.rec
records times with). Losses are counted from the sequence numbers: gaps inside the window, and at
each end the periods between the window's edge and its outermost sample, no more than the seq gap
to the sample beyond that end where one was received. A window of D s at R Hz on a sample grid not
aligned with it (a real-time run: the window opens at a scan, the IMU samples on its own clock)
holds floor(D·R) or floor(D·R) + 1 samples, so that alignment is never called a loss.
"""

from __future__ import annotations

import math

import numpy as np

EDGE_TOL_US = 0.1  # exact lattice offsets come out within the microsecond rounding


def expected_samples(duration_s: float, rate_hz: float) -> int:
    """Samples a window of `duration_s` holds at `rate_hz` when a sample falls on its start (the
    simulated station's grid): floor(D·R) + 1, both ends being included."""
    return int(math.floor(duration_s * rate_hz + 1e-9)) + 1


def lost_samples(seq: np.ndarray, t_first_us: int, t_last_us: int, seq_before: int | None,
                 seq_after: int | None, t0_us: int, t1_us: int, rate: float | None) -> int:
    """Samples lost from a window whose received samples have sequence numbers `seq` (at least one),
    the first at `t_first_us` and the last at `t_last_us`; `seq_before`/`seq_after` are the
    neighbouring samples outside the window where there are any."""
    gaps = np.diff(np.asarray(seq, dtype=np.int64))
    lost = int(np.sum(gaps[gaps > 1] - 1))
    return lost + edge_losses(int(seq[0]), int(seq[-1]), t_first_us, t_last_us, seq_before, seq_after,
                              t0_us, t1_us, rate)


def edge_losses(first_seq: int, last_seq: int, t_first_us: int, t_last_us: int, seq_before: int | None,
                seq_after: int | None, t0_us: int, t1_us: int, rate: float | None) -> int:
    """The part of `lost_samples` at the window's two ends (the gaps inside are counted apart, so
    that a window kept as running sums needs only its outermost samples and their neighbours)."""
    if not rate:
        return 0
    lead = math.floor((t_first_us - t0_us + EDGE_TOL_US) * rate / 1e6)
    trail = math.floor((t1_us - t_last_us + EDGE_TOL_US) * rate / 1e6)
    if seq_before is not None:
        g = first_seq - seq_before - 1
        lead = min(lead, g) if g >= 0 else lead
    if seq_after is not None:
        g = seq_after - last_seq - 1
        trail = min(trail, g) if g >= 0 else trail
    return max(lead, 0) + max(trail, 0)
