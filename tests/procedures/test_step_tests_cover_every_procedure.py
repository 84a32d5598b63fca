"""Every shipped procedure has its step tests beside the others, one test per top-level step at least,
written with the public API only (tiltlab.testing), as docs/testing.md tells a user to write them."""

import ast
from pathlib import Path

import pytest

from tiltlab.testing import load

REPO = Path(__file__).resolve().parents[2]
PROCEDURES = sorted((REPO / "procedures").glob("*.yaml"))


@pytest.mark.parametrize("path", PROCEDURES, ids=lambda p: p.stem)
def test_the_procedure_has_step_tests_on_the_public_api(path):
    tests = REPO / "tests" / "procedures" / f"test_{path.stem.replace('-', '_')}.py"
    assert tests.is_file(), f"{path.name} has no step tests ({tests.relative_to(REPO)})"
    tree = ast.parse(tests.read_text(encoding="utf-8"))
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
              {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    private = sorted(m for m in modules if m and m.startswith("tiltlab") and m != "tiltlab.testing")
    assert not private, f"{tests.name} imports beyond the public API: {private}"
    steps = len(load(path).steps)
    for i in range(1, steps + 1):
        assert any(isinstance(n, ast.FunctionDef) and n.name.startswith(f"test_step_{i}_") for n in tree.body), \
            f"{tests.name} has no test_step_{i}_… for step {i} of {steps}"
