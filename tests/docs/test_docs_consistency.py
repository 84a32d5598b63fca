"""The docs say what the code does: every diagnostic code a doc names exists and the lines a doc quotes
are the ones the tool prints; "as shipped" examples are the shipped files; the units docs/dsl.md lists
are exactly those accepted; the figures the docs and comments give (station time, the mounting
tolerance, what .ci/run says of a missing browser, the README's test time) are the code's."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DOCS = sorted((REPO / "docs").glob("*.md")) + [REPO / "README.md"]
SOURCE_DIRS = ("engine", "drivers", "reports")
DIAG = re.compile(r"^(?P<file>\S+):(?P<line>\d+):(?P<col>\d+): (?P<sev>warning|error)\[(?P<code>[EW]\d{3})\]: (?P<msg>.*)$")


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _codes_in_source() -> set[str]:
    codes = set()
    for d in SOURCE_DIRS:
        for path in (REPO / d).rglob("*.py"):
            codes |= set(re.findall(r'"([EW]\d{3})"', _text(path)))
    return codes


def test_every_code_a_doc_names_is_one_the_tool_emits():
    """docs/paper-notes.md called the degenerate warning W402 and the eq. (17) one W410 (the tool says
    W451 and W458; E402 and E410 are other findings)."""
    emitted = _codes_in_source()
    for path in DOCS:
        named = set(re.findall(r"\b([EW]\d{3})\b", _text(path)))
        unknown = named - emitted
        assert not unknown, f"{path.name} names codes the tool never emits: {sorted(unknown)}"


def _quoted_runs(text: str):
    """(command, [diagnostic lines]) for each `tiltlab check` a doc shows with its output: a ```sh block
    followed by a plain ``` block, or a plain block whose first line is `$ tiltlab check …`. A quoted
    line may be wrapped over several lines and abridged with "..." or "…"."""
    blocks = list(re.finditer(r"```(\w*)\n(.*?)```", text, re.S))
    for i, b in enumerate(blocks):
        lang, body = b.group(1), b.group(2)
        cmd, out = None, None
        if lang == "sh" and i + 1 < len(blocks) and blocks[i + 1].group(1) == "" \
                and text[b.end():blocks[i + 1].start()].strip() == "":
            lines = [ln for ln in body.splitlines() if ln.strip()]
            if len(lines) == 1:
                cmd, out = lines[0], blocks[i + 1].group(2)
        elif lang == "" and body.startswith("$ tiltlab check"):
            first, _, out = body.partition("\n")
            cmd = first[2:]
        if not cmd or not cmd.startswith("tiltlab check"):
            continue
        diags, cur = [], None
        for ln in out.splitlines():
            if DIAG.match(ln):
                cur = ln
                diags.append(cur)
            elif cur is not None and ln and not ln.startswith(" "):
                diags[-1] += " " + ln  # a line wrapped for the page
                cur = diags[-1]
            else:
                cur = None
        if diags:
            yield cmd, diags


def _pieces(message: str) -> list[str]:
    return [p.strip() for p in re.split(r"\.\.\.|…", message) if p.strip()]


def _same_up_to_wrapping(piece: str, actual: str) -> bool:
    squash = lambda s: " ".join(s.split())  # noqa: E731
    return squash(piece) in squash(actual)


def test_diagnostics_quoted_in_the_docs_are_what_tiltlab_check_prints():
    found = 0
    for path in DOCS:
        shown = _file_examples(_text(path))  # run by the next test, where the file is written
        for cmd, quoted in _quoted_runs(_text(path)):
            args = shlex.split(cmd)[1:]
            if args[1] in shown:
                continue
            r = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", *args], cwd=REPO, capture_output=True,
                               text=True, timeout=120)
            printed = [ln for ln in (r.stdout + r.stderr).splitlines() if DIAG.match(ln)]
            for q in quoted:
                mq = DIAG.match(q)
                same_place = [a for a in printed if DIAG.match(a).group("file", "line", "col", "sev", "code")
                              == mq.group("file", "line", "col", "sev", "code")]
                assert same_place, f"{path.name}: `{cmd}` prints no {mq.group('code')} at line {mq.group('line')}: {printed}"
                pieces = _pieces(mq.group("msg"))
                assert any(all(_same_up_to_wrapping(p, DIAG.match(a).group("msg")) for p in pieces) for a in same_place), \
                    f"{path.name}: quoted {q!r}, printed {same_place}"
                found += 1
    assert found >= 5  # checking.md and paper-notes.md quote W451 and W458 lines


def _yaml_lines(text: str) -> list[str]:
    """A YAML file's content lines without comments (`#` outside quotes) and blank lines."""
    out = []
    for ln in text.splitlines():
        quoted = False
        for i, ch in enumerate(ln):
            if ch in "\"'":
                quoted = not quoted
            elif ch == "#" and not quoted and (i == 0 or ln[i - 1] in " \t"):
                ln = ln[:i]
                break
        if ln.strip():
            out.append(ln.rstrip())
    return out


