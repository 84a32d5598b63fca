"""The `tiltlab` script (engine/cli/entry.py): it starts cli.py with the collector off and numpy's BLAS on
one thread, and ends as Python does (profilers, atexit handlers and buffered writers all see the end,
and the status is Python's); `tiltlab run` starts its figure pool once click has read its arguments
(no process at all for --help or a usage error), and leaves no process behind; every other command
starts without it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
EIGHT = REPO / "procedures" / "paper-triaxial-8step.yaml"

# in a fresh process, as the script starts: every fork this process makes is recorded with what was
# loaded at that moment, and printed as the process exits, with the children it still has then (a
# zombie counts: a child never waited for)
SPY = r"""
import atexit, json, os, sys
forks = []
os.register_at_fork(before=lambda: forks.append({
    "click": "click" in sys.modules, "run": "tiltlab.engine.cli.run" in sys.modules,
    "blas": os.environ.get("OPENBLAS_NUM_THREADS")}))
def children():
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == os.getpid():
                        out.append(int(d))
            except (OSError, IndexError, ValueError):
                pass
    return out
atexit.register(lambda: print("FORKS " + json.dumps(forks), "LEFT " + json.dumps(children()), flush=True))
sys.argv = ["tiltlab", *sys.argv[1:]]
from tiltlab.engine.cli.entry import main
main()
"""

# the same, for a command that is not `run`: does it load the figure pool at all?
PLAIN = r"""
import atexit, gc, sys
atexit.register(lambda: print("WORKER", "tiltlab.reports.render.figure_pool" in sys.modules, flush=True))
atexit.register(lambda: print("GC", gc.isenabled(), flush=True))  # the collector, as the command ran
sys.argv = ["tiltlab", *sys.argv[1:]]
from tiltlab.engine.cli.entry import main
main()
"""


def _env() -> dict:
    """Figures on (a suite may switch them off), and numpy's threads as the user left them."""
    return {k: v for k, v in os.environ.items()
            if k not in ("TILTLAB_REPORT_PARALLEL", "TILTLAB_REPORT_PLOTS", "OPENBLAS_NUM_THREADS")}


def _spied(out: str) -> tuple[list, list]:
    """(the forks the process made, the children it still had as it exited)."""
    line = next(line for line in out.splitlines() if line.startswith("FORKS "))
    forks, left = line[len("FORKS "):].split(" LEFT ")
    return json.loads(forks), json.loads(left)


