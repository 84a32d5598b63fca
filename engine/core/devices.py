"""What the engine needs of a turntable and of an IMU. The engine depends on these protocols only.

Every driver (sim, modbus, scpi, serial) implements them; tests and emulators use the same ones.
Angles are radians, accelerations units of standard gravity g, times seconds. Frames are named
"outer", "middle", "inner".

Calls never block for long: the engine's scan loop calls `poll()`-style methods once per scan and a
driver answers from what it has. A lost link or a controller fault is reported through
`TableStatus.fault` / `ImuBatch` counters or by raising `DriverFault` (`LinkLost` when the device
could not be reached); the engine then runs the safe state.
"""

from __future__ import annotations

from dataclasses import field
from typing import Protocol, runtime_checkable

import numpy as np

from tiltlab.engine.base.frozen import frozen, record


class DriverFault(RuntimeError):
    """A driver lost its device or the device reported a fault; the message says which and why."""


class LinkLost(DriverFault):
    """The driver could not reach its device at all (no reply, the connection refused or closed),
    after its own retries: a command may go through once the link is back, unlike one the device
    answered and refused. Such a driver also has `reopen()`, which closes the link so that the next
    request opens it afresh (the engine's safe state retries its commands so, docs/runtime.md)."""


@frozen
class TableStatus:
    positions: dict[str, float]  # rad, per frame, as the encoders read
    in_position: dict[str, bool]  # per frame: at its setpoint and settled
    enabled: bool
    fault: bool
    fault_reason: str = ""
    moving: bool = False


@record
class ImuBatch:
    """Samples that arrived since the last read, as arrays (one row per sample)."""

    seq: np.ndarray  # int64, the device's sequence numbers
    t: np.ndarray  # float64, seconds on the engine's clock
    accel: np.ndarray  # (n, 3) float64, g, the station's output convention
    temp: np.ndarray  # float64, degC
    gyro: np.ndarray | None = None  # (n, 3) rad/s, where the device sends it
    counters: dict[str, int] = field(default_factory=dict)  # bad_checksum, dropped, skipped_bytes, …

    @classmethod
    def empty(cls) -> "ImuBatch":
        return cls(np.empty(0, np.int64), np.empty(0), np.empty((0, 3)), np.empty(0))

    def __len__(self) -> int:
        return int(self.seq.shape[0])


@runtime_checkable
class Turntable(Protocol):
    def connect(self) -> None: ...
    def enable(self) -> None: ...
    def move_to(self, frame: str, angle: float, rate: float | None = None) -> None: ...
    def move_by(self, frame: str, delta: float, rate: float | None = None) -> None: ...
    def status(self) -> TableStatus: ...
    def stop(self) -> None: ...
    def hold(self) -> None: ...
    def disable(self) -> None: ...
    def close(self) -> None: ...


@runtime_checkable
class Imu(Protocol):
    def start(self) -> None: ...
    def read(self) -> ImuBatch: ...
    def alive(self) -> bool: ...
    def stop(self) -> None: ...
    def close(self) -> None: ...


@runtime_checkable
class Clock(Protocol):
    """Virtual for simulated stations (the scan loop advances it), real for hardware."""

    # True: time moves only when the scan loop sleeps on it, so the loop may jump over quiet scans
    virtual: bool

    def now(self) -> float: ...
    def sleep_until(self, t: float) -> None: ...
