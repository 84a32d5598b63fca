"""The `tiltlab` command. Subcommands live in engine/cli/, one module each, and are imported only when used, so
that `tiltlab check` starts fast (numpy, matplotlib and pymodbus load only where a command needs them).

Exit codes: 0 ok, 1 the file or run is bad (diagnostics printed), 2 usage error. No user error ever
ends in a Python traceback: DiagnosticError is printed in compiler style by `report_errors`.
"""

from __future__ import annotations

import functools
import gc
import importlib
import os
import stat
import sys

# Before anything imports numpy: its OpenBLAS starts a thread per core at import, and each spins on
# the CPU before it sleeps, again after every BLAS call. tiltlab's matrices are tiny (the
# calibration's least squares is positions × 12), so the threads buy nothing, and on the 2-core
# stations' PCs their spinning took a core from the scan and the figures (docs/decisions.md). A value
# the user's environment sets is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import click  # noqa: E402

from tiltlab.engine import __version__  # noqa: E402
from tiltlab.engine.base import gcpause  # noqa: E402
from tiltlab.engine.lang.diagnostics import DiagnosticError  # noqa: E402

# command name -> (module, attribute, one-line help)
COMMANDS = {
    "check": ("tiltlab.engine.cli.check", "command", "Validate a procedure without hardware (dry run)."),
    "run": ("tiltlab.engine.cli.run", "run_command", "Run a procedure on its station."),
    "resume": ("tiltlab.engine.cli.run", "resume_command", "Continue an interrupted run from its last completed step."),
    "test": ("tiltlab.engine.cli.run", "test_command", "Run a procedure's expect/assert clauses in simulation."),
    "report": ("tiltlab.engine.cli.report", "command", "Regenerate the reports of a run folder."),
    "export": ("tiltlab.engine.cli.export", "command", "Write a run folder's samples as CSV."),
    "runs": ("tiltlab.engine.cli.history", "runs_command", "List and filter the run history."),
    "history": ("tiltlab.engine.cli.history", "history_command", "A unit's figures across runs, with trend plots."),
    "region": ("tiltlab.engine.cli.region", "command", "Effective-angle range of a move on a station."),
    "plan": ("tiltlab.engine.cli.plan", "command", "Write a resolution procedure from the question, with its error rates."),
    "emulate": ("tiltlab.engine.cli.emulate", "command", "Serve an emulated turntable or IMU on loopback."),
    "schema": ("tiltlab.engine.cli.schema", "command", "Print the JSON Schema of procedure files."),
    "lsp": ("tiltlab.engine.cli.lsp", "command", "Language server for editors (stdio): diagnostics, hover, completion."),
}


_frozen = False


def _freeze_once() -> None:
    """What the first command's modules made lives as long as the process: out of the collector's
    sight, so that no collection walks it again, nor the one at exit (docs/decisions.md, "The
    collector"). Once: a process that runs many commands (the tests, through click's
    CliRunner) would otherwise freeze, for good, whatever garbage each one left."""
    global _frozen
    if not _frozen:
        _frozen = True
        gcpause.freeze_for_good()
        gc.enable()  # off while the modules loaded when the `tiltlab` script started (entry.py)


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        try:
            command = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:  # a command that is not built yet
            # Python deletes `e` when the except block ends: the command runs later, so it keeps
            # the message, not the exception variable
            why = f"{type(e).__name__}: {e}"

            @click.command(name=name, help=COMMANDS[name][2])
            def missing():
                raise click.ClickException(f"'{name}' is not available in this build ({why})")
            return missing
        _freeze_once()
        return command

    def format_commands(self, ctx, formatter):
        rows = [(name, help_) for name, (_, _, help_) in COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


def print_diagnostics(diagnostics, stream=None) -> None:
    """Compiler-style diagnostics with the source line and a caret."""
    stream = stream or sys.stderr
    cache: dict[str, list[str] | None] = {}
    for d in diagnostics:
        if not d.quote:  # a file that may not be what it was named as: never read, never echoed
            print(d.render(None), file=stream)
            continue
        if d.file not in cache:
            cache[d.file] = _source_lines(d.file)
        print(d.render(cache[d.file]), file=stream)


def _source_lines(file: str) -> list[str] | None:
    """The lines of a regular file to quote (not a FIFO or device, which could block or never end),
    named *.yaml or *.yml: any other file given by mistake (/etc/shadow, ~/.aws/credentials) is
    diagnosed, never echoed."""
    if not file.lower().endswith((".yaml", ".yml")):
        return None
    try:
        if not stat.S_ISREG(os.stat(file).st_mode):
            return None
        with open(file, encoding="utf-8", errors="replace") as f:
            return f.read().splitlines()
    except (OSError, ValueError):
        return None


def report_errors(func):
    """Decorator for command bodies: DiagnosticError -> printed diagnostics and exit code 1."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except DiagnosticError as e:
            print_diagnostics(e.diagnostics)
            sys.exit(1)

    return wrapper


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="tiltlab")
def main() -> None:
    """tiltlab: procedures for inertial-sensor test stations (IMU on a three-axis turntable)."""


if __name__ == "__main__":
    main()