@pytest.mark.parametrize("doc", ["README.md", "docs/dsl.md"])
def test_examples_said_to_be_as_shipped_are_the_shipped_files(doc):
    """docs/dsl.md's example "as shipped" had one interlock where the file has two."""
    text = _text(REPO / doc)
    m = re.search(r"as shipped[^`]*`(procedures/[\w./-]+\.yaml)`[^\n]*\n(?:[^\n]*\n)*?```yaml\n(.*?)```", text, re.S)
    assert m, f"{doc}: no 'as shipped' example"
    shipped = _yaml_lines(_text(REPO / m.group(1)))
    assert _yaml_lines(m.group(2)) == shipped


def test_station_time_stated_in_a_procedures_comments_is_the_checks_estimate():
    """The staircase's comments said 2.8 h where `tiltlab check` estimated 3:26:28."""
    from tiltlab.engine.core.check.checker import check, resolve_station
    from tiltlab.engine.lang.parser import load_procedure

    for path in sorted((REPO / "procedures").glob("*.yaml")):
        comments = " ".join(ln.lstrip("# ").strip() for ln in _text(path).splitlines() if ln.lstrip().startswith("#"))
        hour_claims = re.findall(r"(\d+(?:\.\d+)?) h of station time", comments)
        minute_claims = re.findall(r"[Ss]tation time: about (\d+) min\b", comments)
        if not (hour_claims or minute_claims):
            continue
        proc = load_procedure(str(path))
        seconds = check(proc, resolve_station(proc, None)).duration_s
        for c in hour_claims:
            assert float(c) == pytest.approx(seconds / 3600, abs=0.05), f"{path.name}: {c} h, the check: {seconds:.0f} s"
        for c in minute_claims:  # "about": within a tenth
            assert float(c) == pytest.approx(seconds / 60, rel=0.1), f"{path.name}: about {c} min, the check: {seconds:.0f} s"


def test_readme_station_time_of_the_quick_start_is_the_checks_estimate():
    from tiltlab.engine.core.check.checker import check, resolve_station
    from tiltlab.engine.lang.parser import load_procedure

    text = " ".join(_text(REPO / "README.md").split())
    claims = re.findall(r"`(procedures/[\w.-]+\.yaml)`: about (\d+) minutes of station time", text)
    assert claims
    for path, minutes in claims:
        proc = load_procedure(str(REPO / path))
        assert float(minutes) == pytest.approx(check(proc, resolve_station(proc, None)).duration_s / 60, abs=0.5), path


