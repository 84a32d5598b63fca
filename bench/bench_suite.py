"""Wall time of the whole test suite, printed next to the figure README.md gives for it.

    python bench/bench_suite.py            # runs `python -m pytest -q` once

Exit status 1 when the measurement is outside the README's range by more than half a minute, so the
README's "about N minutes" is re-measured, not remembered (a timed unit test would be flaky on a
shared machine; this is a bench, run on purpose).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIGURE = re.compile(r"run the tests \(about (\d+(?:\.\d+)?)(?:[–-](\d+(?:\.\d+)?))? minutes on 2 cores")


def readme_minutes(text: str) -> tuple[float, float]:
    """(low, high) minutes of the README's "run the tests (about N minutes on 2 cores" (or N–M)."""
    m = FIGURE.search(" ".join(text.split()))
    if not m:
        raise ValueError("README.md gives no test time in the form 'run the tests (about N minutes on 2 cores'")
    lo = float(m.group(1))
    return lo, float(m.group(2) or lo)


def main() -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # --help, nothing else
    lo, hi = readme_minutes((REPO / "README.md").read_text(encoding="utf-8"))
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"], cwd=REPO)
    minutes = (time.perf_counter() - t0) / 60
    print(f"test suite: {minutes:.2f} min wall (README says {lo:g}" + (f"–{hi:g}" if hi != lo else "")
          + f" min); pytest exit {r.returncode}")
    return 0 if lo - 0.5 <= minutes <= hi + 0.5 and r.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
