"""engine/base/gcpause.py: the collector is off inside the block, and what the block built is not walked
by a collection just after it (it was: the counter kept counting while the collector was off)."""

from __future__ import annotations

import gc

import pytest

from tiltlab.engine.base import gcpause


@pytest.fixture
def unfrozen(monkeypatch):
    """Start with no frozen objects (the CLI's tests, run earlier in this process, freeze once)."""
    gc.unfreeze()
    monkeypatch.setattr(gcpause, "_frozen", False)
    yield
    gc.unfreeze()


def test_the_collector_is_off_inside_and_on_after(unfrozen):
    assert gc.isenabled()
    with gcpause.paused():
        assert not gc.isenabled()
        with gcpause.paused():  # nested: the inner block leaves it off
            assert not gc.isenabled()
        assert not gc.isenabled()
    assert gc.isenabled()


def test_an_already_disabled_collector_stays_disabled(unfrozen):
    gc.disable()
    try:
        with gcpause.paused():
            pass
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_what_the_block_built_is_not_walked_by_a_collection_just_after_it(unfrozen):
    started = []

    def note(phase, info):
        if phase == "start":
            started.append(info["generation"])

    gc.callbacks.append(note)
    try:
        with gcpause.paused():
            kept = [[i] for i in range(50_000)]  # 50,000 tracked lists that outlive the block
        after = [[i] for i in range(100)]  # far fewer new objects than the youngest's threshold
    finally:
        gc.callbacks.remove(note)
    assert started == [], f"collections of generations {started} walked what the block built"
    assert any(o is kept[0] for o in gc.get_objects(generation=2))  # promoted, not walked
    assert gc.get_freeze_count() == 0  # and not left frozen
    assert len(kept) == 50_000 and len(after) == 100


def test_a_cycle_made_inside_is_still_collected(unfrozen):
    class Node:
        pass

    with gcpause.paused():
        a, b = Node(), Node()
        a.other, b.other = b, a
        del a, b
    assert gc.collect() >= 2  # the full collection finds the cycle in the oldest generation


def test_objects_frozen_by_someone_else_stay_frozen(unfrozen):
    gc.freeze()
    frozen = gc.get_freeze_count()
    assert frozen > 0
    with gcpause.paused():
        kept = [[i] for i in range(1_000)]
    assert gc.get_freeze_count() == frozen  # not handed back to the collector
    assert gc.isenabled() and len(kept) == 1_000


def test_after_freeze_for_good_a_pause_leaves_the_frozen_alone_without_counting_them(unfrozen, monkeypatch):
    gcpause.freeze_for_good()
    frozen = gc.get_freeze_count()
    assert frozen > 0

    def no_count():
        raise AssertionError("get_freeze_count walks every frozen object: not asked once they are known")

    count = gc.get_freeze_count
    monkeypatch.setattr(gc, "get_freeze_count", no_count)
    with gcpause.paused():
        kept = [[i] for i in range(1_000)]
    monkeypatch.setattr(gc, "get_freeze_count", count)
    assert gc.get_freeze_count() > frozen // 2  # still frozen (a frozen object freed meanwhile leaves the count)
    assert gc.isenabled() and len(kept) == 1_000