def test_the_units_docs_list_are_exactly_the_ones_accepted():
    """`sec`, `second` and `seconds` were accepted, `secs`, `minutes`, `hours` and `msec` refused, and
    docs/dsl.md listed only s, ms, us, min and h."""
    from tiltlab.engine.lang import units as u

    section = _text(REPO / "docs/dsl.md").split("## Units", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ") and not ln.startswith(("| dimension |", "| compounds"))]
    listed = {w for ln in rows for w in re.findall(r"`([^`]+)`", ln)}
    listed.discard("m/s^2")  # a compound, shown with acceleration
    compounds = next(ln for ln in section.splitlines() if ln.startswith("| compounds"))
    spelled = {k for k, v in u.ALIASES.items() if v in ("sqrt(Hz)", "^2", "^3")}
    assert all(f"`{k}`" in compounds for k in spelled)
    assert listed == set(u.UNITS) | (set(u.ALIASES) - spelled)
    for word in listed:
        u.parse_unit(word)  # every listed spelling is accepted …
    for word in ("secz", "minuts", "hourz", "msex"):
        with pytest.raises(u.UnitError):  # … and a misspelling is not
            u.parse_unit(word)


@pytest.mark.parametrize("decimals, ok", [(7, True), (6, True), (5, False)])
def test_the_mounting_tolerance_is_the_one_docs_stations_states(tmp_path, decimals, ok):
    """A 45° mounting written to 5 decimals fails with E209; the docs now say so, and why."""
    from tiltlab.engine.lang.diagnostics import DiagnosticError
    from tiltlab.engine.model import station as st

    doc = " ".join(_text(REPO / "docs/stations.md").split())
    assert "every element of M·Mᵀ − I is within ±1e-6 and det M within 1e-6 of +1" in doc
    assert st.MOUNTING_TOL == 1e-6
    c = f"{0.5 ** 0.5:.{decimals}f}"
    text = _text(REPO / "procedures/stations/paper.yaml").replace(
        "mounting: {x: +x, y: +y, z: +z}", f"mounting: [[{c}, -{c}, 0], [{c}, {c}, 0], [0, 0, 1]]")
    assert "mounting: [[" in text
    if ok:
        st.parse_station(text, "m.yaml")
    else:
        with pytest.raises(DiagnosticError) as e:
            st.parse_station(text, "m.yaml")
        d = e.value.diagnostics[0]
        assert d.code == "E209" and "7 decimals" in d.hint


def test_ci_says_what_a_missing_chromium_does_to_the_browser_tests(monkeypatch):
    """.ci/run said the browser test "will fail" without chromium, where it is skipped (unless CI=true)."""
    import chromium

    ci = _text(REPO / ".ci/run")
    assert "the browser tests will be skipped (they fail instead where CI=true)" in ci
    monkeypatch.setattr(chromium, "find", lambda: None)
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception):
        chromium.require()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception):
        chromium.require()


def test_the_readme_test_time_is_the_one_the_suite_bench_compares_with():
    """The README's figure is what bench/bench_suite.py (which times the whole suite, never a unit
    test) reads and prints next to its measurement, and within the project's 6-minute budget."""
    sys.path.insert(0, str(REPO / "bench"))
    try:
        import bench_suite
    finally:
        sys.path.pop(0)
    lo, hi = bench_suite.readme_minutes(_text(REPO / "README.md"))
    assert 0 < lo <= hi <= 6


def test_the_sample_file_is_laid_out_as_docs_run_folder_says():
    """An independent reader works from docs/run-folder.md alone: its header text, byte offsets,
    types and CSV example are the code's."""
    from tiltlab.engine.record import sample_file as samplefile

    text = _text(REPO / "docs" / "run-folder.md")
    flat = " ".join(text.split())  # the prose is wrapped
    first, second = samplefile.HEADER.decode("ascii").split("\n")[:2]
    assert f"Its first line is `{first}`" in flat and f"`{second.rstrip()}`" in flat
    rows = re.findall(r"^\| (\d+)–(\d+) \| `(\w+)` \| (\w+)", text, re.M)
    # v1's table, then v2's gyro fields after them (the layout of a station with a gyro triad)
    assert [r[2] for r in rows] == list(samplefile.GYRO_DTYPE.names)
    magic, descr = samplefile.V2.header.decode("ascii").split("\n")[:2]
    assert f"header `{magic}`, then `{descr.rstrip()}`" in flat
    for lo, hi, name, kind in rows:
        dt, off = samplefile.GYRO_DTYPE.fields[name]
        assert (int(lo), int(hi) + 1 - int(lo)) == (off, dt.itemsize) and dt.byteorder in "<="
        assert kind == {"i": "int64", "f": "float64"}[dt.kind]
    assert samplefile.HEADER_BYTES == 128 and "offset=128" in text and "Bytes 0–127: the header" in flat
    assert samplefile.CSV_ROW % (0, 0.0, 1.2e-6, -3.4e-6, -1.0000021, 25.0) in text


