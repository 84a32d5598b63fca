"""No cyclic garbage collection while a big, long-lived structure is being built.

Parsing a procedure makes a node for every statement, expression and position, and the check a
record for every measurement; nearly all of them live until the check ends, and none of them form
reference cycles. With the collector on, every 700 new objects start a collection that walks the
young ones, and the older generations are walked again and again as they grow: a large share of
the time on a long file, and more than linear in the file's length. So the
collector waits until the structure is built (a cycle made meanwhile is collected then).

Re-enabling alone still cost one walk of everything built: the allocation counter kept counting
while the collector was off, so the first allocation after the block collected the youngest
generation, i.e. every object made in the block, once after the parse and once after the check.
Instead the block's end moves all tracked objects to the oldest generation without
walking them (gc.freeze() then gc.unfreeze(), which also resets the counter): a cycle made meanwhile
is still collected, by the next full collection. Where something else has frozen objects (the CLI
does, once its modules are imported) unfreezing would hand those back to the collector, so there the
block ends by re-enabling only, as before.
"""

from __future__ import annotations

import gc
import sys
from contextlib import contextmanager

_frozen = False  # freeze_for_good() was called: get_freeze_count() need not count them (it walks them all)


def freeze_for_good() -> None:
    """gc.freeze() of what a process keeps to its end (the CLI's modules, once imported); from then on
    a pause ends by re-enabling only (unfreezing would hand those back to the collector)."""
    global _frozen
    _frozen = True
    gc.freeze()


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
        if not _frozen and gc.get_freeze_count() == 0:  # counting is a walk of the frozen: asked only here
            gc.freeze()  # every tracked object to the permanent generation, the counter to 0…
            gc.unfreeze()  # …and from there to the oldest generation: promoted, never walked
        gc.enable()


@contextmanager
def loading():
    """Modules imported inside the block (a command's own, loaded when it runs: the checker's numpy and
    lark): no collection while they load, none of what they build is garbage; in a process that froze
    its modules for good (freeze_for_good: the CLI), what they built is frozen with them, so that no
    later collection walks it. A block that loaded nothing new only re-enables (a test process that
    runs many commands freezes nothing of theirs)."""
    if not gc.isenabled():
        yield
        return
    loaded = len(sys.modules)
    gc.disable()
    try:
        yield
    finally:
        if _frozen and len(sys.modules) > loaded:
            gc.freeze()
        gc.enable()
