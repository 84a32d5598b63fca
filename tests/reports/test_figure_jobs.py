"""The report's figures on two processes: the same figures as drawn one after the other, a child that
dies costs nothing but time, and matplotlib.pyplot is never imported."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tiltlab.reports.render.figure_jobs import Job, run_jobs, split
from tiltlab.testing.synthetic_runs import SynthMeasurement, SynthRun, make_run


def _run(tmp_path, repeats=4):
    ms = [SynthMeasurement(expected_g={"x": 15e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=2, repeat=r)
          for r in range(1, repeats + 1)]
    ms.append(SynthMeasurement(expected_g={"x": 4e-6, "y": 0.0, "z": 0.0}, axes=("x",), step=3,
                               pose_deg={"outer": 0.0, "middle": 80.0, "inner": 0.0}))
    return make_run(tmp_path / "run", SynthRun(ms, noise_density=0.3e-6, seed=2, dwell=4.0))


EQUAL = r"""
import json, os, sys
from tiltlab.reports.analysis.run import analyse_run
from tiltlab.reports.render import plots
from tiltlab.reports.analysis.result import build_result
run, samples, an, station = analyse_run(sys.argv[1])
result = build_result(run, an, None)
pids = []
real_draw = plots.draw
plots.draw = lambda job: (pids.append(os.getpid()), real_draw(job))[1]
serial = plots.all_figures(result, run, samples, an, station, parallel=False)
n_serial = len(pids)
pids.clear()
both = plots.all_figures(result, run, samples, an, station, parallel=True)
print(json.dumps({"equal": both == serial, "order": list(both) == list(serial), "keys": sorted(serial),
                  "drawn_serial": n_serial, "drawn_here": len(pids)}))
"""


def test_figures_drawn_on_two_processes_equal_those_drawn_on_one(tmp_path):
    # in a fresh process: one thread, as under `tiltlab report` (a test process may hold server threads,
    # and then the figures are rightly drawn on one process)
    env = {k: v for k, v in os.environ.items() if k != "TILTLAB_REPORT_PARALLEL"}
    p = subprocess.run([sys.executable, "-c", EQUAL, str(_run(tmp_path))], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.splitlines()[-1])
    assert out["equal"] and out["order"]  # byte for byte the same PNGs, captions, notes, in the same order
    assert {"increments", "series-1", "series-5", "timeline"} <= set(out["keys"])
    # this process drew its share only: the rest came from the child (whose calls are not seen here)
    assert 0 < out["drawn_here"] < out["drawn_serial"]


def _dies_in_a_child(parent):
    if os.getpid() != parent:
        os._exit(3)
    return "drawn here"


def test_a_child_that_dies_leaves_its_figures_to_this_process(monkeypatch):
    monkeypatch.delenv("TILTLAB_REPORT_PARALLEL", raising=False)
    jobs = [Job("big", lambda: "big one", cost=2.0), Job("small", _dies_in_a_child, (os.getpid(),), cost=1.0)]
    assert [j.name for j in split(jobs).child] == ["small"]
    out = run_jobs(jobs)
    assert out["big"].value == "big one" and out["small"].value == "drawn here" and out["small"].note is None


def test_reports_and_region_maps_never_import_pyplot(tmp_path):
    run_dir = _run(tmp_path, repeats=2)
    code = (
        "import sys\n"
        "from tiltlab.reports.render.write import write_all\n"
        "from tiltlab.engine.model.region import plot_region_map, region_map\n"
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
