"""The `tiltlab` console script. For `tiltlab run` it forks the figure worker before the command line
is parsed: the worker's matplotlib import is the longest chain of a virtual-time run (the check, the
scan and the analysis finish on the other core about when it does), so click's and cli.py's ~20 ms of
import are better spent beside it than in front of it. When the command has ended it leaves without
tearing the interpreter down (docs/decisions.md, "Figures"). Everything else is engine/cli.py's, which
`python -m tiltlab.engine.cli` runs directly, as it always did."""

from __future__ import annotations

import os
import sys


def main() -> None:
    import gc

    # no collection while the modules load (numpy's, click's, then the command's: nothing they build
    # is garbage); cli.py turns the collector back on once the command's modules are in, after moving
    # all of it out of the collector's sight (cli._freeze_once). The figure worker is forked with it off
    # and does the same with matplotlib's (reports/figure_worker.py).
    gc.disable()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as cli.py says why
    if sys.argv[1:2] == ["run"]:
        try:
            from tiltlab.reports import figure_worker

            figure_worker.prestart()
        except ImportError:
            pass  # a broken numpy: the command's own import says so, in cli.py's words
    from .cli import main as cli_main

    try:
        cli_main()  # click ends it with SystemExit, also when the command succeeded
    except SystemExit as e:
        if e.code is None or isinstance(e.code, int):
            leave(e.code or 0)
        raise  # a message as the exit code: Python prints it and exits 1, as it always would


def leave(status: int):
    """End the process with `status` as Python would, without its finalization. That is ~20 ms of a
    `tiltlab run` (every module's objects freed one by one, the heap returned page by page) on the
    critical path, after the last file was written. Everything Python does before that still happens
    here: the atexit handlers (the figure worker's reaping among them), standard output and error
    flushed, exit status 120 when that flush fails. Where a thread other than this one still runs,
    Python's own exit waits for it, so then this leaves it to Python. The run folder never depends on
    the interpreter's teardown: it is written to survive a SIGKILL (docs/run-folder.md, "What a crash
    leaves")."""
    threading = sys.modules.get("threading")
    if threading is not None and threading.active_count() > 1:
        sys.exit(status)
    import atexit

    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except Exception:  # noqa: BLE001 — a reader that left: Python's own exit says 120 then
            status = status or 120
    os._exit(status & 0xFF)  # as exit(3) takes it: sys.exit(256) is 0 there too


if __name__ == "__main__":
    main()
