"""No cyclic garbage collection while a big, long-lived structure is being built.

Parsing a procedure makes a node for every statement, expression and position, and the check a
record for every measurement; nearly all of them live until the check ends, and none of them form
reference cycles. With the collector on, every 700 new objects start a collection that walks the
young ones, and the older generations are walked again and again as they grow: for 10,000
statements that was a fifth of the time, and more than linear in the file's length. So the
collector waits until the structure is built (a cycle made meanwhile is collected then).
"""

from __future__ import annotations

import gc
from contextlib import contextmanager


@contextmanager
def paused():
    """Disable the collector inside the block; nested blocks and an already disabled collector are
    left as they are (only the block that turned it off turns it on again)."""
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
