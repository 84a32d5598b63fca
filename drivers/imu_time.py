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
- a clock step: STEP_AFTER (3) frames in a row agree with each other but not with the reference.
  The device's clock has stepped (or the reference was the outlier); those of the frames that are
  in the same read keep their own times, the last becomes the reference, and `clean` says where in
  the batch the new time base begins, so that the caller starts its offset estimate again there.
  Two frames in a row that lag alike (a device under load has sent such pairs) are outliers still:
  each frame on either side of them agrees with the other.

A sequence number that goes back (a restart) takes its frame's time as the new reference, and
starts a new base too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

DRIFT = 1e-3  # tolerated relative disagreement between device time and sequence / rate
STEP_AFTER = 3  # frames in a row that agree with each other, not with the reference: a clock step


@dataclass
class DeviceTime:
    rate: float
    ref: tuple[int, float] | None = None  # (seq, device time) of the last frame whose time was taken
    # (seq, device time, length of the run) of the last frame that disagreed with ref, where the run
    # is the frames in a row before it that agreed with each other but not with ref
    run: tuple[int, float, int] | None = None
    bad_time: int = 0

    def _agree(self, dt: float, ds: int) -> bool:
        return abs(dt - ds / self.rate) <= (0.5 + DRIFT * ds) / self.rate

    def clean(self, seq: np.ndarray, t: np.ndarray, plausible: Callable[[float], bool] | None = None,
              fresh: bool = False) -> tuple[np.ndarray, list[int]]:
        """Device times to use for frames (seq, t) in arrival order (no duplicates); and the indices
        in the batch where the device's clock took a new base (a step or a restart: the caller's
        offset estimate must start again there). `fresh`: no frame has been stamped yet (the first
        read), so the frames before a step in this batch are judged against the new base."""
        n = seq.shape[0]
        if n == 0:
            return t, []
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
            return t, []
        out = t.copy()
        bad = np.zeros(n, bool)  # stamped from the sequence instead of the frame's own time
        bases: list[int] = []
        for i in range(n):
            s_i, t_i = int(seq[i]), float(t[i])
            if self.ref is None or s_i <= self.ref[0]:
                if self.ref is not None:
                    bases.append(i)  # a restart: the device's clock started again with it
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
            run = self.run
            length = run[2] + 1 if run is not None and s_i > run[0] and self._agree(t_i - run[1], s_i - run[0]) else 1
            if length < STEP_AFTER:
                self.run = (s_i, t_i, length)
                out[i], bad[i] = pred, True
                continue
            # The device's clock stepped: this frame and the run before it are in the new base. The
            # run's frames in this batch were taken for outliers; they keep their own times.
            start = max(i - length + 1, 0)
            out[start:i], bad[start:i] = t[start:i], False
            if fresh and not bases and start > 0:
                # Nothing was stamped in the old base yet, so nothing ties these frames to it, and
                # the first frame set it (the reference was the outlier): the new base, which three
                # frames agree on, says when they came.
                for j in range(start):
                    ok_j = self._agree(t_i - float(t[j]), s_i - int(seq[j]))
                    out[j] = t[j] if ok_j else t_i - (s_i - int(seq[j])) / self.rate
                    bad[j] = not ok_j
                start = 0
            bases.append(start)
            self.ref, self.run = (s_i, t_i), None
        self.bad_time += int(bad.sum())
        return out, bases
