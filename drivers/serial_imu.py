"""An IMU streaming frames on a serial line (a device, a pty, or socket://host:port through pyserial).

Station settings (the `imu:` section, besides what every station has):

    imu:
      driver: serial
      port: socket://127.0.0.1:5030   # pyserial URL or device path; env TILTLAB_IMU_PORT overrides it
      baud: 921600                    # ignored by socket:// and ptys
      format: binary                  # ascii | ascii-gyro | binary (docs/stations.md, "Hardware drivers")
      stale_after: 0.5 s              # no valid frame for this long: imu.alive turns false
      reconnect_every: 0.5 s          # after the line is lost, how often to try to reopen it

`read()` never blocks: it takes whatever bytes have arrived, parses them in bulk and returns the valid
frames as an ImuBatch whose `counters` are cumulative since start() (the parser's, imu_frames.Counters,
and bad_time, reconnects, lost_link, resyncs; docs/stations.md lists them); `frames` counts the valid
ones. When no valid frame came for stale_after, `stale_reason()` says why: the line was lost, N frames
in a row were rejected (and for what), bytes came that formed no frame, or nothing came at all.

Timestamps: drivers/imu_stamps.py maps each frame's device time (ascii: its t field; binary:
sequence / rate) to the engine's clock. Stale bytes are flushed on start() so the first estimate is
already close.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from tiltlab.drivers.factory import register_hardware_driver
from tiltlab.drivers.imu_frames import FORMATS, make_parser
from tiltlab.drivers.imu_stamps import Stamper
from tiltlab.drivers.serial_line import close_quietly
from tiltlab.engine.core.devices import Clock, DriverFault, ImuBatch
from tiltlab.engine.lang import units as u
from tiltlab.engine.model.station import Settings, Station

ENV_PORT = "TILTLAB_IMU_PORT"
UNIT_PREFIX = "station.imus."


def env_port(s: Settings) -> str:
    """The variable that overrides the section's `port`: TILTLAB_IMU_PORT for the station's one `imu:`;
    for a unit of `imus:` its own, TILTLAB_IMU_PORT_<NAME> (upper case, '-' and '.' as '_'), so that one
    variable never points two units at one port."""
    if not s.where.startswith(UNIT_PREFIX):
        return ENV_PORT
    name = s.where[len(UNIT_PREFIX):]
    return f"{ENV_PORT}_{name.upper().replace('-', '_').replace('.', '_')}"


@dataclass(frozen=True)
class SerialImuConfig:
    port: str
    baud: int
    format: str
    stale_after: float
    reconnect_every: float

    @classmethod
    def from_settings(cls, s: Settings) -> "SerialImuConfig":
        """Reads (and marks as used) the serial IMU keys of a station's imu section."""
        port = s.string("port", required=True)
        baud = s.whole("baud", 921600)
        fmt = s.string("format", "binary", choices=FORMATS)
        stale = s.ranged("stale_after", u.TIME, "0.5 s")
        every = s.ranged("reconnect_every", u.TIME, "0.5 s")
        return cls(port=os.environ.get(env_port(s)) or port, baud=baud, format=fmt, stale_after=stale,
                   reconnect_every=every)


