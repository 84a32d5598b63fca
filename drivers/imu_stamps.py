"""Time stamps on the run's clock for frames that carry device time (drivers/serial_imu.py).

A frame carries device time (ascii: its t field; binary: sequence / rate). `Stamper` maps it to the
engine's clock with an offset that tends to the least (arrival time - device time) seen so far: every
frame was sampled before it arrived, so this is the tightest bound and converges to the line's
minimum latency (slewed at SLEW, so that sample spacing stays even while it converges). When device
time falls behind arrival by more than RESYNC_AFTER (a device that paused but kept its sequence
gapless), the offset starts again from the new bound. An ascii t field is first checked against the
sequence numbers (drivers/imu_time.py).
"""

from __future__ import annotations

import numpy as np

from .imu_time import DeviceTime

RESYNC_AFTER = 0.25  # s
SLEW = 0.2  # the offset converges at most 0.2 s per second of samples


class Stamper:
    """Stamps of one stream, from start() of the driver to its next start()."""

    def __init__(self, rate: float, fmt: str):
        self.rate = rate
        # ascii: an outlier time field is replaced by the time its sequence number gives (imu_time.py)
        self.device_time = DeviceTime(rate) if fmt == "ascii" else None
        self.offset: float | None = None
        self.last_t = -np.inf
        self.resyncs = 0

    @property
    def bad_time(self) -> int:
        return self.device_time.bad_time if self.device_time is not None else 0

    def stamp(self, seq: np.ndarray, t_dev: np.ndarray, now: float, restarted: bool = False) -> np.ndarray:
        """Run-clock stamps of frames (seq, device time t_dev) that arrived by `now`, in arrival order;
        `restarted`: the device's sequence has gone back since start."""
        if self.device_time is not None:
            t_dev, stepped = self.device_time.clean(seq, t_dev, self._plausible(now))
            if stepped:
                self.offset = None
        if restarted and self.offset is not None and t_dev[0] + self.offset < self.last_t - 1.0:
            self.offset = None  # the device restarted its clock
        bound = now - float(t_dev[-1])
        if self.offset is None:
            self.offset = bound
        if bound < self.offset:
            # Slew towards the tighter bound sample by sample instead of jumping, so that the spacing
            # of the stamps stays within SLEW of the sample period while the estimate converges.
            off = np.maximum(bound, self.offset - SLEW * np.arange(1, len(t_dev) + 1) / self.rate)
        else:
            if bound - self.offset > RESYNC_AFTER:
                # Device time fell behind arrival by far more than any line latency: the device
                # paused with gapless sequence numbers (binary time is sequence / rate); start again.
                self.offset = bound
                self.resyncs += 1
            off = np.full(len(t_dev), self.offset)
        self.offset = float(off[-1])
        t = t_dev + off
        # The offset only ever shrinks; keep time stamps increasing across reads all the same.
        t = np.maximum(t, np.nextafter(self.last_t, np.inf))
        self.last_t = float(t[-1])
        return t

    def _plausible(self, now: float):
        """A device time that, on the run's clock, falls after the last stamp and not after `now`
        (its arrival) is a sample's: a device that paused with a gapless sequence."""
        if self.offset is None:
            return None
        margin = 0.5 / self.rate + 0.01
        offset, last_t = self.offset, self.last_t
        return lambda t_dev: last_t < t_dev + offset <= now + margin
