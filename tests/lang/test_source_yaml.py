"""Positioned, safe YAML: every key and value knows its file:line:col; nothing but plain data loads."""

import pytest

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.lang.source_yaml import (
    YMap,
    YSeq,
    load_file,
    load_text,
    read_source,
)


def one_error(fn, *args):
    with pytest.raises(DiagnosticError) as e:
        fn(*args)
    assert len(e.value.diagnostics) == 1
    return e.value.diagnostics[0]


def test_positions_of_keys_values_and_items():
    doc = load_text("a: 1\nsteps:\n  - move inner to 0 deg\n  - 'home'\n", "p.yaml")
    assert isinstance(doc, YMap) and isinstance(doc["steps"], YSeq)
    assert str(doc.key_loc("steps")) == "p.yaml:2:1"
    assert str(doc.value_loc("a")) == "p.yaml:1:4"
    assert str(doc["steps"].item_loc(1)) == "p.yaml:4:5"


def test_offset_inside_a_statement_string():
    text = "steps:\n  - move iner to 0 deg\n  - \"step  iner by 2 arcsec\"\n"
    doc = load_text(text, "p.yaml")
    plain, quoted = doc["steps"].item_span(0), doc["steps"].item_span(1)
    assert str(plain.at_offset(5)) == "p.yaml:2:10"  # the 'i' of 'iner'
    assert str(quoted.at_offset(6)) == "p.yaml:3:12"  # past the opening quote


def test_offset_inside_a_literal_block():
    text = "steps:\n  - |\n    move inner to 0 deg\n    step iner by 1 deg\n"
    doc = load_text(text, "p.yaml")
    value = doc["steps"][0]
    offset = value.index("iner by")
    loc = doc["steps"].item_span(0).at_offset(offset, value)
    assert (loc.line, loc.column) == (4, 10)


def test_syntax_error_is_one_diagnostic_at_its_place_with_where_it_began():
    d = one_error(load_text, "table:\n  settle: [2 s\n  frames: {}\n", "s.yaml")
    assert (d.file, d.line, d.code) == ("s.yaml", 3, "E002")
    assert "YAML syntax error" in d.message
    assert d.hint and "line 2" in d.hint


def test_duplicate_keys_are_errors():
    d = one_error(load_text, "a: 1\nb: 2\na: 3\n", "d.yaml")
    assert (d.line, d.column, d.code) == (3, 1, "E003")
    assert "first given at line 1" in d.hint


@pytest.mark.parametrize("text", ["a: !!python/object:os.system ls\n", "a: !custom 1\n", "b: &x 1\n<<: {c: 2}\n"])
def test_tags_and_merge_keys_are_refused(text):
    d = one_error(load_text, text, "t.yaml")
    assert d.code == "E001"


def test_scalars_resolve_safely():
    doc = load_text("i: 3\nf: 1.5\nb: true\nn: null\ns: 2 arcsec\nd: 2024-01-01\n")
    assert doc == {"i": 3, "f": 1.5, "b": True, "n": None, "s": "2 arcsec", "d": "2024-01-01"}


def test_nul_bytes_binary_and_missing_files(tmp_path):
    assert one_error(load_text, "a: 1\n\x00", "n.yaml").line == 2
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"a: 1\nb: \xff\xfe\n")
    d = one_error(read_source, binary)
    assert (d.line, d.column) == (2, 4)
    assert one_error(load_file, tmp_path / "missing.yaml").message == "file not found"
    assert one_error(load_file, tmp_path).code == "E004"


def test_deep_nesting_is_an_error_not_a_crash():
    d = one_error(load_text, "a: " + "[" * 5000 + "]" * 5000 + "\n", "deep.yaml")
    assert d.code == "E002"


def test_empty_document_is_none():
    assert load_text("# nothing\n") is None


def test_offset_inside_a_literal_block_under_a_key():
    text = "steps:\n  - measure: |\n      step iner by 1 deg\n"
    doc = load_text(text, "p.yaml")
    item = doc["steps"][0]
    value = item["measure"]
    loc = item.value_span("measure").at_offset(value.index("iner"), value)
    assert (loc.line, loc.column) == (3, 12)


