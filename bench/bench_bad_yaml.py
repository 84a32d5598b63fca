"""How fast the loader refuses hostile YAML (issue 9 item 16: "well under a second"): a recursive
alias, a 9-level "billion laughs" (10^9 values if expanded), YAML nested 150 and 5000 levels deep,
and, for scale, the shipped 8-step procedure that loads normally. Prints the median of several loads.

    python bench/bench_bad_yaml.py [--runs 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.source_yaml import load_text

ROOT = Path(__file__).resolve().parent.parent
LAUGHS = ('a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
          + "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 10)))
CASES = {
    "recursive alias (x: &a [*a])": "x: &a [*a]\n",
    "billion laughs, 9 levels": LAUGHS,
    "nested 150 levels": "a: " + "[" * 150 + "]" * 150 + "\n",
    "nested 5000 levels": "a: " + "[" * 5000 + "]" * 5000 + "\n",
    "the 8-step procedure (accepted)": (ROOT / "procedures/paper-triaxial-8step.yaml").read_text(encoding="utf-8"),
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    for name, text in CASES.items():
        times, outcome = [], "loaded"
        for _ in range(args.runs):
            t0 = time.perf_counter()
            try:
                load_text(text, "bench.yaml")
            except DiagnosticError as e:
                d = e.diagnostics[0]
                outcome = f"{d.code} at {d.line}:{d.column}"
            times.append(time.perf_counter() - t0)
        print(f"{name:<34} {len(text):>7} bytes  {statistics.median(times) * 1e3:8.2f} ms  {outcome}")


if __name__ == "__main__":
    main()
