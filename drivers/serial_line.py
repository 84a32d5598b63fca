"""What the two drivers on a pyserial line (scpi_table.py, serial_imu.py) share."""

from __future__ import annotations


def close_quietly(line) -> None:
    """Close a line that may be dead (None: none is open). Closing a dead line may fail in any way,
    and the driver forgets the line either way, to open a new one later."""
    try:
        if line is not None:
            line.close()
    except Exception:  # noqa: BLE001 - any failure of a line being given up
        pass
