"""The figure pool: the one `tiltlab run` starts early, and the worker a report without it shares its
figures with, draw byte for byte what this process would; a worker that dies leaves its figures to
this process; no drawing process outlives its parent; matplotlib.pyplot is never imported."""

from __future__ import annotations

import inspect
import json
import os
import signal
import subprocess
import sys
import time

from tiltlab.reports.render.figure_pool import Job, run_jobs, split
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
from tiltlab.reports.render import figure_pool, plots
from tiltlab.reports.analysis.result import build_result
pool = figure_pool.start()  # before matplotlib is imported here, as in `tiltlab run`
(worker,) = pool.context.processes
run, samples, an, station = analyse_run(sys.argv[1])
result = build_result(run, an, None)
if sys.argv[2] == "kill":
    os.kill(worker.pid, signal.SIGKILL)
if sys.argv[2] == "kill-after-submit":  # it dies while it draws: nothing (or half a message) comes back
    real_theirs = figure_pool.Drawing._theirs
    figure_pool.Drawing._theirs = lambda self: (self.future and os.kill(worker.pid, signal.SIGKILL), real_theirs(self))[1]
figure_pool.install(pool)
drawn_here = []
real_draw = figure_pool.draw
figure_pool.draw = lambda job: (drawn_here.append(job.name), real_draw(job))[1]
via_pool = plots.all_figures(result, run, samples, an, station, parallel=True)
n_here = len(drawn_here)
mpl_before = "matplotlib.figure" in sys.modules
here = plots.all_figures(result, run, samples, an, station, parallel=False)
print(json.dumps({"equal": via_pool == here, "order": list(via_pool) == list(here), "drawn_here": n_here,
                  "drawn_serial": len(drawn_here) - n_here, "exit_status": worker.exitcode,
                  "keys": sorted(here), "mpl_here_before": mpl_before}))
"""


def _equal(tmp_path, mode):
    env = _figures_on()
    p = subprocess.run([sys.executable, "-c", EQUAL, str(_run(tmp_path)), mode], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.splitlines()[-1])


def test_the_pool_draws_byte_for_byte_what_this_process_draws(tmp_path):
    out = _equal(tmp_path, "use")
    assert out["equal"] and out["order"]  # the same PNGs, captions and notes, in the same order
    assert {"increments", "series-1", "timeline"} <= set(out["keys"])
    assert out["drawn_here"] == 0 and out["drawn_serial"] > 0  # all of them came from the pool
    assert out["mpl_here_before"] is False  # and matplotlib was never imported in this process for them
    # its worker answered, then exited on its own once the report was done (status 0, not killed)
    assert out["exit_status"] == 0


def test_a_worker_that_died_leaves_its_figures_to_this_process(tmp_path):
    out = _equal(tmp_path, "kill")
    assert out["equal"] and out["order"] and out["drawn_here"] == out["drawn_serial"] > 0  # all drawn here
    out = _equal(tmp_path / "2", "kill-after-submit")
    assert out["equal"] and out["order"] and out["drawn_here"] == out["drawn_serial"] > 0
    assert out["exit_status"] == -9  # the one this test killed


ORPHAN = r"""
import os, sys
from tiltlab.reports.render import figure_pool
pool = figure_pool.start()
print(pool.context.processes[0].pid, flush=True)
os._exit(0)  # the parent dies without a word: no close(), no end of file it meant to send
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


def test_no_pool_where_figures_are_off_or_drawn_on_one_process(monkeypatch):
    from tiltlab.reports.render import figure_pool

    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "0")
    assert figure_pool.start() is None
    monkeypatch.setenv("TILTLAB_REPORT_PLOTS", "1")
    monkeypatch.setenv("TILTLAB_REPORT_PARALLEL", "0")
    assert figure_pool.start() is None


SKIP = r"""
import json, sys
from tiltlab.reports.render import figure_pool
if sys.argv[1] == "skip":
    figure_pool._skip_set_docstrings()
from matplotlib.lines import Line2D
line = Line2D([0, 1], [0, 1])
line.set(color="r", linewidth=2.5)  # set() works the same without its generated docstring
print(json.dumps({"doc": Line2D.set.__doc__ or "", "color": line.get_color(), "lw": line.get_linewidth()}))
"""


