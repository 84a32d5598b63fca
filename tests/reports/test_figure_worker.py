"""The figure worker `tiltlab run` forks at its start: it draws byte for byte what this process would,
a worker that dies leaves its figures to this process, and it never outlives its parent."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run


def _figures_on() -> dict:
    """This environment without the switches that turn the worker off (a suite may set them)."""
    return {k: v for k, v in os.environ.items() if k not in ("TILTLAB_REPORT_PARALLEL", "TILTLAB_REPORT_PLOTS")}


def _run(tmp_path):
    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r)
          for r in range(1, 3)]
    return make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2, dwell=4.0))


# in a fresh process: one thread, as `tiltlab run` is at its start
EQUAL = r"""
import json, os, signal, sys
from tiltlab.reports.analysis.run import analyse_run
from tiltlab.reports.render import figure_worker, plots
from tiltlab.reports.analysis.result import build_result
worker = figure_worker.start()  # before matplotlib is imported here, as in `tiltlab run`
run, samples, an, station = analyse_run(sys.argv[1])
result = build_result(run, an, None)
if sys.argv[2] == "kill":
    os.kill(worker.pid, signal.SIGKILL)
if sys.argv[2] == "kill-after-submit":  # it dies while it draws: nothing (or half a message) comes back
    real_collect = figure_worker.Worker.collect
    figure_worker.Worker.collect = lambda self: (os.kill(self.pid, signal.SIGKILL), real_collect(self))[1]
figure_worker.install(worker)
drawn_here = []
real_draw = plots.draw
plots.draw = lambda job: (drawn_here.append(job.name), real_draw(job))[1]
via_worker = plots.all_figures(result, run, samples, an, station, parallel=True)
n_here = len(drawn_here)
mpl_before = "matplotlib.figure" in sys.modules
here = plots.all_figures(result, run, samples, an, station, parallel=False)
answered, pid = worker.answered, worker.pid
status = os.waitpid(pid, 0)[1] if pid else None  # what worker.stop() waits for, here with its status
print(json.dumps({"equal": via_worker == here, "order": list(via_worker) == list(here), "drawn_here": n_here,
                  "drawn_serial": len(drawn_here) - n_here, "answered": answered,
                  "exit_status": os.WEXITSTATUS(status) if status is not None and os.WIFEXITED(status) else None,
                  "keys": sorted(here), "mpl_here_before": mpl_before}))
"""


def _equal(tmp_path, mode):
    env = _figures_on()
    p = subprocess.run([sys.executable, "-c", EQUAL, str(_run(tmp_path)), mode], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.splitlines()[-1])


def test_the_worker_draws_byte_for_byte_what_this_process_draws(tmp_path):
    out = _equal(tmp_path, "use")
    assert out["equal"] and out["order"]  # the same PNGs, captions and notes, in the same order
    assert {"increments", "series-1", "timeline"} <= set(out["keys"])
    assert out["drawn_here"] == 0 and out["drawn_serial"] > 0  # all of them came from the worker
    assert out["mpl_here_before"] is False  # and matplotlib was never imported in this process for them
    # it answered, then exited on its own (status 0, not killed) once it had reaped its own child
    assert out["answered"] is True and out["exit_status"] == 0


def test_a_worker_that_died_leaves_its_figures_to_this_process(tmp_path):
    out = _equal(tmp_path, "kill")
    assert out["equal"] and out["order"]
    # drawn as without a worker: here, and on the child figure_jobs forks when it can
    assert 0 < out["drawn_here"] <= out["drawn_serial"]
    out = _equal(tmp_path / "2", "kill-after-submit")
    assert out["equal"] and out["order"] and out["drawn_here"] == out["drawn_serial"] > 0  # all drawn here


ORPHAN = r"""
import os, sys
from tiltlab.reports.render import figure_worker
w = figure_worker.start()
print(w.pid, flush=True)
os._exit(0)  # the parent dies without a word: no stop(), no end of file it meant to send
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


def test_the_worker_dies_with_its_parent():
    env = _figures_on()
    p = subprocess.run([sys.executable, "-c", ORPHAN], capture_output=True, text=True, env=env, timeout=60)
    pid = int(p.stdout.split()[0])
    deadline = time.monotonic() + 10
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid)


def test_no_worker_where_figures_are_off_or_drawn_on_one_process(monkeypatch):
    from tiltlab.reports.render import figure_worker

    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    assert figure_worker.start() is None
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "1")
    monkeypatch.setenv("TILTLAB_REPORT_PARALLEL", "0")
    assert figure_worker.start() is None


