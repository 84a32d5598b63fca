"""The long mode of the checker/runtime equivalence property (tests/core/test_equivalence.py).

CI runs the property with a bounded number of hypothesis examples; this runs it with many more
(default 500, or the first argument) and prints how many procedures were checked and run and how
long it took. Every example compares the checker's per-step poses (1e-9 deg), per-measurement
increments (1e-12 g) and duration estimate (1 %) with the simulated run's journal.

    python bench/bench_equivalence.py [EXAMPLES]
"""

from __future__ import annotations

import os
import argparse
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("examples", nargs="?", type=int, default=500, help="hypothesis examples (default 500)")
    examples = ap.parse_args().examples
    env = dict(os.environ, TILTLAB_EQUIVALENCE_EXAMPLES=str(examples))
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                        str(REPO / "tests" / "core" / "test_equivalence.py"), "-k", "journals"], cwd=REPO, env=env)
    wall = time.perf_counter() - t0
    verdict = "all equal" if r.returncode == 0 else "A DIFFERENCE (see the falsifying example above)"
    print(f"equivalence: {examples} generated procedures on random stations, checked and run: {verdict}; "
          f"{wall:.1f} s wall ({wall / examples * 1e3:.0f} ms per example)")
    return r.returncode


if __name__ == "__main__":
    sys.exit(main())
