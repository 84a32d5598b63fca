"""`tiltlab lsp` publishes what `tiltlab check --format json` reports, for every file of the bad-file
corpus and every shipped procedure: the same code, severity, message, hint, file, line and column."""

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from lsp_client import ROOT, Client, uri

FILES = sorted([*ROOT.glob("tests/bad/*.yaml"), *ROOT.glob("procedures/*.yaml")])
SEVERITY = {1: "error", 2: "warning", 3: "note"}


def cli_diagnostics(path: Path) -> list[dict]:
    p = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", "check", str(path), "--format", "json"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    return json.loads(p.stdout)["diagnostics"]


def column(text_lines: list[str], line: int, character: int) -> int:
    """The 1-based character column of a UTF-16 offset (the protocol's default encoding)."""
    text = text_lines[line] if line < len(text_lines) else ""
    units = 0
    for i, ch in enumerate(text):
        if units >= character:
            return i + 1
        units += 2 if ord(ch) > 0xFFFF else 1
    return len(text) + 1


def as_check_json(doc_uri: str, diags: list[dict]) -> list[dict]:
    path = Path(doc_uri.removeprefix("file://"))
    lines = path.read_bytes().decode("utf-8-sig", errors="replace").splitlines()
    out = []
    for d in diags:
        start = d["range"]["start"]
        item = {"severity": SEVERITY[d["severity"]], "code": d["code"], "message": d["message"], "file": str(path),
                "line": start["line"] + 1, "column": column(lines, start["line"], start["character"])}
        related = d.get("relatedInformation") or []
        if related:
            item["hint"] = related[0]["message"]
        out.append(item)
    return out


@pytest.fixture(scope="module")
def published():
    """path -> the diagnostics the server published for it, its own and its station's, in order."""
    client = Client()
    client.initialize()
    got = {}
    try:
        for path in FILES:
            others: dict = {}
            doc = client.open(path)
            _, diags = client.diagnostics(doc, others=others)
            got[path] = [d for o, ds in others.items() for d in as_check_json(o, ds)] + as_check_json(doc, diags)
            client.notify("textDocument/didClose", {"textDocument": {"uri": doc}})
    finally:
        assert client.close() == 0
    return got


@pytest.fixture(scope="module")
def expected():
    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(FILES, pool.map(cli_diagnostics, FILES)))


def test_the_corpus_and_the_shipped_procedures_are_all_there(expected):
    assert len([f for f in FILES if f.parent.name == "bad"]) >= 60
    assert len([f for f in FILES if f.parent.name == "procedures"]) >= 7
    assert all(expected[f] for f in FILES if f.parent.name == "bad")  # a comparison of something


@pytest.mark.parametrize("path", FILES, ids=[str(f.relative_to(ROOT)) for f in FILES])
def test_server_diagnostics_equal_the_checks(path, published, expected):
    want = [{**d, "file": str(Path(d["file"]).resolve())} for d in expected[path]]
    got = published[path]
    key = lambda d: (d["file"] != str(path), d["line"], d["column"], d["code"], d["message"])  # noqa: E731
    assert sorted(got, key=key) == sorted(want, key=key)
    assert [d for d in got if d["file"] == str(path)] == [d for d in want if d["file"] == str(path)]  # same order
    assert uri(path)  # the document's own URI is the file's