def test_a_worker_skips_matplotlibs_set_docstrings_and_set_still_works():
    outs = {}
    for mode in ("skip", "plain"):
        p = subprocess.run([sys.executable, "-c", SKIP, mode], capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr[-2000:]
        outs[mode] = json.loads(p.stdout.splitlines()[-1])
    assert "Supported properties" in outs["plain"]["doc"]  # what a plain import builds
    assert "Supported properties" not in outs["skip"]["doc"]  # and the worker does not
    assert outs["skip"]["color"] == outs["plain"]["color"] == "r" and outs["skip"]["lw"] == outs["plain"]["lw"] == 2.5


def test_a_worker_keeps_freed_memory_where_malloc_is_glibcs():
    from tiltlab.reports.render import figure_pool

    calls = []

    class Libc:
        def mallopt(self, param, value):
            calls.append((param, value))
            return 1

    figure_pool._keep_freed_memory(Libc())
    # no mmap() of its own up to 2 MiB, no trimming below 1 GiB: a figure's buffers are reused, not
    # refaulted; larger blocks are given back once freed (both drawing processes peak at the same time)
    assert calls == [(-3, 1 << 21), (-1, 1 << 30)]
    figure_pool._keep_freed_memory(None)  # no libc handle (prctl failed): nothing, and no error
    figure_pool._keep_freed_memory(object())  # a libc without mallopt (musl): the same


def test_the_jobs_sent_to_the_pool_carry_no_station_and_so_no_yaml_loader(tmp_path, monkeypatch):
    # the worker unpickles its jobs on the run's longest chain: a Station would import its YAML loader
    # there; an effective-angle map needs only the station's geometry
    import pickle

    from tiltlab.reports.analysis.result import build_result
    from tiltlab.reports.analysis.run import analyse_run
    from tiltlab.reports.render import figure_pool, plots

    run, samples, an, station = analyse_run(_run(tmp_path))
    sent = []
    monkeypatch.setattr(plots, "start_jobs", lambda jobs, parallel=True: sent.extend(jobs) or figure_pool.Drawing([], []))
    plots.start_figures(build_result(run, an, None), run, samples, an, station, parallel=False)
    assert station is not None and any(j.name.startswith("region-") for j in sent)
    data = pickle.dumps(sent, protocol=pickle.HIGHEST_PROTOCOL)
    assert b"tiltlab.engine.model.station" not in data and b"srcyaml" not in data


GC_STATE = r"""
import gc, json
from tiltlab.reports.render import figure_pool
from tiltlab.reports.render.figure_pool import Job
gc.disable()  # as a pool forked under the `tiltlab` script while its modules load (engine/cli/entry.py)
pool = figure_pool.start()
gc.enable()
# drawn by the worker, as a figure would be: the collector's state there, and matplotlib's modules frozen
got = pool.submit(figure_pool.draw_each, [Job("gc", gc.isenabled), Job("frozen", gc.get_freeze_count)]).result()
print(json.dumps({"got": got}))
pool.close()
"""


def test_a_worker_draws_with_the_collector_on_after_loading_with_it_off():
    p = subprocess.run([sys.executable, "-c", GC_STATE], capture_output=True, text=True, env=_figures_on(),
                       timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.splitlines()[-1])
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
    """SIGKILL of `tiltlab run` while its figure pool's worker and that worker's own child draw: the
    kernel kills the worker (PR_SET_PDEATHSIG) and the worker's death kills the drawing child the same way. The child is
    stopped (SIGSTOP) before the kill, so that only a signal from the kernel can end it: an orphan
    that would finish its figures and then exit is caught as well."""
    eight = os.path.join(os.path.dirname(os.path.dirname(__file__)), "..", "procedures", "paper-triaxial-8step.yaml")
    p = subprocess.Popen([sys.executable, "-m", "tiltlab.engine.cli.entry", "run", eight, "--out", str(tmp_path / "runs")],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_figures_on(), cwd=tmp_path)
    drawing = None
    try:
        deadline = time.monotonic() + 60
        while drawing is None and p.poll() is None and time.monotonic() < deadline:
            # the pool's worker is `tiltlab run`'s only child; its child exists only while it draws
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


# a report without the early pool (`tiltlab report`): this process and one worker share the figures
def _run_of_groups(tmp_path, repeats=4):
    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r)
          for r in range(1, repeats + 1)]
    ms.append(SynthMeasurement(expected_g={"x": 4e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=3,
                               pose_deg={"outer": 0.0, "middle": 80.0, "inner": 0.0}))
    return make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2, dwell=4.0))


SHARED = r"""
import json, os, sys
from tiltlab.reports.analysis.run import analyse_run
from tiltlab.reports.render import figure_pool, plots
from tiltlab.reports.analysis.result import build_result
run, samples, an, station = analyse_run(sys.argv[1])
result = build_result(run, an, None)
pids = []
real_draw = figure_pool.draw
figure_pool.draw = lambda job: (pids.append(os.getpid()), real_draw(job))[1]
serial = plots.all_figures(result, run, samples, an, station, parallel=False)
n_serial = len(pids)
pids.clear()
both = plots.all_figures(result, run, samples, an, station, parallel=True)
print(json.dumps({"equal": both == serial, "order": list(both) == list(serial), "keys": sorted(serial),
                  "drawn_serial": n_serial, "drawn_here": len(pids)}))
"""


