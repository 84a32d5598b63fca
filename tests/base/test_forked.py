"""Pure work spread over forked processes (engine/base/forked.py): the same results, in order, as one
after another; done here where a fork is not safe, and for whatever a worker that died left undone.

Each case runs in a fresh process: the suite's own may hold threads (a server a test left, a writer),
and then nothing forks at all."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from hypothesis import given, settings
from hypothesis import strategies as st

# in a fresh process: the items (argv[1], JSON) through map_forked, then what each was computed by
CHILD = r"""
import json, os, sys, threading
from tiltlab.engine.base.forked import can_fork, map_forked
PARENT = os.getpid()
def power_sums(n, p):
    return n, sum(k ** p for k in range(n)), os.getpid() != PARENT
def dies_in_a_worker(n, p):
    if n == 2 and os.getpid() != PARENT:
        os._exit(3)  # a worker killed mid-task (the OOM killer, say)
    return n, n * n, os.getpid() != PARENT
items = [tuple(i) for i in json.loads(sys.argv[1])]
mode = sys.argv[2]
stop = threading.Event()
if mode == "thread":
    threading.Thread(target=stop.wait).start()
fn = dies_in_a_worker if mode == "die" else power_sums
out = map_forked(fn, items)
stop.set()
print(json.dumps({"can_fork": can_fork(), "out": out}))
"""


def _fresh(items, mode: str = "plain", script: str = CHILD, **env) -> dict:
    p = subprocess.run([sys.executable, "-c", script, json.dumps(items), mode], capture_output=True, text=True,
                       timeout=120, env={**{k: v for k, v in os.environ.items() if k != "TILTLAB_REPORT_PARALLEL"},
                                         **env})
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


def _serial(items):
    return [[n, sum(k ** p for k in range(n))] for n, p in items]


@settings(max_examples=8, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2000), st.floats(0.0, 3.0)), min_size=0, max_size=4))
def test_the_forked_results_are_those_computed_one_after_another_in_order(items):
    r = _fresh(items)
    assert [o[:2] for o in r["out"]] == _serial(items)
    assert [o[2] for o in r["out"]] == [len(items) >= 2] * len(items)  # forked from two items on


def test_with_another_thread_running_or_the_switch_off_everything_is_computed_here():
    items = [[10, 1.0], [20, 2.0], [30, 0.5]]
    for r in (_fresh(items, "thread"), _fresh(items, TILTLAB_REPORT_PARALLEL="0")):
        assert r["can_fork"] is False and [o[:2] for o in r["out"]] == _serial(items)
        assert not any(o[2] for o in r["out"])


def test_what_a_worker_that_died_left_undone_is_computed_here():
    r = _fresh([[1, 0], [2, 0], [3, 0]], "die")
    assert [o[:2] for o in r["out"]] == [[1, 1], [2, 4], [3, 9]]
    assert r["out"][1][2] is False  # item 2 killed its worker: computed here


# in a fresh process: the items through a Prepared process that imports colorsys (a module nothing here
# loads), then where each item was computed and whether colorsys was loaded there
PREPARED = r"""
import json, multiprocessing, os, sys, threading
from tiltlab.engine.base.forked import Prepared, can_fork
PARENT = os.getpid()
def where():
    return "here" if os.getpid() == PARENT else "prepared" if os.getppid() == PARENT else "forked by it"
def power_sums(n, p):
    return n, sum(k ** p for k in range(n)), where(), "colorsys" in sys.modules
def dies_in_its_lineage(n, p):
    if "colorsys" in sys.modules:
        os._exit(3)  # the prepared process (or one it forked) killed mid-batch
    return n, n * n, where(), False
items = [tuple(i) for i in json.loads(sys.argv[1])]
mode = sys.argv[2]
stop = threading.Event()
if mode == "thread":
    threading.Thread(target=stop.wait).start()
prepared = Prepared(("colorsys",))
if mode == "close":
    prepared.close()
    out = []
else:
    out = prepared.map(dies_in_its_lineage if mode == "die" else power_sums, items)
stop.set()
print(json.dumps({"out": out, "here": "colorsys" in sys.modules, "left": len(multiprocessing.active_children()),
                  "threads": threading.active_count()}))
"""


def _prepared(items, mode: str = "plain", **env) -> dict:
    return _fresh(items, mode, PREPARED, **env)


@settings(max_examples=6, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2000), st.floats(0.0, 3.0)), min_size=1, max_size=4))
def test_a_prepared_process_imports_its_modules_there_and_computes_the_same_items(items):
    """The import is the prepared process's alone (this process never loads colorsys); the items are
    spread over processes it forks (one item: computed there), and come back as one after another."""
    r = _prepared(items)
    assert [o[:2] for o in r["out"]] == _serial(items)
    assert [o[2] for o in r["out"]] == ["forked by it" if len(items) >= 2 else "prepared"] * len(items)
    assert all(o[3] for o in r["out"]) and r["here"] is False
    assert (r["left"], r["threads"]) == (0, 1)  # the process and the executor's thread ended with the batch


def test_where_no_fork_is_safe_a_prepared_batch_is_computed_here():
    items = [[10, 1.0], [20, 2.0], [30, 0.5]]
    for r in (_prepared(items, "thread"), _prepared(items, TILTLAB_REPORT_PARALLEL="0")):
        assert [o[:2] for o in r["out"]] == _serial(items)
        assert {o[2] for o in r["out"]} == {"here"} and r["here"] is False  # and nothing imported colorsys


def test_a_batch_whose_prepared_process_died_is_computed_without_it():
    r = _prepared([[1, 0], [2, 0], [3, 0]], "die")
    assert [o[:2] for o in r["out"]] == [[1, 1], [2, 4], [3, 9]]
    assert not any(o[3] for o in r["out"])  # by this process's own forks, which never loaded colorsys
    assert (r["left"], r["threads"]) == (0, 1)


def test_a_prepared_process_closed_without_a_batch_leaves_nothing_behind():
    assert _prepared([], "close") == {"out": [], "here": False, "left": 0, "threads": 1}
