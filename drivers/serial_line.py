"""What the drivers on a pyserial line (scpi_table.py, acutrol/table.py, serial_imu.py) share."""

from __future__ import annotations

import time

from tiltlab.engine.lang import units as u
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import Settings, Station


def line_settings(s: Settings) -> tuple[int, float, int]:
    """A command line's `baud`, `timeout` (s) and `retries`, with the defaults every table driver on
    a line takes."""
    return s.whole("baud", 115200), s.ranged("timeout", u.TIME, "0.5 s"), s.whole("retries", 1)


def axis_numbers(s: Settings, highest: int | None = None) -> dict[str, int]:
    """The controller's axis number of each frame (`axes:`, default outer 1, middle 2, inner 3): one
    number per frame, none shared, and at most `highest` where the controller has that many."""
    ax = s.section("axes")
    axes = {name: ax.number(name, i + 1, integer=True) for i, name in enumerate(FRAMES)}
    ax.done()
    if highest is not None and (len(set(axes.values())) != 3 or not all(1 <= n <= highest for n in axes.values())):
        raise ax.error(None, "E206", f"{ax.where}: each frame needs its own axis number, 1 to {highest}")
    if len(set(axes.values())) != 3:
        raise ax.error(None, "E206", f"{ax.where}: each frame needs its own axis number")
    return axes


def close_quietly(line) -> None:
    """Close a line that may be dead (None: none is open). Closing a dead line may fail in any way,
    and the driver forgets the line either way, to open a new one later."""
    try:
        if line is not None:
            line.close()
    except Exception:  # noqa: BLE001 - any failure of a line being given up
        pass


class NoReply(Exception):
    """A message not safe to repeat was sent and its reply did not come: it may have been carried out,
    so it is not sent again."""


class LineTable:
    """What a turntable driver on a command line keeps, whatever its controller's language: the
    station, the scan's clock, its settings (`config_type.from_settings` of `table:`), the line and
    the bytes read from it not yet taken as a reply, the round trips and the late replies discarded,
    and the setpoint of each frame (None: unknown, so a relative move is not sent blind)."""

    config_type: type  # the driver's settings, with a `from_settings(Settings)` classmethod

    def __init__(self, station: Station, clock=None, config=None):
        self.station = station
        self.clock = clock
        self.config = config or self.config_type.from_settings(station.table)
        self._ser = None
        self._buf = b""
        self.round_trips = 0
        self.late_replies = 0  # owed replies that came and were discarded
        self._setpoint_deg: dict[str, float | None] = dict.fromkeys(FRAMES)

    def _close_line(self) -> None:
        close_quietly(self._ser)
        self._ser = None

    def _axis_of(self, frame: str) -> int:
        """The controller's axis number of `frame`."""
        if frame not in self.config.axes:
            raise ValueError(f"unknown frame {frame!r}")
        return self.config.axes[frame]

    def _line_lost(self, e: Exception, sent: bool, repeatable: bool, attempt: int) -> str:
        """The line failed in an attempt of a round trip: it is closed (the next attempt opens it
        again), and a message not safe to repeat that was already sent is NoReply; otherwise a short
        pause before the next attempt. Returns the failure's text."""
        err = f"{type(e).__name__}: {e}"
        self._close_line()
        if sent and not repeatable:
            raise NoReply(f"the link was lost after sending ({err})") from None
        if attempt < self.config.retries:
            time.sleep(0.02)
        return err