EARLY = r"""
import json, os, signal, sys, time
from tiltlab.reports.render import figure_worker
lark_before = "lark" in sys.modules
figure_worker.prestart()  # as `tiltlab run` is looked up: after numpy, before run's own modules
early = figure_worker._early.pid
numpy_here = "numpy" in sys.modules and not lark_before
if sys.argv[1] == "die":
    os.kill(early, signal.SIGKILL)
    time.sleep(0.2)
if sys.argv[1] == "drop":
    figure_worker.drop_early()
    print(json.dumps({"early": early, "left": figure_worker._early is None}))
    sys.exit(0)
w = figure_worker.start()
print(json.dumps({"early": early, "handed": w.pid, "numpy_here": numpy_here, "again": figure_worker._early is None}))
w.stop()
"""


def _early(mode):
    env = _figures_on()
    p = subprocess.run([sys.executable, "-c", EARLY, mode], capture_output=True, text=True, env=env, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.splitlines()[-1])


def test_the_worker_forked_as_run_is_looked_up_is_the_one_the_run_takes():
    out = _early("use")
    assert out["handed"] == out["early"] and out["again"]
    assert out["numpy_here"] is True  # numpy imported before the fork (the worker inherits it), nothing else of run


def test_a_worker_forked_early_that_died_is_replaced_and_one_not_wanted_is_stopped():
    out = _early("die")
    assert out["handed"] != out["early"] and out["handed"] > 0
    out = _early("drop")
    assert out["left"] and not _alive(out["early"])


def test_looking_up_run_forks_the_worker_and_a_real_time_run_stops_it(monkeypatch):
    import click

    from tiltlab.engine.cli import main as cli
    from tiltlab.reports.render import figure_worker

    monkeypatch.delenv("TILTLAB_REPORT_PLOTS", raising=False)
    monkeypatch.delenv("TILTLAB_REPORT_PARALLEL", raising=False)
    monkeypatch.setattr(figure_worker, "_early", None)
    forked = []
    monkeypatch.setattr(figure_worker, "_fork_worker", lambda: forked.append(1) or "worker")
    cli.main.get_command(click.Context(cli.main), "check")
    assert forked == []  # only `run` has figures to draw
    cli.main.get_command(click.Context(cli.main), "run")
    assert forked == [1] and figure_worker._early == "worker"
    stopped = []
    monkeypatch.setattr(figure_worker, "_early", type("W", (), {"stop": lambda self: stopped.append(1)})())
    figure_worker.drop_early()
    assert stopped == [1] and figure_worker._early is None


SKIP = r"""
import json, sys
from tiltlab.reports.render import figure_worker
if sys.argv[1] == "skip":
    figure_worker._skip_set_docstrings()
from matplotlib.lines import Line2D
line = Line2D([0, 1], [0, 1])
line.set(color="r", linewidth=2.5)  # set() works the same without its generated docstring
print(json.dumps({"doc": Line2D.set.__doc__ or "", "color": line.get_color(), "lw": line.get_linewidth()}))
"""