def test_ci_runs_the_clock_tests_near_zero_as_the_readme_says():
    """The README says .ci/run runs the tests marked `clock` again in a time namespace: the marker is
    registered, tests carry it, and the step is in .ci/run."""
    ci = _text(REPO / ".ci/run")
    assert "unshare --time" in ci and "pytest -q -m clock" in ci
    assert re.search(r'^markers = \[\n\s+"clock: ', _text(REPO / "pyproject.toml"), re.M)  # no tomllib on 3.10
    marked = [p.name for p in (REPO / "tests").rglob("test_*.py") if "@pytest.mark.clock" in _text(p)]
    assert "test_quiet_scans.py" in marked and "`.ci/run` runs the marked tests" in " ".join(_text(REPO / "README.md").split())


def test_ci_runs_the_slow_tests_the_suite_leaves_out():
    """Tests marked `slow` are skipped by the README's test command (tests/conftest.py); .ci/run runs
    them after the suite, and the README says both."""
    ci = _text(REPO / ".ci/run")
    assert "pytest -q -m slow" in ci
    marked = [p.name for p in (REPO / "tests").rglob("test_*.py") if "@pytest.mark.slow" in _text(p)]
    assert marked and "`.ci/run` does after the suite" in " ".join(_text(REPO / "README.md").split())


def test_the_index_write_limits_docs_history_states_are_the_indexers():
    """docs/history.md gives the run's wait for its rows and each write's timeouts as figures."""
    from tiltlab.engine.record import history

    flat = " ".join(_text(REPO / "docs" / "history.md").split())
    assert f"waits for its rows {history.RUN_WAIT_S:g} s at most" in flat
    assert f"delays a run by at most {history.RUN_WAIT_S:g} s" in flat
    assert f"not updated within {history.RUN_WAIT_S:g} s" in flat
    assert f"{history.WRITE_CONNECT_TIMEOUT_S:g} s to connect to PostgreSQL" in flat
    assert f"{history.WRITE_STATEMENT_TIMEOUT_S:g} s for each of its statements" in flat
    assert f"{history.WRITE_BUSY_TIMEOUT_S:g} s for a SQLite file another writer has locked" in flat


# ------------------------------------------------------------------ the layout the docs describe

PRODUCT_DIRS = ("engine", "drivers", "reports", "testing")
MAX_MODULES_PER_FOLDER = 16
# Paths a doc tells the reader to make (an example file, a virtual environment), not the repository's.
MADE_BY_THE_READER = ("procedures/mine.yaml", "bench/.venv-bluesky", "test_my_procedure.py")


def _packages() -> list[tuple[str, str]]:
    """(folder, import name) of every folder with an __init__.py under the four product folders."""
    found = []
    for top in PRODUCT_DIRS:
        for init in sorted((REPO / top).rglob("__init__.py")):
            folder = init.parent.relative_to(REPO)
            found.append((folder.as_posix(), "tiltlab." + ".".join(folder.parts)))
    return found


def _modules(folder: str) -> list[str]:
    return sorted(p.name for p in (REPO / folder).glob("*.py") if p.name != "__init__.py")


def _section(text: str, heading: str) -> str:
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def test_every_package_folder_is_listed_in_pyproject():
    """setuptools installs only the packages pyproject.toml lists: a subpackage left out is missing from
    an installed tiltlab (pip install -e hides it, the wheel does not)."""
    toml = _text(REPO / "pyproject.toml")
    table = toml.split("\n[tool.setuptools]\n", 1)[1].split("\n[", 1)[0]
    listed = set(re.findall(r'"([\w.]+)"', re.search(r"^packages = \[(.*?)\]", table, re.M | re.S).group(1)))
    assert listed == {name for _, name in _packages()}


def test_no_source_folder_holds_more_than_16_modules():
    """A folder a newcomer can take in at a glance; past that it wants cutting into subpackages."""
    folders = {p.parent for top in PRODUCT_DIRS for p in (REPO / top).rglob("*.py")}
    crowded = {f.relative_to(REPO).as_posix(): len(_modules(f.relative_to(REPO).as_posix())) for f in folders}
    assert {f: n for f, n in crowded.items() if n > MAX_MODULES_PER_FOLDER} == {}


def test_the_readme_names_every_subpackage_and_each_of_its_modules():
    """README's "What is where" has a row per package (its folder and import name) that names every
    module the folder holds: it listed the old flat modules after the move to subpackages."""
    section = _section(_text(REPO / "README.md"), "What is where")
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\| `([\w/]+)/` \|.*$", section, re.M)}
    for folder, name in _packages():
        assert folder in rows, f"README's What is where has no row for `{folder}/`"
        assert f"`{name}`" in rows[folder], f"README: the row of `{folder}/` does not give `{name}`"
        missing = [m for m in _modules(folder) if f"`{m}`" not in rows[folder]]
        assert not missing, f"README: the row of `{folder}/` does not name {missing}"


