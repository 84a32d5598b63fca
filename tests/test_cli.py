"""The `tiltlab` command group: lazy subcommands and what a command that cannot load says."""

from __future__ import annotations

from click.testing import CliRunner

from tiltlab.engine import cli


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
    monkeypatch.setitem(cli.COMMANDS, "half", ("tiltlab.engine.cmd_check", "no_such_command", "Half built."))
    r = CliRunner().invoke(cli.main, ["half"])
    assert r.exit_code == 1 and "'half' is not available in this build (AttributeError" in r.output