def test_the_worker_skips_matplotlibs_set_docstrings_and_set_still_works():
    outs = {}
    for mode in ("skip", "plain"):
        p = subprocess.run([sys.executable, "-c", SKIP, mode], capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr[-2000:]
        outs[mode] = json.loads(p.stdout.splitlines()[-1])
    assert "Supported properties" in outs["plain"]["doc"]  # what a plain import builds
    assert "Supported properties" not in outs["skip"]["doc"]  # and the worker does not
    assert outs["skip"]["color"] == outs["plain"]["color"] == "r" and outs["skip"]["lw"] == outs["plain"]["lw"] == 2.5


def test_the_worker_keeps_freed_memory_where_malloc_is_glibcs():
    from tiltlab.reports.render import figure_worker

    calls = []

    class Libc:
        def mallopt(self, param, value):
            calls.append((param, value))
            return 1

    figure_worker._keep_freed_memory(Libc())
    # no mmap() of its own below 256 MiB, no trimming below 1 GiB: a figure's buffers are reused, not refaulted
    assert calls == [(-3, 1 << 28), (-1, 1 << 30)]
    figure_worker._keep_freed_memory(None)  # no libc handle (prctl failed): nothing, and no error
    figure_worker._keep_freed_memory(object())  # a libc without mallopt (musl): the same


UNTAKEN = r"""
import sys
from tiltlab.reports.render import figure_worker
figure_worker.prestart()  # `tiltlab run --help`, or a usage error: run_command never takes it
print(figure_worker._early.pid, flush=True)
sys.exit(2)
"""


def test_a_worker_forked_early_and_never_taken_is_stopped_and_waited_for_at_exit():
    env = _figures_on()
    p = subprocess.run([sys.executable, "-c", UNTAKEN], capture_output=True, text=True, env=env, timeout=60)
    assert p.returncode == 2, p.stderr[-2000:]
    pid = int(p.stdout.split()[0])
    assert not os.path.exists(f"/proc/{pid}")  # reaped by this process itself: not even a zombie left to init


def test_the_jobs_sent_to_the_worker_carry_no_station_and_so_no_yaml_loader(tmp_path, monkeypatch):
    # the worker unpickles its jobs on the run's longest chain: a Station would import its YAML loader
    # there (~15 ms); an effective-angle map needs only the station's geometry
    import pickle

    from tiltlab.reports.analysis.result import build_result
    from tiltlab.reports.analysis.run import analyse_run
    from tiltlab.reports.render import figure_jobs, plots

    run, samples, an, station = analyse_run(_run(tmp_path))
    sent = []
    monkeypatch.setattr(figure_jobs, "start_jobs",
                        lambda jobs, parallel=True: sent.extend(jobs) or figure_jobs.Running(figure_jobs.Split(), None))
    plots.start_figures(build_result(run, an, None), run, samples, an, station, parallel=False)
    assert station is not None and any(j.name.startswith("region-") for j in sent)
    data = pickle.dumps(sent, protocol=pickle.HIGHEST_PROTOCOL)
    assert b"tiltlab.engine.model.station" not in data and b"srcyaml" not in data


GC_STATE = r"""
import gc, json
from tiltlab.reports.render import figure_worker
from tiltlab.reports.render.figure_jobs import Job
gc.disable()  # as cli.py forks it under the `tiltlab` script: with the collector off (engine/cli/entry.py)
worker = figure_worker.start()
gc.enable()
# drawn by the worker, as a figure would be: the collector's state there, and matplotlib's modules frozen
print(json.dumps({"sent": worker.submit([Job("gc", gc.isenabled), Job("frozen", gc.get_freeze_count)]),
                  "got": worker.collect()}))
worker.stop()
"""


def test_the_worker_draws_with_the_collector_on_after_loading_with_it_off():
    p = subprocess.run([sys.executable, "-c", GC_STATE], capture_output=True, text=True, env=_figures_on(),
                       timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.splitlines()[-1])
    assert out["sent"] is True
    assert out["got"]["gc"][0] is True  # a report of many figures frees their cycles as it goes
    assert out["got"]["frozen"][0] > 10_000  # what matplotlib's import built (~100k objects): never walked again


def _children(pid: int) -> list[int]:
    """The live processes whose parent is `pid` (from /proc: no CONFIG_PROC_CHILDREN needed)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    state, ppid = f.read().rsplit(")", 1)[1].split()[:2]
            except (FileNotFoundError, ProcessLookupError, IndexError):
                continue
            if int(ppid) == pid and state not in ("Z", "X"):
                out.append(int(d))
    return out


def _state(pid: int) -> str | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return None


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def test_a_killed_run_leaves_no_drawing_child(tmp_path):
    """SIGKILL of `tiltlab run` while its figure worker's child draws: the kernel kills the worker
    (PR_SET_PDEATHSIG) and the worker's death kills the drawing child the same way. The child is
    stopped (SIGSTOP) before the kill, so that only a signal from the kernel can end it: an orphan
    that would finish its figures and then exit is caught as well."""
    eight = os.path.join(os.path.dirname(os.path.dirname(__file__)), "..", "procedures", "paper-triaxial-8step.yaml")
    p = subprocess.Popen([sys.executable, "-m", "tiltlab.engine.cli.entry", "run", eight, "--out", str(tmp_path / "runs")],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_figures_on(), cwd=tmp_path)
    drawing = None
    try:
        deadline = time.monotonic() + 60
        while drawing is None and p.poll() is None and time.monotonic() < deadline:
            # the worker is `tiltlab run`'s only child; its child exists only while it draws
            drawing = next((c for w in _children(p.pid) for c in _children(w)), None)
            if drawing is None:
                time.sleep(0.001)
        assert drawing is not None, "no drawing child seen while the run lasted"
        # stopped once it is drawing (20 ms of CPU: well past its first statements, where it asks for
        # the signal; its share of the figures takes several times that)
        while _cpu_s(drawing) < 0.02 and _alive(drawing) and time.monotonic() < deadline:
            time.sleep(0.001)
        os.kill(drawing, signal.SIGSTOP)
        deadline = time.monotonic() + 5
        while _state(drawing) not in ("T", None) and time.monotonic() < deadline:
            time.sleep(0.005)
        assert _state(drawing) == "T", "the drawing child ended before it could be stopped"
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
        deadline = time.monotonic() + 10
        while _alive(drawing) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not _alive(drawing), "the drawing child outlived the killed run"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        if drawing is not None and _alive(drawing):
            os.kill(drawing, signal.SIGKILL)