def test_the_architecture_doc_names_every_subpackage():
    text = _text(REPO / "docs" / "architecture.md")
    missing = [name for folder, name in _packages() if name not in text and f"{folder}/" not in text]
    assert not missing, f"docs/architecture.md does not name {missing}"
    assert "lint-imports" in text and "docs/architecture.md" in _text(REPO / "README.md")


def _named_paths(text: str):
    """(line, path) of every repository path a doc gives (engine/…, tests/…, bench/…)."""
    for m in re.finditer(r"(?<![\w./-])((?:engine|drivers|reports|testing|tests|bench|procedures|docs)/[\w./*-]*[\w/])",
                         text):
        yield text.count("\n", 0, m.start()) + 1, m.group(1)


def test_every_path_a_doc_names_exists():
    """After the move to subpackages the docs named tests/test_quiet_scans.py, engine/runtime.py …"""
    stale = []
    for path in DOCS:
        for line, named in _named_paths(_text(path)):
            if named.startswith(MADE_BY_THE_READER):
                continue
            if not (any(REPO.glob(named)) if "*" in named else (REPO / named).exists()):
                stale.append(f"{path.name}:{line}: {named}")
    assert not stale, "\n".join(stale)


def test_every_module_a_doc_names_by_its_file_name_exists():
    """A bare `runtime.py` or `cli.py` in a doc is a module that was renamed; `file.py::test` names a
    test that must be in a file of that name."""
    files = {}
    for top in PRODUCT_DIRS + ("tests", "bench"):
        for p in (REPO / top).rglob("*"):
            if p.suffix in (".py", ".lark"):
                files.setdefault(p.name, []).append(p)
    stale = []
    for path in DOCS:
        text = _text(path)
        for m in re.finditer(r"(?<![\w./-])(\w+\.(?:py|lark))(?:::(\w+))?\b", text):
            name, test = m.groups()
            where = f"{path.name}:{text.count(chr(10), 0, m.start()) + 1}"
            if name in MADE_BY_THE_READER:
                continue
            if name not in files:
                stale.append(f"{where}: {name}")
            elif test and not any(re.search(rf"^(?:def |class )?{test}\b", _text(p), re.M) for p in files[name]):
                stale.append(f"{where}: {name}::{test}")
    assert not stale, "\n".join(stale)


def test_no_module_is_named_after_an_issue():
    """A name says what the module does or measures (bench/bench_issue13.py timed the commands)."""
    named = [p.relative_to(REPO).as_posix() for top in PRODUCT_DIRS + ("tests", "bench")
             for p in (REPO / top).rglob("*.py") if re.search(r"issue_?\d", p.name)]
    assert named == []


@pytest.mark.parametrize("bench", sorted(p.name for p in (REPO / "bench").glob("bench_*.py")))
def test_every_bench_answers_help_without_measuring(bench):
    """The README's Benchmarks section runs each script; `--help` says what it takes and measures
    nothing (bench_calibration.py died on it, bench_suite.py ran the whole suite)."""
    r = subprocess.run([sys.executable, str(REPO / "bench" / bench), "--help"], cwd=REPO, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.startswith("usage:"), (r.stdout + r.stderr)[-2000:]
    assert f"python bench/{bench}" in _section(_text(REPO / "README.md"), "Benchmarks"), f"README's Benchmarks does not list {bench}"


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_link_to_a_heading_lands_on_one():
    """docs/decisions.md's entries link what superseded them and docs/performance.md's measurements;
    a renamed heading must not leave a link pointing nowhere."""
    broken = []
    for path in DOCS:
        text = _text(path)
        for m in re.finditer(r"\]\(([\w./-]*\.md)?#([^)\s]+)\)", text):
            target = path.parent / m.group(1) if m.group(1) else path
            heads = {_anchor(h) for h in re.findall(r"^#{1,6} (.+)$", _text(target), re.M)}
            if m.group(2) not in heads:
                broken.append(f"{path.name}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(0)}")
    assert not broken, "\n".join(broken)


# ---------------------------------------------------------------- issue 27 item 18: the classes of mismatch


def _help(*command: str) -> str:
    r = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", *command, "--help"], capture_output=True,
                       text=True, timeout=60, cwd=REPO)
    assert r.returncode == 0, r.stderr
    return r.stdout


