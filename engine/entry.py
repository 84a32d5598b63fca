"""The `tiltlab` console script: engine/cli.py with the collector off and numpy's BLAS on one thread
while the command's modules load (`tiltlab run`'s figure worker is forked by cli.py, as it looks `run`
up). When the command has ended it leaves without tearing the interpreter down (docs/decisions.md,
"Figures"). `python -m tiltlab.engine.cli` runs cli.py directly, as it always did."""

from __future__ import annotations

import os
import sys


def main() -> None:
    import gc

    # no collection while the modules load (numpy's, click's, then the command's: nothing they build
    # is garbage); cli.py turns the collector back on once the command's modules are in, after moving
    # all of it out of the collector's sight (cli._freeze_once). The figure worker does the same with
    # matplotlib's (reports/figure_worker.py).
    gc.disable()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as cli.py says why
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
