"""The bad-file corpus: each file in tests/bad/ says in its first line which error it must produce and
where (`# expect: CODE LINE:COL`); `tiltlab check` must report exactly that first, exit 1, and never
show a traceback. tests/bad/make_corpus.py writes the corpus."""

import re
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest
from click.testing import CliRunner

from tiltlab.engine.cli.check import run_check
from tiltlab.engine.cli.main import main
from tiltlab.engine.lang.diagnostics import DiagnosticError

BAD = Path(__file__).parents[1] / "bad"
FILES = sorted(BAD.glob("*.yaml"))


def expected(path: Path):
    m = re.match(rb"# expect: (\w+) (\d+):(\d+)", path.read_bytes())
    assert m, f"{path.name} has no '# expect:' header"
    return m.group(1).decode(), int(m.group(2)), int(m.group(3))


@contextmanager
def deadline(seconds: float):
    """A check that hangs (a YAML alias cycle, a bomb) fails the test instead of hanging the suite."""
    def expired(signum, frame):
        raise TimeoutError(f"still checking after {seconds} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def first_error(path: Path):
    try:
        with deadline(20):
            result = run_check(str(path))
    except DiagnosticError as e:
        errors = e.diagnostics
    else:
        errors = result.errors
    assert errors, f"{path.name}: no error reported"
    return errors[0]


def test_the_corpus_is_large_and_covers_many_codes():
    assert len(FILES) >= 40
    assert len({expected(f)[0] for f in FILES}) >= 30


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_bad_file_gets_its_code_at_its_place(path):
    d = first_error(path)
    assert (d.code, d.line, d.column) == expected(path), d.message
    assert d.file == str(path)


@pytest.mark.parametrize("path", FILES[::4], ids=lambda p: p.stem)
def test_cli_exit_code_1_without_traceback(path):
    result = CliRunner().invoke(main, ["check", str(path)])
    assert result.exit_code == 1, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    code, line, col = expected(path)
    assert f"{path}:{line}:{col}: error[{code}]" in result.output


@pytest.mark.parametrize("name", ["binary-nul", "very-long-line", "empty-file"])
def test_real_process(name):
    path = BAD / f"{name}.yaml"
    p = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", "check", str(path), "--format", "json"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    import json

    out = json.loads(p.stdout)
    code, line, col = expected(path)
    assert not out["ok"] and (out["diagnostics"][0]["code"], out["diagnostics"][0]["line"]) == (code, line)


def test_usage_errors_exit_2():
    assert CliRunner().invoke(main, ["check"]).exit_code == 2
    assert CliRunner().invoke(main, ["check", "x.yaml", "--format", "xml"]).exit_code == 2
