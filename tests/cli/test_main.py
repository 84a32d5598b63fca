"""The `tiltlab` command group: lazy subcommands and what a command that cannot load says."""

from __future__ import annotations

from click.testing import CliRunner

from tiltlab.engine.cli import main as cli


def test_a_command_whose_module_does_not_load_says_so_and_exits_1(monkeypatch):
    """Issue 9 item 15: the fallback used the exception variable after its `except` block had
    ended (Python deletes it there), so the command died with a NameError instead of its message."""
    monkeypatch.setitem(cli.COMMANDS, "ghost", ("tiltlab.engine.cmd_ghost", "command", "Not built."))
    r = CliRunner().invoke(cli.main, ["ghost"])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert r.exit_code == 1
    assert "'ghost' is not available in this build" in r.output
    assert "ModuleNotFoundError: No module named 'tiltlab.engine.cmd_ghost'" in r.output


def test_a_command_whose_attribute_is_missing_says_so(monkeypatch):
    monkeypatch.setitem(cli.COMMANDS, "half", ("tiltlab.engine.cli.check", "no_such_command", "Half built."))
    r = CliRunner().invoke(cli.main, ["half"])
    assert r.exit_code == 1 and "'half' is not available in this build (AttributeError" in r.output


def test_a_file_that_is_no_yaml_file_is_diagnosed_without_echoing_a_line(tmp_path):
    """`tiltlab check` of a file given by mistake says why at file:line:col and prints none of its
    lines nor keys: a credentials file, the environment (NUL bytes), plain text; a file named *.yaml
    is read, and its line quoted."""
    secret = "s3cr3t-AKIA-0123"
    files = {"credentials": f"[default]\naws_secret = {secret}\n", "environ": f"A=1\0TOKEN={secret}\0",
             "notes.txt": f"{secret}: a line of text\n"}
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
        r = CliRunner().invoke(cli.main, ["check", str(tmp_path / name)])
        assert r.exit_code == 1 and f"{tmp_path / name}:1:1: error[E100]: not a procedure file" in r.output, r.output
        assert secret not in r.output, r.output
    (tmp_path / "environ.yaml").write_text(files["environ"], encoding="utf-8")  # NUL bytes, named as YAML
    r = CliRunner().invoke(cli.main, ["check", str(tmp_path / "environ.yaml")])
    assert r.exit_code == 1 and "error[E002]: file contains NUL bytes" in r.output and secret not in r.output
    (tmp_path / "wrong.yaml").write_text("- move inner by 1 deg\n", encoding="utf-8")  # a procedure written wrong
    r = CliRunner().invoke(cli.main, ["check", str(tmp_path / "wrong.yaml")])
    assert "1 | - move inner by 1 deg" in r.output


_BLAS = r"""
import os, sys
import tiltlab.engine.cli.main  # what the `tiltlab` script imports first, before any command imports numpy
import numpy  # noqa: F401
threads = len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else 1
print(os.environ.get("OPENBLAS_NUM_THREADS"), threads)
"""


def test_the_cli_runs_numpys_blas_on_one_thread_unless_the_user_says_otherwise():
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", _BLAS], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0 and out.stdout.split() == ["1", "1"], out.stderr  # numpy started no thread
    out = subprocess.run([sys.executable, "-c", _BLAS], capture_output=True, text=True,
                         env=dict(env, OPENBLAS_NUM_THREADS="3"), timeout=60)
    assert out.stdout.split()[0] == "3"  # the user's own setting is kept
