"""The other units of a station with several units on its table (`imus:`, docs/stations.md).

The executor's own IMU is the station's first unit: its samples drive the windows, the interlocks on
`imu.*` and the live values, as on a single-unit station. Every other unit is read on the same scans
(a table move serves every unit; the windows are the same times for all), its samples appended to its
own sample file (`units/<name>/samples.rec`, docs/run-folder.md), and started and stopped with the
first. A unit whose driver fails or stops sending either stops the run, which goes to the safe state
(the default), or, under the procedure's `on_unit_fault: continue`, stops only its own record: the
journal gets a `unit_fault` event and the run goes on without it. When the executor's own IMU fails
under `continue`, the next live unit here becomes the executor's (`promote`): from then on the
executor reads it (its samples still to its own file) and this class no longer does.
"""

from __future__ import annotations

import math
from typing import Callable

from tiltlab.engine.base.frozen import record
from tiltlab.engine.core.devices import DriverFault

@record
class Unit:
    name: str
    serial: str | None
    imu: object  # engine.core.devices.Imu
    writer: object  # the unit's SampleWriter, or None
    running: bool = False
    started_at: float = 0.0
    sent: bool = False  # a sample since the start
    lost: str | None = None  # why it is no longer read (on_unit_fault: continue)
    samples: int = 0
    last_g: tuple = (math.nan, math.nan, math.nan)  # its latest reading, x, y, z (the live page)
    alive: bool = False
    promoted: bool = False  # the executor's own IMU since the first unit failed (read by the executor)


class UnitFault(Exception):
    """A unit failed and the procedure did not say to continue without it."""

    def __init__(self, unit: str, reason: str):
        super().__init__(f"unit {unit}: {reason}")
        self.unit, self.reason = unit, reason


class OtherUnits:
    def __init__(self, units: list[Unit], on_fault: str):
        self.units = units
        self.on_fault = on_fault  # "stop" | "continue"
        self._journal: Callable[..., None] = lambda event, **fields: None  # the executor's journal (bind)
        self.grace_s = 0.0  # s after a start before a silent unit counts as failed: the executor's (bind)
        self._promoted_lost: list[str] = []  # the executor's own IMUs that failed, the first unit's first
        self.first: Unit | None = None  # the first unit once it failed: what the live page shows of it

    def bind(self, journal: Callable[..., None], grace_s: float) -> None:
        """The executor's journal (`unit_fault` events go where its own do, at its scan's time) and the
        grace it gives its own IMU after a start."""
        self._journal, self.grace_s = journal, grace_s

    def names_lost(self) -> list[str]:
        return self._promoted_lost + [u.name for u in self.units if u.lost is not None and u.name not in
                                      self._promoted_lost]

    def promote(self, name: str, serial: str | None, reason: str, samples: int, last_g: tuple) -> Unit | None:
        """The executor's own IMU (unit `name`) failed under `on_unit_fault: continue`: its `unit_fault`
        is journalled and the next live unit is returned, to be the executor's from now on (None: every
        unit has failed, and the run stops). The caller must not call this under `stop`. `samples` and
        `last_g`: the failed first unit's count and latest reading, kept for the live page."""
        self._journal("unit_fault", unit=name, serial=serial, reason=reason)
        self._promoted_lost.append(name)
        if self.first is None:
            self.first = Unit(name, serial, None, None, lost=reason, samples=samples, last_g=last_g)
        for u in self.units:
            if u.promoted and u.lost is None:
                u.lost, u.running, u.alive = reason, False, False
        for u in self.units:
            if u.lost is None and u.running:
                u.promoted = True
                return u
        return None

    def start(self, t: float) -> None:
        for u in self.units:
            if u.lost is None and not u.running and not u.promoted:
                self._guarded(u, t, lambda u=u: u.imu.start())
                if u.lost is None:
                    u.running, u.started_at, u.sent = True, t, False

    def stop(self, t: float) -> None:
        for u in self.units:
            if u.lost is None and u.running and not u.promoted:
                u.running = False
                self._guarded(u, t, lambda u=u: u.imu.stop())

    def latch(self, t: float, t_offset: float) -> None:
        """Read every running unit once; its samples to its file. Raises UnitFault (default) or
        drops the unit (`on_unit_fault: continue`)."""
        for u in self.units:
            if u.lost is not None or not u.running or u.promoted:
                continue
            try:
                batch = u.imu.read()
                alive = u.imu.alive()
            except DriverFault as e:
                self._failed(u, t, f"IMU: {e}")
                continue
            n = batch.seq.shape[0]
            u.alive = bool(alive)
            if n:
                u.sent = True
                u.samples += n
                u.last_g = tuple(batch.accel[-1].tolist())
                if u.writer is not None:
                    u.writer.add(batch.seq, batch.t + t_offset if t_offset else batch.t, batch.accel, batch.temp,
                                 batch.gyro)
            if not alive and (u.sent or t - u.started_at >= self.grace_s):
                why = getattr(u.imu, "stale_reason", None)
                self._failed(u, t, (why() if why else "") or "the IMU stopped sending samples")

    def flush(self) -> None:
        for u in self.units:
            if u.writer is not None:
                u.writer.flush()

    def close(self) -> None:
        for u in self.units:
            for closer in ((u.writer.close if u.writer is not None else None), u.imu.close):
                if closer is None:
                    continue
                try:
                    closer()
                except Exception:  # closing a lost link must not hide the run's own outcome
                    pass

    def _guarded(self, u: Unit, t: float, action) -> None:
        try:
            action()
        except DriverFault as e:
            self._failed(u, t, f"IMU: {e}")

    def _failed(self, u: Unit, t: float, reason: str) -> None:
        if self.on_fault != "continue":
            raise UnitFault(u.name, reason)
        u.lost, u.running, u.alive = reason, False, False
        self._journal("unit_fault", unit=u.name, serial=u.serial, reason=reason)
        try:
            u.imu.stop()
        except Exception:  # it failed already: its stop is a courtesy
            pass