def _options(help_text: str) -> set[str]:
    return set(re.findall(r"^\s+(--[a-z][a-z-]*)", help_text, re.M)) - {"--help"}


def test_the_readme_table_of_shipped_procedures_names_every_shipped_procedure():
    table = [line for line in _text(REPO / "README.md").splitlines() if line.startswith("| `") and ".yaml`" in line]
    named = {name for line in table for name in re.findall(r"`([\w.-]+\.yaml)`", line.split("|")[1])}
    shipped = {p.name for p in (REPO / "procedures").glob("*.yaml")}
    assert shipped <= named, f"README's table of procedures lacks {sorted(shipped - named)}"


def test_results_md_names_every_key_of_the_resolution_records():
    """result.json's `resolution.<axis>` records and the criterion: k_widening and k_used were missing."""
    from tiltlab.reports.analysis import result as res

    source = Path(res.__file__).read_text(encoding="utf-8")
    keys = set(re.findall(r'^\s+"([a-z_]+)": ', source, re.M))
    doc = _text(REPO / "docs" / "results.md")
    missing = sorted(k for k in keys if not re.search(rf"`{k}(`|\[\]|\.|\.<)", doc))
    assert not missing, f"docs/results.md does not name {missing}"


@pytest.mark.parametrize("command, doc", [(("region",), "docs/paper-notes.md"), (("run",), "docs/runtime.md"),
                                          (("test",), "docs/runtime.md"), (("resume",), "docs/runtime.md"),
                                          (("check",), "docs/checking.md"), (("runs",), "docs/history.md"),
                                          (("history",), "docs/history.md"), (("plan",), "docs/planning.md")])
def test_every_option_of_a_command_is_documented(command, doc):
    """region's --bound, --map-frames, --grid and --format, and run's --unit and --serve, were in
    `--help` and in no doc."""
    text = _text(REPO / doc)
    missing = sorted(o for o in _options(_help(*command)) if not re.search(re.escape(o) + r"(?![a-z-])", text))
    assert not missing, f"{doc} does not name {missing} of `tiltlab {' '.join(command)}`"


def test_the_version_option_is_documented():
    assert "tiltlab --version" in _text(REPO / "README.md")


# ------------------------------------------------- quoted carets, check tables, region and emulator output


CARET_SOURCE = re.compile(r"^\s*(\d+) \| (.*)$")
CARET_MARK = re.compile(r"^(\s*)\| ( *)\^")


def test_a_quoted_caret_stands_under_the_column_its_diagnostic_names():
    """docs/dsl.md quoted `mine.yaml:9:12` above a caret under column 10 (the tool says 9:10)."""
    wrong, found = [], 0
    for path in DOCS:
        for block in re.findall(r"```\w*\n(.*?)```", _text(path), re.S):
            head = None
            for ln in block.splitlines():
                m = DIAG.match(ln)
                if m:
                    head = m
                    continue
                mark = CARET_MARK.match(ln)
                if head and mark:
                    found += 1
                    if len(mark.group(2)) + 1 != int(head.group("col")):
                        wrong.append(f"{path.name}: {head.group(0)[:60]} has its caret at column {len(mark.group(2)) + 1}")
                    head = None
    assert found >= 2 and not wrong, "\n".join(wrong)


def _run_tiltlab(args, cwd=REPO):
    r = subprocess.run([sys.executable, "-m", "tiltlab.engine.cli.entry", *args], cwd=cwd, capture_output=True,
                       text=True, timeout=120)
    return r


