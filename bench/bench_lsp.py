"""`tiltlab lsp`: the time from a didChange to the publication of its diagnostics, per shipped
procedure (issue 34: within ~0.5 s, the debounce included), over stdio as an editor sees it.

    python bench/bench_lsp.py [--runs 7]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "app"))

from lsp_client import Client  # noqa: E402  (the tests' client: one way of speaking to the server)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    client = Client()
    client.initialize()
    print(f"{'procedure':<32} {'median':>8} {'max':>8}   (didChange -> publishDiagnostics, {args.runs} changes)")
    try:
        for path in sorted((ROOT / "procedures").glob("*.yaml")):
            text = path.read_text(encoding="utf-8")
            doc = client.open(path, text)
            client.diagnostics(doc)
            times = []
            for i in range(args.runs):
                t0 = time.monotonic()
                client.change(doc, text + "\n" * (i % 2), i + 2)  # a real change each time
                t, _ = client.diagnostics(doc)
                times.append(t - t0)
            print(f"{path.name:<32} {statistics.median(times):>7.3f}s {max(times):>7.3f}s")
    finally:
        client.close()


if __name__ == "__main__":
    main()
