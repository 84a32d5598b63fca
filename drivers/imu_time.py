"""Device time that agrees with the sequence numbers: one bad time field must not poison the stream.

A frame of the ascii format carries its own device time `t`, and its sequence number says when it
should have been sampled: t_ref + (seq - seq_ref) / rate, counted from the last frame whose time was
taken (the reference). A time field that disagrees with that by more than half a sample period plus
0.1 % of the elapsed time (a device clock off by 1000 ppm, or a run of dropped frames) is an outlier:
the frame keeps its data but is stamped from its sequence number instead, and `bad_time` counts it.
So one line with t = 1e6, -1e6 or 1e308 changes nothing after it.

Two cases are not outliers:

- a pause: the device sent nothing for a while but kept its sequence gapless, so its time jumps
  ahead of the sequence. The jump is taken when the frame's time, on the run's clock, lies after
  the previous stamp and not after the frame's own arrival (`plausible`), as a real sample's must;
- a clock step: two frames in a row agree with each other but not with the reference. The device's
  clock has stepped (or the reference was the outlier); the second frame becomes the reference and
  the caller restarts its offset estimate.

A sequence number that goes back (a restart) takes its frame's time as the new reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

DRIFT = 1e-3  # tolerated relative disagreement between device time and sequence / rate


@dataclass
class DeviceTime:
    rate: float
    ref: tuple[int, float] | None = None  # (seq, device time) of the last frame whose time was taken
    run: tuple[int, float] | None = None  # the last frame that disagreed with ref
    bad_time: int = 0

    def _agree(self, dt: float, ds: int) -> bool:
        return abs(dt - ds / self.rate) <= (0.5 + DRIFT * ds) / self.rate

    def clean(self, seq: np.ndarray, t: np.ndarray,
              plausible: Callable[[float], bool] | None = None) -> tuple[np.ndarray, bool]:
        """Device times to use for frames (seq, t) in arrival order (no duplicates); and whether
        the device's clock stepped (the caller's offset estimate must start again)."""
        n = seq.shape[0]
        if n == 0:
            return t, False
        # The common case in a handful of numpy calls: every frame agrees with the one before it.
        if self.ref is not None:
            prev_s = np.concatenate(([self.ref[0]], seq[:-1]))
            prev_t = np.concatenate(([self.ref[1]], t[:-1]))
        else:
            prev_s, prev_t = np.concatenate(([seq[0] - 1], seq[:-1])), np.concatenate(([t[0] - 1 / self.rate], t[:-1]))
        ds = seq - prev_s
        with np.errstate(invalid="ignore", over="ignore"):
            ok = (ds > 0) & (np.abs((t - prev_t) - ds / self.rate) <= (0.5 + DRIFT * ds) / self.rate)
        if ok.all():
            self.ref, self.run = (int(seq[-1]), float(t[-1])), None
            return t, False
        out = t.copy()
        stepped = False
        for i in range(n):
            s_i, t_i = int(seq[i]), float(t[i])
            if self.ref is None or s_i <= self.ref[0]:
                self.ref, self.run = (s_i, t_i), None  # first frame, or a restart
                continue
            rs, rt = self.ref
            pred = rt + (s_i - rs) / self.rate
            if self._agree(t_i - rt, s_i - rs):
                self.ref, self.run = (s_i, t_i), None
                continue
            if plausible is not None and t_i > pred and plausible(t_i):
                self.ref, self.run = (s_i, t_i), None  # a pause with a gapless sequence
                continue
            if self.run is not None and s_i > self.run[0] and self._agree(t_i - self.run[1], s_i - self.run[0]):
                self.ref, self.run = (s_i, t_i), None  # the device's clock stepped
                stepped = True
                continue
            self.run = (s_i, t_i)
            out[i] = pred
            self.bad_time += 1
        return out, stepped
