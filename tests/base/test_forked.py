"""Pure work spread over forked processes (engine/base/forked.py): the same results, in order, as one
after another; done here where a fork is not safe, and for whatever a worker that died left undone."""

from __future__ import annotations

import os
import threading

from hypothesis import given, settings
from hypothesis import strategies as st

from tiltlab.engine.base.forked import can_fork, map_forked


def _power_sums(n: int, p: float) -> tuple[int, float, int]:
    return n, sum(k ** p for k in range(n)), os.getpid()


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2000), st.floats(0.0, 3.0)), min_size=0, max_size=4))
def test_the_forked_results_are_those_computed_one_after_another_in_order(items):
    out = map_forked(_power_sums, items)
    assert [r[:2] for r in out] == [_power_sums(*i)[:2] for i in items]


def test_two_items_or_more_are_computed_in_other_processes():
    # one forked process per item; a quick item's process may take the next one too
    pids = {r[2] for r in map_forked(_power_sums, [(10, 1.0), (20, 2.0), (30, 0.5)])}
    assert os.getpid() not in pids


def test_with_another_thread_running_or_the_switch_off_everything_is_computed_here(monkeypatch):
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not can_fork()
        assert {r[2] for r in map_forked(_power_sums, [(10, 1.0), (20, 2.0)])} == {os.getpid()}
    finally:
        stop.set()
        t.join()
    monkeypatch.setenv("TILTLAB_REPORT_PARALLEL", "0")
    assert {r[2] for r in map_forked(_power_sums, [(10, 1.0), (20, 2.0)])} == {os.getpid()}


PARENT = os.getpid()


def _dies_in_a_worker(n: int) -> tuple[int, int]:
    if n == 2 and os.getpid() != PARENT:
        os._exit(3)  # a worker killed mid-task (the OOM killer, say)
    return n, n * n


def test_what_a_worker_that_died_left_undone_is_computed_here():
    assert map_forked(_dies_in_a_worker, [(1,), (2,), (3,)]) == [(1, 1), (2, 4), (3, 9)]