def test_run_starts_its_figure_pool_once_click_has_read_its_arguments(tmp_path):
    p = subprocess.run([sys.executable, "-c", SPY, "run", str(EIGHT), "--out", str(tmp_path / "runs")],
                       capture_output=True, text=True, env=_env(), timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    forks, left = _spied(p.stdout)
    # one fork (the pool's worker, which forks the second drawing process itself), made by run's own
    # code once click had read the arguments, with numpy's BLAS on one thread
    assert forks == [{"click": True, "run": True, "blas": "1"}]
    assert left == []  # and waited for before the process ended
    (run_dir,) = [d for d in (tmp_path / "runs").iterdir() if d.is_dir()]
    assert "data:image/png;base64," in (run_dir / "report.html").read_text(encoding="utf-8")


def test_a_run_that_never_starts_starts_no_process(tmp_path):
    p = subprocess.run([sys.executable, "-c", SPY, "run", "--help"], capture_output=True, text=True, env=_env(),
                       timeout=60, cwd=tmp_path)
    assert p.returncode == 0 and "Usage:" in p.stdout, p.stderr[-2000:]
    assert _spied(p.stdout) == ([], [])
    p = subprocess.run([sys.executable, "-c", SPY, "run"], capture_output=True, text=True, env=_env(), timeout=60,
                       cwd=tmp_path)
    assert p.returncode == 2 and "Missing argument" in p.stderr  # a usage error, still said by click
    assert _spied(p.stdout) == ([], [])


def test_a_run_refused_by_its_check_leaves_no_process(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(EIGHT.read_text(encoding="utf-8").replace("inner by $step", "inner by $stpe"), encoding="utf-8")
    p = subprocess.run([sys.executable, "-c", SPY, "run", str(bad), "--out", str(tmp_path / "runs"),
                        "--station", str(REPO / "procedures" / "stations" / "paper.yaml")],
                       capture_output=True, text=True, env=_env(), timeout=120, cwd=tmp_path)
    assert p.returncode == 1 and "not run" in p.stderr, p.stderr[-2000:]
    forks, left = _spied(p.stdout)
    assert len(forks) == 1 and left == []  # the pool was started, and ended with the command
    p = subprocess.run([sys.executable, "-c", SPY, "run", str(bad), "--realtime", "--out", str(tmp_path / "runs"),
                        "--station", str(REPO / "procedures" / "stations" / "paper.yaml")],
                       capture_output=True, text=True, env=_env(), timeout=120, cwd=tmp_path)
    assert p.returncode == 1 and "not run" in p.stderr, p.stderr[-2000:]
    assert _spied(p.stdout) == ([], [])  # a real-time run draws its figures itself: no pool at all


# what the collector still sees once the script's main() has ended (its atexit handlers run after it)
SEEN = r"""
import atexit, gc, sys
atexit.register(lambda: print("SEEN", len(gc.get_objects()), flush=True))
sys.argv = ["tiltlab", *sys.argv[1:]]
from tiltlab.engine.cli.entry import main
main()
"""


def test_python_s_last_collections_walk_nothing_the_command_left(tmp_path):
    """Python's end collects garbage once more after clearing its modules, walking every object still
    alive: ~5 ms of a `tiltlab check`, after its output was written. The script moves them out of the
    collector's sight as it ends, so that walk finds nothing to do (docs/decisions.md, 112)."""
    p = subprocess.run([sys.executable, "-c", SEEN, "check", str(EIGHT)], capture_output=True, text=True,
                       env=_env(), timeout=60, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    seen = int(p.stdout.split("SEEN")[-1].split()[0])
    assert seen < 200, seen  # the check leaves some 8000, the handler itself a few


def test_other_commands_start_without_the_figure_pool(tmp_path):
    p = subprocess.run([sys.executable, "-c", PLAIN, "check", str(EIGHT)], capture_output=True, text=True,
                       env=_env(), timeout=60, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split()[-4:] == ["GC", "True", "WORKER", "False"]
    # off only while the modules loaded: a long real-time run collects its cycles as ever


# `tiltlab` with a file beside it: an atexit handler registered first (by a command, say) writes it;
# with THREAD a non-daemon thread writes it a little later instead, and with OPEN a buffered writer
# left open (nobody closes it: Python's teardown flushes it)
LEAVE = r"""
import atexit, sys, threading, time
mark = sys.argv.pop(1)
if sys.argv[1] == "THREAD":
    sys.argv.pop(1)
    threading.Thread(target=lambda: (time.sleep(0.3), open(mark, "w").write("thread"))).start()
elif sys.argv[1] == "OPEN":
    sys.argv.pop(1)
    left_open = open(mark, "w")
    left_open.write("buffered")
else:
    atexit.register(lambda: open(mark, "w").write("atexit"))
sys.stdout.write("unflushed, no newline")
sys.argv = ["tiltlab", *sys.argv[1:]]
from tiltlab.engine.cli.entry import main
main()
"""


def _leave(tmp_path, *args):
    mark = tmp_path / "mark"
    p = subprocess.run([sys.executable, "-c", LEAVE, str(mark), *args], capture_output=True, text=True, env=_env(),
                       timeout=60, cwd=tmp_path)
    return p, (mark.read_text() if mark.exists() else None)


def test_the_script_ends_with_the_commands_status_its_atexit_handlers_run_and_its_output_flushed(tmp_path):
    p, mark = _leave(tmp_path, "--version")
    assert (p.returncode, mark) == (0, "atexit") and p.stdout.startswith("unflushed, no newline")
    assert "tiltlab, version" in p.stdout
    (tmp_path / "bad.yaml").write_text("name: x\nsteps: [\n", encoding="utf-8")
    p, mark = _leave(tmp_path, "check", str(tmp_path / "bad.yaml"))
    assert (p.returncode, mark) == (1, "atexit") and "error" in p.stdout + p.stderr
    p, mark = _leave(tmp_path, "check")  # a usage error
    assert (p.returncode, mark) == (2, "atexit") and "Missing argument" in p.stderr


def test_a_thread_still_running_is_waited_for_as_python_would(tmp_path):
    p, mark = _leave(tmp_path, "THREAD", "--version")
    assert p.returncode == 0 and mark == "thread"


def test_a_buffered_writer_left_open_is_flushed_as_python_ends(tmp_path):
    p, mark = _leave(tmp_path, "OPEN", "--version")
    assert p.returncode == 0 and mark == "buffered"


def test_a_profiler_around_the_script_writes_its_profile(tmp_path):
    """`python -m cProfile -o p.out $(which tiltlab) check FILE`: the profile is written once the
    script's main() has returned to the profiler, which an exit that skips Python's never let it do."""
    import pstats

    out = tmp_path / "p.out"
    p = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(out), "-m", "tiltlab.engine.cli.entry", "check",
                        str(EIGHT)], capture_output=True, text=True, env=_env(), timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert out.exists(), "no profile written"
    stats = pstats.Stats(str(out))
    assert any(fn == "main" and "entry.py" in path for path, _, fn in stats.stats)  # the script's own main


# the script's standard output, whose reader leaves once the command is done: only the flush as the
# process ends fails (the first atexit handler registered runs last)
GONE = r"""
import atexit, sys
class Gone:
    left = False
    def write(self, s): return len(s)
    def flush(self):
        if Gone.left:
            raise BrokenPipeError(32, "Broken pipe")
atexit.register(lambda: setattr(Gone, "left", True))
sys.stdout = Gone()
sys.argv = ["tiltlab", *sys.argv[1:]]
from tiltlab.engine.cli.entry import main
main()
"""


def test_a_reader_that_left_makes_the_status_120_as_in_python(tmp_path):
    (tmp_path / "bad.yaml").write_text("name: x\nsteps: [\n", encoding="utf-8")
    for args in (["--version"], ["check", str(tmp_path / "bad.yaml")], ["check"]):  # status 0, 1 and 2
        p = subprocess.run([sys.executable, "-c", GONE, *args], capture_output=True, text=True, env=_env(),
                           timeout=60, cwd=tmp_path)
        assert p.returncode == 120, (args, p.returncode, p.stderr[-2000:])  # what Python says when it cannot flush