class SerialImu:
    """Implements engine.core.devices.Imu over a pyserial port."""

    def __init__(self, station: Station, clock: Clock, config: SerialImuConfig | None = None):
        self.config = config or SerialImuConfig.from_settings(station.imu)
        self.rate = station.imu_rate
        self.clock = clock
        self._ser = None
        self._running = False
        self._parser = make_parser(self.config.format, self.rate)
        self._stamper = Stamper(self.rate, self.config.format)
        self._last_valid: float | None = None
        self._next_retry = 0.0
        self._extra = {"reconnects": 0, "lost_link": 0}
        self._bytes_since_valid = 0
        self._rejected_at_valid: dict[str, int] = {}
        self._lost_why = ""  # why the line was lost, while it is
        self.last_error = ""
        self.frames = 0

    # -- the line ------------------------------------------------------------------------------
    def _open(self) -> None:
        import serial  # start-up: pyserial only when a line opens

        try:
            self._ser = serial.serial_for_url(self.config.port, baudrate=self.config.baud, timeout=0)
        except (serial.SerialException, OSError, ValueError) as e:
            self._ser = None
            self.last_error = f"cannot open IMU port {self.config.port}: {e}"
            raise

    def _lose(self, why: str) -> None:
        self.last_error = f"IMU line {self.config.port} lost: {why}"
        self._lost_why = why or "read failed"
        self._extra["lost_link"] += 1
        close_quietly(self._ser)
        self._ser = None
        self._next_retry = self.clock.now() + self.config.reconnect_every

    # -- protocol ------------------------------------------------------------------------------
    def start(self) -> None:
        if self._ser is None:
            try:
                self._open()
            except Exception as e:  # noqa: BLE001 - pyserial raises several kinds
                raise DriverFault(f"cannot open IMU port {self.config.port}: {e}") from e
        try:
            self._ser.reset_input_buffer()
        except Exception:  # noqa: BLE001
            pass
        self._parser = make_parser(self.config.format, self.rate)
        self._extra = dict.fromkeys(self._extra, 0)
        self._stamper = Stamper(self.rate, self.config.format)
        self._bytes_since_valid = 0
        self._rejected_at_valid = {}
        self._running = True
        self._last_valid = self.clock.now()  # grace: alive until stale_after without a frame

    def read(self) -> ImuBatch:
        if not self._running:
            return self._batch(None)
        now = self.clock.now()
        if self._ser is None:
            if now < self._next_retry:
                return self._batch(None)
            try:
                self._open()
                self._extra["reconnects"] += 1
                self._lost_why = ""
            except Exception:  # noqa: BLE001
                self._next_retry = now + self.config.reconnect_every
                return self._batch(None)
        try:
            data = self._ser.read(1 << 18)
        except Exception as e:  # noqa: BLE001 - SerialException, OSError on a closed pty
            self._lose(str(e))
            return self._batch(None)
        self._bytes_since_valid += len(data)
        frames = self._parser.feed(data) if data else None
        if frames is None or len(frames) == 0:
            return self._batch(None)
        t = self._stamper.stamp(frames.seq, frames.t, now)
        self._last_valid = now
        self._bytes_since_valid = 0
        self._rejected_at_valid = self._rejected()
        return self._batch(frames, t)

    _REJECTS = ("bad_checksum", "truncated", "malformed", "non_finite", "accel_invalid")

    def _rejected(self) -> dict[str, int]:
        c = self._parser.counters
        return {k: getattr(c, k) for k in self._REJECTS}

    def stale_reason(self) -> str:
        """Why no valid frame came for stale_after (the run's fault reason when imu.alive turns false)."""
        now = self.clock.now()
        quiet = now - (self._last_valid if self._last_valid is not None else now)
        if self._ser is None and self._lost_why:
            return (f"the IMU line {self.config.port} was lost ({self._lost_why}) and is not back after "
                    f"{quiet:.2f} s (reopened every {self.config.reconnect_every:g} s)")
        now_rej, then = self._rejected(), self._rejected_at_valid
        rejected = {k: now_rej[k] - then.get(k, 0) for k in self._REJECTS if now_rej[k] > then.get(k, 0)}
        total = sum(rejected.values())
        if total and set(rejected) == {"bad_checksum"}:
            return f"no valid IMU frame for {quiet:.2f} s: {total} consecutive frames failed their checksum"
        if total:
            what = ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in rejected.items())
            return f"no valid IMU frame for {quiet:.2f} s: {total} consecutive frames rejected ({what})"
        if self._bytes_since_valid:
            return (f"no valid IMU frame for {quiet:.2f} s: {self._bytes_since_valid} bytes arrived but formed no "
                    f"{self.config.format} frame (wrong format or baud rate?)")
        return f"the IMU stopped sending samples: no bytes for {quiet:.2f} s"

    def _batch(self, frames, t=None) -> ImuBatch:
        # Only counters of trouble: they change rarely, so the engine journals each change.
        counters = self._parser.counters.as_dict()
        self.frames = counters.pop("frames")
        counters["bad_time"] = self._stamper.bad_time
        counters.update(self._extra)
        counters["resyncs"] = self._stamper.resyncs
        if frames is None:
            b = ImuBatch.empty()
            b.counters = counters
            return b
        return ImuBatch(seq=frames.seq, t=t, accel=frames.accel, temp=frames.temp, gyro=frames.gyro,
                        counters=counters)

    def alive(self) -> bool:
        if not self._running or self._last_valid is None:
            return False
        return self.clock.now() - self._last_valid <= self.config.stale_after

    def stop(self) -> None:
        self._running = False

    def close(self) -> None:
        self._running = False
        if self._ser is not None:
            try:
                self._ser.close()
            finally:
                self._ser = None


register_hardware_driver("imu", "serial", SerialImu, SerialImuConfig)
