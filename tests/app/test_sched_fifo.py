"""engine/app/sched_fifo.py and `--sched-fifo` of `tiltlab run` and `tiltlab emulate`: the system's
refusal for real (a child process without CAP_SYS_NICE and with RLIMIT_RTPRIO 0), the usage errors,
and the policy given back at the run's end."""

import os
import resource
import shutil
import socket
import subprocess
import sys
import threading

import pytest
from click.testing import CliRunner
from runtime_helpers import REPO, TILTLAB, write_procedure

from tiltlab.engine.app.sched_fifo import Fifo, FifoRefused
from tiltlab.engine.cli import main as cli

LAB_MODBUS = REPO / "procedures" / "stations" / "lab-modbus.yaml"


def _no_rtprio():  # in the child, before exec: no real-time priority by the resource limit
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))


def unprivileged(cmd):
    """`cmd` as a process the system must refuse SCHED_FIFO: RLIMIT_RTPRIO 0 and, for root, no
    CAP_SYS_NICE (setpriv drops it from the bounding and inheritable sets: a root whose interpreter
    lives under a 0700 home cannot simply become `nobody` and still run it). Skips where the machine
    cannot make such a process or grants SCHED_FIFO anyway."""
    if not sys.platform.startswith("linux"):
        pytest.skip("SCHED_FIFO is Linux's")
    prefix = []
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("root without setpriv (util-linux) cannot drop CAP_SYS_NICE for a child here")
        prefix = ["setpriv", "--bounding-set=-sys_nice", "--inh-caps=-sys_nice"]
    probe = subprocess.run(prefix + [sys.executable, "-c",
                                     "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))"],
                           preexec_fn=_no_rtprio, capture_output=True)
    if probe.returncode == 0:
        pytest.skip("this machine grants SCHED_FIFO without CAP_SYS_NICE and RLIMIT_RTPRIO")
    return prefix + cmd




def in_thread(fn):
    out = {}

    def body():
        try:
            out["value"] = fn()
        except BaseException as e:  # pragma: no cover - shown by the assert
            out["error"] = e
    t = threading.Thread(target=body)
    t.start()
    t.join(10)
    if "error" in out:
        raise out["error"]
    return out["value"]


def fifo_allowed() -> bool:
    def probe():
        try:
            Fifo(10).close()
        except FifoRefused:
            return False
        return True
    return in_thread(probe)  # a thread of its own: the test process's main thread never changes policy


def test_a_run_the_system_refuses_sched_fifo_ends_with_one_line_and_sends_nothing(tmp_path):
    """The lab station's table and IMU both point at a listening socket: no driver connects to it."""
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    env = dict(os.environ, TILTLAB_TABLE_PORT=str(port), TILTLAB_IMU_PORT=f"socket://127.0.0.1:{port}")
    proc = write_procedure(tmp_path, "  - start imu\n  - wait 1 s\n", station=LAB_MODBUS)
    out = tmp_path / "runs"
    p = subprocess.run(unprivileged(TILTLAB + ["run", str(proc), "--sched-fifo", "10", "--out", str(out)]),
                       preexec_fn=_no_rtprio, capture_output=True, text=True, env=env, cwd=REPO, timeout=60)
    assert p.returncode == 1, p.stdout + p.stderr
    assert p.stderr.splitlines() == [
        f"{proc}: not run: --sched-fifo 10: the system refused SCHED_FIFO priority 10 (operation not permitted: "
        "it needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO (`ulimit -r`) of at least 10, which is 0 here; "
        "in a container, also real-time runtime for its cgroup); nothing was sent to the station"]
    assert "Traceback" not in p.stdout and not out.exists()
    listener.settimeout(0.2)
    with pytest.raises(socket.timeout):
        listener.accept()
    listener.close()


def test_an_emulator_the_system_refuses_sched_fifo_serves_nothing():
    p = subprocess.run(unprivileged(TILTLAB + ["emulate", "table-modbus", "--port", "0", "--sched-fifo", "10"]),
                       preexec_fn=_no_rtprio, capture_output=True, text=True, cwd=REPO, timeout=60)
    assert p.returncode == 1, p.stdout + p.stderr
    assert p.stdout == ""  # no address line, no `ready`
    (line,) = p.stderr.splitlines()
    assert line.startswith("Error: --sched-fifo 10: the system refused SCHED_FIFO priority 10 (operation not permitted")
    assert line.endswith("; nothing was served")


@pytest.mark.parametrize("args, message", [
    (["--sched-fifo", "10"], "--sched-fifo needs real time (--realtime, or a hardware station)"),
    (["--realtime", "--sched-fifo", "0"], "0 is not in the range 1<=x<=99"),
])
def test_sched_fifo_in_virtual_time_or_out_of_range_is_a_usage_error(tmp_path, args, message):
    proc = write_procedure(tmp_path, "  - wait 1 s\n")
    r = CliRunner().invoke(cli.main, ["run", str(proc), "--out", str(tmp_path / "runs"), *args])
    assert r.exit_code == 2, r.output
    assert message in r.output
    assert not (tmp_path / "runs").exists()


def test_the_run_gives_its_policy_back_at_its_end_state():
    """Fifo is the run's observer: the end state (before the reports) restores the former policy."""
    if not fifo_allowed():
        pytest.skip("this machine refuses SCHED_FIFO")

    def body():
        seen = []
        with Fifo(10) as fifo:
            seen.append(os.sched_getscheduler(0))
            fifo.state("running", "paused", "")
            seen.append(os.sched_getscheduler(0))
            fifo.state("running", "completed", "all steps completed")
            seen.append(os.sched_getscheduler(0))
        return seen

    assert in_thread(body) == [os.SCHED_FIFO, os.SCHED_FIFO, os.SCHED_OTHER]