@pytest.mark.parametrize("text,place", [
    ("a: &x 5\nb: *x\n", (2, 4)),  # a scalar
    ("a: &x 5\n*x : 3\n", (2, 1)),  # a key
    ("steps:\n  - &m move inner to 1 deg\n  - *m\n", (3, 5)),  # a step
])
def test_aliases_are_refused_at_the_alias(text, place):
    d = one_error(load_text, text, "a.yaml")
    assert d.code == "E001" and (d.line, d.column) == place and "aliases" in d.message
    assert "the anchor &" in d.hint


def test_a_merge_key_before_its_alias_is_told_as_a_merge_key():
    d = one_error(load_text, "b: &b {a: 1}\nsteps:\n  - <<: *b\n", "m.yaml")
    assert (d.code, d.line, d.column) == ("E001", 3, 5) and "merge keys" in d.message


def test_a_cycle_and_a_bomb_end_in_milliseconds():
    """In a subprocess: before the fix the first looped forever and the second expanded for minutes."""
    import subprocess
    import sys

    code = (
        "import time\n"
        "from tiltlab.engine.lang.source_yaml import load_text\n"
        "from tiltlab.engine.lang.diagnostics import DiagnosticError\n"
        "laughs = 'a0: &a0 [' + ', '.join(['lol'] * 10) + ']\\n' + ''.join("
        "f'a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 10) + ']\\n' for i in range(1, 10))\n"
        "for text in ('x: &a [*a]\\n', 'x: &a {y: [1, {z: *a}]}\\n', laughs):\n"
        "    t0 = time.perf_counter()\n"
        "    try:\n"
        "        load_text(text, 'f.yaml')\n"
        "    except DiagnosticError as e:\n"
        "        d = e.diagnostics[0]\n"
        "        print(d.code, d.line, d.column, round(time.perf_counter() - t0, 3))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    rows = [line.split() for line in p.stdout.splitlines()]
    assert [r[:3] for r in rows] == [["E001", "1", "8"], ["E001", "1", "19"], ["E001", "2", "10"]], p.stdout + p.stderr
    # a guard against a hang (before: forever, and minutes), not a speed figure: bench/bench_bad_yaml.py
    assert all(float(r[3]) < 5 for r in rows), rows


@pytest.mark.parametrize("levels", [150, 5000])  # the walk's limit, and one too deep for the composer
def test_deep_nesting_is_reported_where_it_goes_too_deep(levels):
    text = "a:\n  b: " + "[" * levels + "]" * levels + "\n"
    d = one_error(load_text, text, "deep.yaml")
    # depth 1 the document, 2 a's mapping, 3 the first '[' (column 6): the 99th '[' is 101 levels deep
    assert (d.code, d.line, d.column) == ("E002", 2, 6 + 98) and "more than 100 levels" in d.message


@pytest.mark.parametrize("text, line, column", [
    ("a: " + "9" * 5000 + "\n", 1, 4),
    ("a: [1, -" + "7" * 4301 + "]\n", 1, 8),
    ("a: " + "1_" * 4400 + "1\n", 1, 4),  # PyYAML drops the underscores: 4401 digits
    ("b: 1\n? " + "9" * 5000 + "\n: key\n", 2, 3),  # a key (explicit: a plain one is at most 1024 characters)
])
def test_an_integer_of_more_digits_than_python_reads_is_an_error_at_it(text, line, column):
    """PyYAML's int constructor raised ValueError (Python reads at most 4300 digits by default): a
    traceback out of `tiltlab check` for `tiltlab: 999…9` or `repeat: 777…7`."""
    d = one_error(load_text, text, "big.yaml")
    assert (d.code, d.line, d.column) == ("E002", line, column)
    assert "digits" in d.message


def test_a_long_integer_within_the_limit_still_loads():
    assert load_text("a: " + "9" * 4000 + "\n")["a"] == int("9" * 4000)
