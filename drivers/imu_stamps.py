"""Time stamps on the run's clock for frames that carry device time (drivers/serial_imu.py).

A frame carries device time (ascii: its t field; binary: sequence / rate). `Stamper` maps it to the
engine's clock with an offset that tends to the least (arrival time - device time) seen so far: every
frame was sampled before it arrived, so this is the tightest bound and converges to the line's
minimum latency (slewed at SLEW, so that sample spacing stays even while it converges). When device
time falls behind arrival by more than RESYNC_AFTER (a device that paused but kept its sequence
gapless), the offset starts again from the new bound; where the device's clock took a new base (it
stepped, or the device restarted), the estimate starts again from the new base's frames. An ascii t
field is first checked against the sequence numbers (drivers/imu_time.py). Stamps increase strictly,
by at least MIN_SPACING of a period.
"""

from __future__ import annotations

import numpy as np

from tiltlab.drivers.imu_time import DeviceTime

RESYNC_AFTER = 0.25  # s
SLEW = 0.2  # the offset converges at most 0.2 s per second of samples
MIN_SPACING = 0.25  # of a sample period: the least spacing of two stamps


class Stamper:
    """Stamps of one stream, from start() of the driver to its next start()."""

    def __init__(self, rate: float, fmt: str):
        self.rate = rate
        # ascii (and its gyro variant, whose lines carry the same time field): an outlier time field is
        # replaced by the time its sequence number gives (imu_time.py)
        self.device_time = DeviceTime(rate) if fmt in ("ascii", "ascii-gyro") else None
        self.offset: float | None = None
        self.last_t = -np.inf
        self.last_dev = -np.inf  # device time of the last frame (binary: where a restart shows)
        self.resyncs = 0

    @property
    def bad_time(self) -> int:
        return self.device_time.bad_time if self.device_time is not None else 0

    def stamp(self, seq: np.ndarray, t_dev: np.ndarray, now: float) -> np.ndarray:
        """Run-clock stamps of frames (seq, device time t_dev) that arrived by `now`, in arrival order."""
        if self.device_time is not None:
            t_dev, bases = self.device_time.clean(seq, t_dev, self._plausible(now), fresh=self.offset is None)
        else:
            # binary: device time is the unwrapped sequence / rate, which goes back only where the
            # device restarted its count
            back = t_dev[0] <= self.last_dev or (len(t_dev) > 1 and not (t_dev[1:] > t_dev[:-1]).all())
            bases = np.flatnonzero(np.diff(t_dev, prepend=self.last_dev) <= 0).tolist() if back else []
        self.last_dev = float(t_dev[-1])
        # Each stretch of one device-time base gets its own offset: where the device's clock stepped
        # (or restarted) the estimate starts again from the new base's frames, while the frames
        # before the step keep the old one. One offset across the step would stamp the frames of
        # one base with the other's, so that the last before it and the first after it can share a stamp.
        cuts = [0] + sorted({b for b in bases if b > 0}) + [len(t_dev)]
        parts = []
        for k, (a, b) in enumerate(zip(cuts, cuts[1:])):
            if k > 0 or 0 in bases:
                self.offset = None
            parts.append(self._stretch(t_dev[a:b], now))
        t = parts[0] if len(parts) == 1 else np.concatenate(parts)
        # Strictly increasing, by at least MIN_SPACING of a period: within the read and across reads,
        # whatever the device's clock did. Stamps taken from time fields that passed the outlier check
        # are never closer than 0.3 of a period; this binds only where the base changed.
        g = MIN_SPACING / self.rate
        if t[0] - self.last_t < g or (len(t) > 1 and not (t[1:] - t[:-1] >= g).all()):
            ramp = g * np.arange(1, len(t) + 1)
            t = ramp + np.maximum.accumulate(np.maximum(t - ramp, self.last_t))
        self.last_t = float(t[-1])
        return t

    def _stretch(self, t_dev: np.ndarray, now: float) -> np.ndarray:
        """Stamps of frames of one device-time base, with the offset estimate carried on."""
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
        return t_dev + off

    def _plausible(self, now: float):
        """A device time that, on the run's clock, falls after the last stamp and not after `now`
        (its arrival) is a sample's: a device that paused with a gapless sequence."""
        if self.offset is None:
            return None
        margin = 0.5 / self.rate + 0.01
        offset, last_t = self.offset, self.last_t
        return lambda t_dev: last_t < t_dev + offset <= now + margin