def test_the_check_table_quoted_in_docs_checking_is_what_it_prints():
    """docs/checking.md quoted `dead time 5.1 s` where the check prints 5.01 s; its JSON example gave
    `"dead_s": 5.1`."""
    text = _text(REPO / "docs" / "checking.md")
    block = re.search(r"```\n\$ (tiltlab check [^\n]+)\n(.*?)```", text, re.S)
    printed = _run_tiltlab(shlex.split(block.group(1))[1:]).stdout
    squash = lambda s: " ".join(s.split())  # noqa: E731
    lines = [squash(ln) for ln in printed.splitlines()]
    quoted = []
    for ln in block.group(2).splitlines():
        if ln.strip() in ("...", "…") or DIAG.match(ln):
            break
        quoted.append(squash(ln))
    assert len(quoted) >= 5
    assert [q for q in quoted if q not in lines] == []
    example = text.split("JSON (`--format json`): one object", 1)[1].split("```", 2)[1]
    actual = json.loads(_run_tiltlab([*shlex.split(block.group(1))[1:], "--format", "json"]).stdout)
    m0 = actual["measurements"][0]
    numbers = re.findall(r'"(\w+)": (-?\d[\d.e+-]*)[,}\]]', example.split('"measurements"', 1)[1].split('"duration_s"')[0])
    compared = 0
    for key, shown in numbers:
        if key in m0 and isinstance(m0[key], (int, float)):
            digits = len(shown.split("e")[0].replace("-", "").replace(".", "").lstrip("0")) or 1
            assert float(f"{m0[key]:.{digits}g}") == float(shown), f"checking.md's JSON gives {key} {shown}, the check {m0[key]}"
            compared += 1
    assert compared >= 6


def test_the_w452_example_docs_checking_quotes_is_what_the_check_says(tmp_path):
    """The W452 example said `dead time 5.1 s` and `y +3.4e-07 g` (the check: 5.01 s, −3.38e-07 g)."""
    flat = " ".join(_text(REPO / "docs" / "checking.md").split())
    m = re.search(r"`measure: step middle by 2 arcsec` at middle 88° \(y ([^)]+)\) gets \"(.*?)\" and the hint \"(.*?) …\"",
                  flat)
    assert m, "checking.md's W452 example is not where this test looks"
    (tmp_path / "t.yaml").write_text(
        "tiltlab: 1\nprocedure: t\nparams: {bound: 1 ug, dwell: 60 s, settle: 5 s}\nsteps:\n  - start imu\n"
        "  - move outer to 0 deg, inner to 0 deg, middle to 88 deg\n  - measure: step middle by 2 arcsec\n"
        "    axes: [y]\n", encoding="utf-8")
    r = _run_tiltlab(["check", str(tmp_path / "t.yaml"), "--station", str(REPO / "procedures/stations/paper.yaml")])
    (w,) = [ln for ln in r.stderr.splitlines() if "warning[W452]" in ln]
    assert f"increments y {m.group(1)}" in w and m.group(2) in w
    assert m.group(3) in r.stderr


def _file_examples(text: str) -> dict[str, str]:
    """The files a doc shows whole: a ```yaml block whose first line is `# NAME.yaml`."""
    return {m.group(1): m.group(0)[len("```yaml\n"):-3] for m in re.finditer(r"```yaml\n# ([\w.-]+\.yaml)\n.*?```", text, re.S)}


def test_diagnostics_quoted_for_a_file_a_doc_shows_are_what_the_check_prints(tmp_path):
    """docs/checking.md's W460 example quoted a message without its `(and 1 more time here)` for a
    file it gave only in part: the doc shows the file whole and this runs it."""
    (tmp_path / "procedures").symlink_to(REPO / "procedures")
    found = 0
    for path in DOCS:
        text = _text(path)
        files = _file_examples(text)
        for cmd, quoted in _quoted_runs(text):
            args = shlex.split(cmd)[1:]
            if args[1] not in files:
                continue
            (tmp_path / args[1]).write_text(files[args[1]], encoding="utf-8")
            r = _run_tiltlab(args, cwd=tmp_path)
            printed = [ln for ln in (r.stdout + r.stderr).splitlines() if DIAG.match(ln)]
            for q in quoted:
                assert any(_same_up_to_wrapping(q, a) for a in printed), f"{path.name}: quoted {q!r}, printed {printed}"
                found += 1
    assert found >= 1


def _region_examples(text: str):
    """(command, quoted output) for each ```sh block that starts with `tiltlab region` and is followed,
    after at most a line of prose, by a plain block."""
    for m in re.finditer(r"```sh\n(tiltlab region (?:(?!```).)*?)```\n\n(?:[^\n`]{0,80}\n\n)?```\n(.*?)```", text, re.S):
        first = re.split(r"(?<!\\)\n", m.group(1))[0].replace("\\\n", " ")
        yield first, m.group(2)


