"""The layers of docs/architecture.md, kept by import-linter's contracts in pyproject.toml: an import
only goes down the layers, the reports render what their analysis found, the two back ends share the
one interpreter, and the language, the model and the core need no I/O or UI library."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_every_import_linter_contract_is_kept():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.fail("lint-imports is not installed: pip install '.[test]' brings import-linter")
    r = subprocess.run([exe, "--no-cache"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "broken" not in r.stdout.split("Contracts:")[-1].split("\n")[0].replace("0 broken", "")
