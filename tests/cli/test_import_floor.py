"""`tiltlab check` imports only what the check uses (issue 13 item 4): the heavy libraries (SciPy,
allantools, matplotlib, aiohttp, psycopg, rich, pymodbus, pyserial) and the modules of the run, the
reports and the history stay out of its process, so that its start-up stays at the import floor."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1].parent

# what `check` must not load for a procedure without `calibrate:` on a station without imu.calibration
NOT_FOR_CHECK = ("scipy", "allantools", "matplotlib", "aiohttp", "psycopg", "rich", "pymodbus", "serial",
                 "pandas", "tiltlab.reports", "tiltlab.engine.core.run.executor", "tiltlab.engine.record.run_folder",
                 "tiltlab.engine.record.history", "tiltlab.engine.app.console_server", "tiltlab.engine.model.calibration_fit",
                 "tiltlab.engine.model.region", "tiltlab.engine.cli.run", "tiltlab.engine.app.session",
                 "tiltlab.drivers.sim.imu",  # the IMU's settings are checked, no IMU simulated (sim_settings.py)
                 "pygls", "lsprotocol", "tiltlab.engine.app.lsp")  # the language server's only

CHILD = r"""
import sys
from tiltlab.engine.cli.main import main
try:
    main(sys.argv[1:], prog_name="tiltlab")
except SystemExit as e:
    code = e.code
modules = sorted(sys.modules)  # before this script's own json
import json
print(json.dumps({"code": code, "modules": modules}), file=sys.stderr)
"""


def loaded_by(*args):
    p = subprocess.run([sys.executable, "-c", CHILD, *args], capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    report = json.loads(p.stderr.strip().splitlines()[-1])
    return report["code"], set(report["modules"])


def heavy(modules):
    return sorted(m for m in modules if any(m == h or m.startswith(h + ".") for h in NOT_FOR_CHECK))


def test_check_of_the_8_step_loads_none_of_the_heavy_modules():
    code, modules = loaded_by("check", "procedures/paper-triaxial-8step.yaml")
    assert code == 0
    assert heavy(modules) == []
    assert "tiltlab.engine.core.check.checker" in modules  # it did check
    assert "json" not in modules  # only --format json writes it


def test_check_with_json_output_loads_none_either():
    code, modules = loaded_by("check", "procedures/paper-xy-resolution.yaml", "--format", "json")
    assert code == 0
    assert heavy(modules) == []


def test_a_run_of_the_8_step_loads_no_module_only_a_feature_needs(tmp_path):
    # numpy.ma (which np.unique asks whether its array is masked) and statistics (the sequential test's
    # NormalDist, for `stop_when_decided`) cost more to import than the 8-step's use of them
    env = dict(os.environ, TILTLAB_REPORT_PLOTS="0")
    p = subprocess.run([sys.executable, "-c", CHILD, "run", "procedures/paper-triaxial-8step.yaml", "--out",
                        str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
    report = json.loads(p.stderr.strip().splitlines()[-1])
    assert report["code"] == 0
    modules = set(report["modules"])
    assert "tiltlab.reports.analysis.sigma.quantised" in modules  # the analysis ran its check
    assert sorted(m for m in modules if m in ("numpy.ma", "statistics")) == []


DEPTH_CHILD = r"""
import json, sys
depth = []
def hook(event, args):
    if event == "import" and args[0] == "numpy" and not depth:
        f, n = sys._getframe(1), 0
        while f is not None:
            n, f = n + 1, f.f_back
        depth.append(n)
sys.addaudithook(hook)
from tiltlab.engine.cli.main import main
try:
    main(sys.argv[1:], prog_name="tiltlab")
except SystemExit as e:
    code = e.code
print(json.dumps({"code": code, "depth": depth}), file=sys.stderr)
"""


@pytest.mark.parametrize("args", [("check", "procedures/paper-triaxial-8step.yaml"),
                                  ("run", "procedures/paper-triaxial-8step.yaml", "--out", "{tmp}")])
def test_numpy_loads_near_the_top_of_the_stack_not_at_the_bottom_of_tiltlabs_packages(tmp_path, args):
    # loaded from the bottom of the chain of tiltlab's packages (32 frames down), numpy's own nested
    # imports crossed an edge of CPython 3.11's 16 kB frame-stack chunks hundreds of times, each an mmap
    # and a munmap; the command loads it first
    env = dict(os.environ, TILTLAB_REPORT_PLOTS="0")
    argv = [a.format(tmp=tmp_path) for a in args]
    p = subprocess.run([sys.executable, "-c", DEPTH_CHILD, *argv], capture_output=True, text=True, cwd=ROOT,
                       timeout=300, env=env)
    report = json.loads(p.stderr.strip().splitlines()[-1])
    assert report["code"] == 0
    assert report["depth"] and report["depth"][0] <= 16, report["depth"]