def test_figures_shared_with_a_worker_equal_those_drawn_on_one_process(tmp_path):
    # in a fresh process: one thread, as under `tiltlab report` (a test process may hold server threads,
    # and then the figures are rightly drawn on one process)
    env = {k: v for k, v in os.environ.items() if k != "TILTLAB_REPORT_PARALLEL"}
    p = subprocess.run([sys.executable, "-c", SHARED, str(_run_of_groups(tmp_path))], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.splitlines()[-1])
    assert out["equal"] and out["order"]  # byte for byte the same PNGs, captions, notes, in the same order
    assert {"increments", "series-1", "series-5", "timeline"} <= set(out["keys"])
    # this process drew its share only: the rest came from the worker (whose calls are not seen here)
    assert 0 < out["drawn_here"] < out["drawn_serial"]


def _dies_in_a_worker(parent):
    if os.getpid() != parent:
        os._exit(3)
    return "drawn here"


def test_a_worker_that_dies_leaves_its_share_to_this_process(monkeypatch):
    monkeypatch.delenv("TILTLAB_REPORT_PARALLEL", raising=False)
    jobs = [Job("big", lambda: "big one", cost=2.0), Job("small", _dies_in_a_worker, (os.getpid(),), cost=1.0)]
    assert [j.name for j in split(jobs).pool] == ["small"]
    out = run_jobs(jobs)
    assert out["big"].value == "big one" and out["small"].value == "drawn here" and out["small"].note is None


def test_reports_and_region_maps_never_import_pyplot(tmp_path):
    run_dir = _run_of_groups(tmp_path, repeats=2)
    code = (
        "import sys\n"
        "from tiltlab.reports.render.write import write_all\n"
        "from tiltlab.engine.model.region import region_map\n"
        "from tiltlab.reports.render.region_plot import plot_region_map\n"
        "from tiltlab.engine.model.station import load_station\n"
        "import numpy as np\n"
        f"write_all({str(run_dir)!r}, plots=True)\n"
        "st = load_station(sys.argv[1])\n"
        "m = region_map(st.geometry, np.zeros(3), np.radians([0, 0, 2 / 3600]), ['x'], 1e-6, ('middle', 'inner'), n=41)\n"
        f"plot_region_map(m, {str(tmp_path / 'map.png')!r})\n"
        "print('matplotlib.figure' in sys.modules, 'matplotlib.pyplot' in sys.modules)\n")
    station = os.path.join(os.path.dirname(os.path.dirname(__file__)), "..", "procedures", "stations", "paper.yaml")
    env = dict(os.environ, TILTLAB_REPORT_PARALLEL="1")
    p = subprocess.run([sys.executable, "-c", code, station], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split() == ["True", "False"]  # figures were drawn, and without pyplot
    assert 'class="plot"' in (run_dir / "report.html").read_text() and (tmp_path / "map.png").stat().st_size > 1000


FAILING = r"""
import json, os, sys
from tiltlab.reports.render import figure_pool, plots
from tiltlab.reports.render.write import write_all
def no_ink(*args):
    raise RuntimeError("no ink")
plots.timeline_figure = no_ink  # the pool's workers are forked after this: they draw it too
if sys.argv[2] == "early":
    figure_pool.install(figure_pool.start())
write_all(sys.argv[1], plots=True)
html = open(os.path.join(sys.argv[1], "report.html"), encoding="utf-8").read()
print(json.dumps({"pngs": html.count("data:image/png;base64,"), "note": "figure timeline could not be drawn: "
                  "RuntimeError: no ink" in html, "children": _children(os.getpid())}))
"""


def test_a_figure_that_fails_is_a_note_and_the_report_keeps_the_others(tmp_path):
    source = inspect.getsource(_children)  # the same /proc reading, in the child
    for mode in ("early", "shared"):
        run_dir = _run(tmp_path / mode)
        p = subprocess.run([sys.executable, "-c", source + "\n" + FAILING, str(run_dir), mode], capture_output=True,
                           text=True, env=_figures_on(), timeout=120)
        assert p.returncode == 0, p.stderr[-2000:]
        out = json.loads(p.stdout.splitlines()[-1])
        assert out["note"] and out["pngs"] >= 2, (mode, out)  # the timeline said, the other figures drawn
        assert out["children"] == [], mode  # and the pool's workers ended with the report


RENDERED = r"""
import json, os, sys
from tiltlab.reports.analysis.run import analyse_run
from tiltlab.reports.render import html
from tiltlab.reports.render.write import build
result, run, samples, an, station = build(sys.argv[1])
page = html.render(result, run, samples, an, station)  # no figures started before: it draws them itself
print(json.dumps({"pngs": page.count("data:image/png;base64,"), "children": _children(os.getpid())}))
"""


def test_a_page_that_draws_its_own_figures_leaves_no_worker(tmp_path):
    source = inspect.getsource(_children)  # the same /proc reading, in the child
    p = subprocess.run([sys.executable, "-c", source + "\n" + RENDERED, str(_run(tmp_path))], capture_output=True,
                       text=True, env=_figures_on(), timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.splitlines()[-1])
    assert out["pngs"] >= 2 and out["children"] == []
