"""engine/base/gcpause.py: the collector is off inside the block, and what the block built is not walked
by a collection just after it (it was: the counter kept counting while the collector was off)."""

from __future__ import annotations

import contextlib
import gc
import sys

import pytest

from tiltlab.engine.base import gcpause


@pytest.fixture
def unfrozen(monkeypatch):
    """Start with no frozen objects (the CLI's tests, run earlier in this process, freeze once)."""
    gc.unfreeze()
    monkeypatch.setattr(gcpause, "_frozen", False)
    yield
    gc.unfreeze()


@contextlib.contextmanager
def collections_started():
    """The generations of the collections that start inside the block, in order."""
    started = []

    def note(phase, info):
        if phase == "start":
            started.append(info["generation"])

    gc.callbacks.append(note)
    try:
        yield started
    finally:
        gc.callbacks.remove(note)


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
    with collections_started() as started:
        with gcpause.paused():
            kept = [[i] for i in range(50_000)]  # 50,000 tracked lists that outlive the block
        after = [[i] for i in range(100)]  # far fewer new objects than the youngest's threshold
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


def _module(tmp_path, monkeypatch, name: str) -> None:
    (tmp_path / f"{name}.py").write_text("TABLE = [[i] for i in range(5_000)]\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))


def test_modules_loaded_after_freeze_for_good_are_frozen_with_the_rest(unfrozen, tmp_path, monkeypatch):
    # a command's own modules load when it runs (the checker's numpy and lark): no collection while
    # they load, and then they join what the CLI froze, so no later collection walks them
    _module(tmp_path, monkeypatch, "gcpause_loaded_a")
    gcpause.freeze_for_good()
    try:
        with collections_started() as started:
            with gcpause.loading():
                assert not gc.isenabled()
                import gcpause_loaded_a  # noqa: F401 — the module loaded inside the block
            assert gc.isenabled()
    finally:
        sys.modules.pop("gcpause_loaded_a", None)
    assert started == []
    table = gcpause_loaded_a.TABLE
    assert not any(o is table[0] for o in gc.get_objects(generation=2))  # frozen: in no generation
    assert gc.get_freeze_count() > len(table)


def test_a_load_block_that_loads_nothing_freezes_nothing(unfrozen):
    gcpause.freeze_for_good()
    frozen = gc.get_freeze_count()
    with gcpause.loading():
        garbage = [[i] for i in range(1_000)]  # a test's own objects: never frozen for good
    assert gc.get_freeze_count() == frozen and gc.isenabled()
    assert any(o is garbage[0] for o in gc.get_objects())


def test_a_load_block_before_freeze_for_good_only_pauses(unfrozen, tmp_path, monkeypatch):
    _module(tmp_path, monkeypatch, "gcpause_loaded_b")
    try:
        with gcpause.loading():
            import gcpause_loaded_b  # noqa: F401
    finally:
        sys.modules.pop("gcpause_loaded_b", None)
    assert gc.get_freeze_count() == 0 and gc.isenabled()
