"""What the drivers on a pyserial line (scpi_table.py, acutrol/table.py, serial_imu.py) share."""

from __future__ import annotations

from tiltlab.engine.lang import units as u
from tiltlab.engine.model.gimbal import FRAMES
from tiltlab.engine.model.station import Settings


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
