"""Files from elsewhere cannot hang tiltlab or make it show what it must not (issue 9, items 16, 17).

Every command that reads YAML (check, run, test, region --station, emulate --station, resume, report)
refuses an alias bomb or a recursive alias at the alias's place, in well under a second, and a
`station:` that is not a station file is refused without a line of it on the screen. Each command runs
in a subprocess with a timeout, so that a regression fails here rather than hangs the suite.
"""

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from runtime_helpers import TILTLAB, run_cli

ROOT = Path(__file__).resolve().parents[1].parent
PAPER = ROOT / "procedures" / "stations" / "paper.yaml"
LAUGHS = ('a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
          + "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 10)))
PROCEDURE = "tiltlab: 1\nprocedure: p\nstation: station.yaml\nsteps:\n  - move inner to 1 deg\n  - home\n"


def refused_fast(args, cwd, where: str, timeout: float = 30.0) -> str:
    """`tiltlab ARGS` exits 1 within the timeout, with an E001 at `where` (file:line:col) and no traceback."""
    t0 = time.monotonic()
    p = run_cli(args, cwd, timeout=timeout)
    wall = time.monotonic() - t0
    out = p.stdout + p.stderr
    assert p.returncode == 1, out
    assert "Traceback" not in out
    assert f"{where}: error[E001]" in out, out
    assert wall < 10, f"took {wall:.1f} s"  # a hang guard; bench/bench_bad_yaml.py times the refusal (~0.1 ms)
    return out


@pytest.fixture()
def lab(tmp_path):
    shutil.copyfile(PAPER, tmp_path / "station.yaml")
    (tmp_path / "p.yaml").write_text(PROCEDURE, encoding="utf-8")
    (tmp_path / "bomb.yaml").write_text(PROCEDURE + LAUGHS, encoding="utf-8")  # a1's first *a0 is at 8:10
    (tmp_path / "cycle.yaml").write_text(PROCEDURE + "x: &a [*a]\n", encoding="utf-8")  # *a at 7:8
    station = PAPER.read_text(encoding="utf-8")
    (tmp_path / "bomb-station.yaml").write_text(station + LAUGHS, encoding="utf-8")
    (tmp_path / "cycle-station.yaml").write_text(station + "x: &a [*a]\n", encoding="utf-8")
    return tmp_path


def line_of(path: Path, text: str) -> int:
    return next(i for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if text in line)


def test_check_run_and_test_refuse_aliases_in_a_procedure(lab):
    out = refused_fast(["check", "cycle.yaml"], lab, "cycle.yaml:7:8")
    assert "recursive YAML alias *a" in out
    refused_fast(["check", "bomb.yaml"], lab, "bomb.yaml:8:10")
    refused_fast(["run", "bomb.yaml", "--out", "runs"], lab, "bomb.yaml:8:10")
    refused_fast(["run", "cycle.yaml", "--out", "runs"], lab, "cycle.yaml:7:8")
    assert not (lab / "runs").exists() or not any(p.is_dir() for p in (lab / "runs").iterdir())  # nothing ran, nothing sent
    refused_fast(["test", "bomb.yaml"], lab, "bomb.yaml:8:10")


def test_every_station_loader_refuses_aliases(lab):
    bomb_line = line_of(lab / "bomb-station.yaml", "a1: &a1")
    cycle_line = line_of(lab / "cycle-station.yaml", "x: &a")
    refused_fast(["check", "p.yaml", "--station", "cycle-station.yaml"], lab, f"cycle-station.yaml:{cycle_line}:8")
    refused_fast(["run", "p.yaml", "--station", "bomb-station.yaml", "--out", "runs"], lab,
                 f"bomb-station.yaml:{bomb_line}:10")
    refused_fast(["region", "--station", "bomb-station.yaml", "--move", "inner=2arcsec", "--axis", "x",
                  "--over", "inner"], lab, f"bomb-station.yaml:{bomb_line}:10")
    refused_fast(["emulate", "imu", "--station", "cycle-station.yaml"], lab, f"cycle-station.yaml:{cycle_line}:8")


def _interrupted_run(lab: Path) -> Path:
    """A run folder as a crash after step 1 leaves it: the journal ends after the first step_end."""
    p = run_cli(["run", "p.yaml", "--out", "runs"], lab)
    assert p.returncode == 0, p.stdout + p.stderr
    run_dir = next(p for p in (lab / "runs").iterdir() if p.is_dir())  # runs/ also holds tiltlab.sqlite
    journal = run_dir / "journal.jsonl"
    lines = journal.read_text(encoding="utf-8").splitlines(keepends=True)
    first_end = next(i for i, line in enumerate(lines) if '"step_end"' in line)
    journal.write_text("".join(lines[:first_end + 1]), encoding="utf-8")
    for name in ("result.json", "report.html", "report.md"):
        (run_dir / name).unlink(missing_ok=True)
    return run_dir


def test_resume_and_report_of_a_folder_with_a_bombed_copy(lab):
    run_dir = _interrupted_run(lab)
    with open(run_dir / "procedure.yaml", "a", encoding="utf-8") as f:
        f.write(LAUGHS)
    t0 = time.monotonic()
    p = run_cli(["resume", str(run_dir)], lab, timeout=30)
    assert p.returncode == 1 and "Traceback" not in p.stderr and "error[" in p.stderr, p.stdout + p.stderr
    # the report reads the copies only for their header: it is still made, and quickly
    with open(run_dir / "station.yaml", "a", encoding="utf-8") as f:
        f.write("x: &a [*a]\n")
    p = run_cli(["report", str(run_dir)], lab, timeout=30)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stdout + p.stderr
    assert (run_dir / "result.json").exists()
    assert time.monotonic() - t0 < 20


def test_a_station_that_is_not_a_station_file_is_never_shown(lab):
    secret = "sEcReT-9f3a"
    env = dict(os.environ, TILTLAB_TEST_SECRET=secret)
    (lab / "environ.yaml").write_text("tiltlab: 1\nprocedure: p\nstation: /proc/self/environ\nsteps: [home]\n",
                                      encoding="utf-8")
    # a copy of a shadow file under a .yaml name: it parses as a YAML mapping, but not a station's
    (lab / "shadow.yaml").write_text(f"root:$6${secret}:19000:0:99999:7:::\n", encoding="utf-8")
    (lab / "sh.yaml").write_text("tiltlab: 1\nprocedure: p\nstation: shadow.yaml\nsteps: [home]\n", encoding="utf-8")
    (lab / "binary.yaml").write_bytes(f"{secret}: \xff\xfe\n".encode("latin-1"))
    (lab / "bin.yaml").write_text("tiltlab: 1\nprocedure: p\nstation: binary.yaml\nsteps: [home]\n", encoding="utf-8")
    (lab / "list.yaml").write_text(f"- {secret}\n", encoding="utf-8")
    (lab / "shadow").write_text(f"root:$6${secret}:19000:0:99999:7:::\n", encoding="utf-8")
    cases = [
        (["check", "environ.yaml"], "environ.yaml:3:10: error[E120]"),
        (["check", "p.yaml", "--station", "/proc/self/environ"], "/proc/self/environ:1:1: error[E200]"),
        (["check", "p.yaml", "--station", "shadow"], "shadow:1:1: error[E200]"),
        (["check", "sh.yaml"], "shadow.yaml:1:1: error[E200]"),
        (["check", "bin.yaml"], "binary.yaml:1:"),
        (["check", "p.yaml", "--station", "list.yaml"], "list.yaml:1:1: error[E200]"),
        (["run", "environ.yaml", "--out", "runs"], "environ.yaml:3:10: error[E120]"),
        (["region", "--station", "/proc/self/environ", "--move", "inner=2arcsec", "--axis", "x", "--over", "inner"],
         "/proc/self/environ:1:1: error[E200]"),
    ]
    # each case its own `tiltlab` process, all started at once (they only read the lab folder)
    procs = [subprocess.Popen(TILTLAB + args, cwd=lab, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env) for args, _ in cases]
    try:
        outs = [p.communicate(timeout=60) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for (args, where), p, (stdout, stderr) in zip(cases, procs, outs):
        out = stdout + stderr
        assert p.returncode == 1 and where in out and "Traceback" not in out, (args, out)
        assert secret not in out, (args, out)


def test_a_pipe_named_as_a_station_is_refused_not_waited_for(lab):
    os.mkfifo(lab / "fifo.yaml")
    (lab / "f.yaml").write_text("tiltlab: 1\nprocedure: p\nstation: fifo.yaml\nsteps: [home]\n", encoding="utf-8")
    p = run_cli(["check", "f.yaml"], lab, timeout=30)
    assert p.returncode == 1 and "fifo.yaml:1:1: error[E004]: not a regular file" in p.stderr, p.stderr