def test_region_output_quoted_in_the_docs_is_what_it_prints():
    """docs/paper-notes.md's region output lacked the `note` line the tool prints between `at the pose`
    and the paper's ranges. A quoted run of lines is a run of the printed ones; `...` skips lines and
    `(...)` stands for a part of a line."""
    found = 0
    for path in DOCS:
        for cmd, quoted in _region_examples(_text(path)):
            args = shlex.split(cmd)[1:]
            if "--plot" in args:
                i = args.index("--plot")
                del args[i:i + 2]
            printed = _run_tiltlab(args).stdout.splitlines()
            runs = [[]]
            for ln in quoted.splitlines():
                if ln.strip() in ("...", "…"):
                    runs.append([])
                else:
                    runs[-1].append(re.compile(".*".join(re.escape(p) for p in ln.split("(...)")) + "$"))
            at = 0
            for run in filter(None, runs):
                starts = [i for i in range(at, len(printed) - len(run) + 1)
                          if all(rx.match(printed[i + k]) for k, rx in enumerate(run))]
                assert starts, f"{path.name}: `{cmd}` does not print the quoted lines {[rx.pattern for rx in run]} together:\n" \
                    + "\n".join(printed)
                at = starts[0] + len(run)
                found += 1
    assert found >= 3


def test_every_import_a_docs_python_example_makes_is_installed_with_tiltlab():
    """docs/run-folder.md's example imported pandas, which is not a dependency."""
    import importlib

    stdlib = set(sys.stdlib_module_names)
    deps = re.search(r"^dependencies = \[(.*?)^\]", _text(REPO / "pyproject.toml"), re.M | re.S).group(1)
    tests = re.search(r'^test = \[(.*?)\]', _text(REPO / "pyproject.toml"), re.M).group(1)
    distributions = {re.split(r"[\[<>=!]", d)[0].lower() for d in re.findall(r'"([^"]+)"', deps + "," + tests)}
    import_names = {"pyyaml": "yaml", "pyserial": "serial", "import-linter": "importlinter"}
    allowed = stdlib | {"tiltlab"} | {import_names.get(d, d) for d in distributions}
    found = []
    for path in DOCS:
        for block in re.findall(r"```python\n(.*?)```", _text(path), re.S):
            for m in re.finditer(r"^(?:from ([\w.]+) import ([\w, ]+)|import ([\w., ]+?)(?: as \w+)?)$", block, re.M):
                if m.group(1):
                    module, names = m.group(1), [n.strip() for n in m.group(2).split(",")]
                    mod = importlib.import_module(module) if module.split(".")[0] == "tiltlab" else None
                    if mod is not None:
                        assert all(hasattr(mod, n) for n in names), f"{path.name}: from {module} import {names}"
                    found.append((path.name, module))
                else:
                    found += [(path.name, part.split(" as ")[0].strip()) for part in m.group(3).split(",")]
    foreign = sorted({f"{doc}: {mod}" for doc, mod in found if mod.split(".")[0] not in allowed})
    assert len(found) >= 5 and foreign == [], foreign


def test_the_emulator_synopsis_and_start_up_lines_are_the_tools():
    """docs/stations.md's synopsis lacked `--host` and its start-up example the comment line the
    emulator prints before `ready`."""
    text = _text(REPO / "docs" / "stations.md")
    synopsis = re.search(r"```sh\n(tiltlab emulate table-modbus\|.*?)```", text, re.S).group(1)
    assert sorted(o for o in _options(_help("emulate")) if o not in re.findall(r"--[a-z][a-z-]*", synopsis)) == []
    example = re.search(r"```sh\n(tiltlab emulate [^\n]+)\n((?:#   [^\n]*\n)+)", text)
    args = shlex.split(example.group(1))[1:] + ["--port", "0", "--duration", "1"]
    printed = _run_tiltlab(args).stdout.splitlines()
    shape = lambda s: re.sub(r"/dev/pts/\d+", "/dev/pts/N", re.sub(r":\d+\b", ":N", s.strip()))  # noqa: E731
    assert [shape(ln[4:]) for ln in example.group(2).splitlines()] == [shape(ln) for ln in printed]
