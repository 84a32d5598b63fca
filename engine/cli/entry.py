"""The `tiltlab` console script: engine/cli/main.py with the collector off and numpy's BLAS on one thread
while the command's modules load. It ends as Python does (click's SystemExit), so profilers, coverage,
atexit handlers and buffered writers all see the end, and the status is Python's (docs/decisions.md,
"The end of the process"). `python -m tiltlab.engine.cli.main` runs main.py directly, as it always did."""

from __future__ import annotations

import gc
import os


def main() -> None:
    # no collection while the modules load (numpy's, click's, then the command's: nothing they build
    # is garbage); main.py turns the collector back on once the command's modules are in, after moving
    # all of it out of the collector's sight (main._freeze_once). The figure pool's workers do the same
    # with matplotlib's (reports/render/figure_pool.py).
    gc.disable()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as main.py says why
    # start-up: once the collector is off (above)
    from tiltlab.engine.cli.main import main as cli_main

    try:
        cli_main()
    finally:
        # Python's own end still follows (atexit handlers, threads waited for, buffers flushed and
        # closed, profilers written); only its last collections are spared the objects still alive,
        # which would otherwise all be walked once more just before the process is gone. What is
        # freed as modules are cleared is freed as before (docs/decisions.md, "The end of the process").
        gc.freeze()


if __name__ == "__main__":
    main()
