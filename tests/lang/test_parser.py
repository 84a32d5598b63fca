"""The procedure language: statements into IR nodes, with positions in the YAML file."""

import math
from pathlib import Path

import pytest

from tiltlab.engine.lang import ir, statement_parser
from tiltlab.engine.lang import parser as dsl
from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import DiagnosticError, Loc
from tiltlab.engine.lang.source_yaml import Span

ARCSEC = math.radians(1 / 3600)


def stmt(text):
    return dsl.parse_statement(text, Span("f.yaml", 7, 5))


def proc(steps, head="tiltlab: 1\nprocedure: t\n"):
    return dsl.parse_procedure(head + "steps:\n" + steps, "f.yaml")


def error(fn, *args):
    with pytest.raises(DiagnosticError) as e:
        fn(*args)
    return e.value.diagnostics


def test_move_to_several_frames_with_units_in_canonical_radians():
    s = stmt("move inner to 0 deg, middle to 90 deg")
    assert isinstance(s, ir.Move) and s.wait and s.rate is None
    assert [(t.frame, t.relative) for t in s.targets] == [("inner", False), ("middle", False)]
    assert s.targets[1].value == ir.Num(math.pi / 2, u.ANGLE, Loc("f.yaml", 7, 5 + len("move inner to 0 deg, middle to ")), "deg")
    assert s.targets[1].loc == Loc("f.yaml", 7, 26)  # the frame name, for carets


def test_step_is_move_and_rate_and_nowait():
    s = stmt("step inner by 2 arcsec at 0.5 deg/s nowait")
    assert s.targets[0].relative and math.isclose(s.targets[0].value.value, 2 * ARCSEC)
    assert s.rate.dim == u.ANGULAR_RATE and not s.wait


def test_every_simple_statement():
    assert isinstance(stmt("home"), ir.Home)
    assert isinstance(stmt("start imu"), ir.StartImu)
    assert isinstance(stmt("stop imu"), ir.StopImu)
    assert stmt("wait 2 min").duration.value == 120.0
    w = stmt("wait until table.inner > 1 deg and not table.fault timeout 10 s")
    assert isinstance(w, ir.WaitUntil) and w.timeout.value == 10.0 and w.condition.op == "and"
    assert stmt("wait until imu.alive").timeout is None
    assert isinstance(stmt("settle 5 s"), ir.Settle)
    assert stmt("sample 60 s as before").name == "before" and stmt("sample 1 s").name is None
    s = stmt("set a = 2 * $step")
    assert isinstance(s, ir.SetVar) and s.name == "a" and s.value.right == ir.Name("step", "param", Loc("f.yaml", 7, 5 + len("set a = 2 * ")))
    c = stmt('assert imu.alive, "the IMU stopped"')
    assert c.hard and c.message == "the IMU stopped"
    assert not stmt("expect abs(imu.x) < 1 mg").hard


def test_log_text_with_expressions_positioned_inside_the_string():
    s = stmt('log "middle at {table.middle / 1 deg} deg, {{literal}}"')
    assert s.parts[0] == "middle at " and s.parts[2] == " deg, {literal}"
    assert isinstance(s.parts[1], ir.Binary)
    assert s.parts[1].left.loc == Loc("f.yaml", 7, 5 + len('log "middle at {'))


def test_operator_precedence_and_power():
    e = dsl.parse_expression("-2^2 + 3 * 4 > 1 or not true")
    assert e.op == "or" and e.left.op == ">" and e.left.left.op == "+"
    assert e.left.left.left == ir.Unary("-", e.left.left.left.operand, e.left.left.left.loc)
    assert e.left.left.left.operand.op == "^"


def test_units_need_no_space_and_gravity_is_g():
    assert dsl.parse_expression("90°").value == pytest.approx(math.pi / 2)
    g = dsl.parse_expression("1 g")
    assert g.dim == u.ACCELERATION and g.value == u.STANDARD_GRAVITY
    assert dsl.parse_expression("5 ug/sqrt(Hz)").dim == u.ACCEL_DENSITY


def test_keywords_after_a_number_are_not_units():
    s = stmt("move inner by 2 arcsec at 1 deg/s")
    assert s.targets[0].value.unit == "arcsec"
    w = dsl.parse_expression("table.inner > 1 deg and clock.t > 5 s")
    assert w.op == "and"


def test_errors_point_into_the_statement_with_hints():
    (d,) = error(stmt, "move iner to 0 deg")
    assert (d.code, d.line, d.column) == ("E106", 7, 10) and "inner" in d.hint
    (d,) = error(stmt, "move inner to 5")
    assert (d.code, d.column) == ("E110", 19)
    (d,) = error(stmt, "move inner to 5 s")
    assert d.code == "E111" and "time" in d.message
    (d,) = error(stmt, "wiat 5 s")
    assert d.code == "E105" and "wait" in d.hint
    (d,) = error(stmt, "wait 3 furlong")
    assert (d.code, d.column) == ("E109", 12)
    (d,) = error(stmt, "log \"{table.innr}\"")
    assert (d.code, d.column) == ("E303", 11) and "table.inner" in d.hint
    (d,) = error(stmt, "set a = sinn(1)")
    assert d.code == "E307" and "sin" in d.hint
    (d,) = error(stmt, "move inner 5 deg")
    assert d.code == "E101" and "'to'" in d.message


def test_quoted_statement_positions_skip_the_quote():
    (d,) = error(proc, '  - "move outer to 1 deg, iner to 2 deg"\n')
    assert (d.code, d.line, d.column) == ("E106", 4, 6 + len("move outer to 1 deg, "))


def test_procedure_collects_all_errors_at_once():
    ds = error(proc, "  - move iner to 0 deg\n  - wait 5\n  - bogus\n")
    assert [(d.code, d.line) for d in ds] == [("E106", 4), ("E110", 5), ("E105", 6)]


def test_measure_block_and_params():
    p = proc("  - start imu\n  - measure: step inner by $step, middle by $step\n    axes: [x, y]\n    repeat: 3\n"
             "    dwell: 30 s\n    label: five\n",
             head="tiltlab: 1\nprocedure: t\nparams: {step: 2 arcsec, bound: 1 ug, note: 'text'}\n")
    m = p.steps[1].stmt
    assert isinstance(m, ir.Measure) and m.axes == ("x", "y") and m.repeat == 3 and m.label == "five"
    assert m.dwell.value == 30.0 and m.axes_loc == Loc("f.yaml", 7, 11)
    assert p.param("note").value == "text" and p.param("bound").value.dim == u.ACCELERATION
    assert p.steps[1].index == 2 and p.steps[1].loc == Loc("f.yaml", 6, 5)


def test_blocks_repeat_for_if_do():
    p = proc("  - repeat: 2\n    steps:\n      - wait 1 s\n"
             "  - for: a in [1 arcsec, 2 arcsec]\n    steps:\n      - move inner by a\n"
             "  - if: table.inner > 0 deg\n    then: [home]\n    else: [wait 1 s]\n"
             "  - name: reach\n    do: move middle to 90 deg\n")
    r, f, i, d = (s.stmt for s in p.steps)
    assert isinstance(r, ir.Repeat) and r.count.value == 2 and isinstance(r.body[0], ir.Wait)
    assert isinstance(f, ir.For) and f.var == "a" and len(f.values.items) == 2
    assert isinstance(i, ir.If) and isinstance(i.then[0], ir.Home) and isinstance(i.otherwise[0], ir.Wait)
    assert isinstance(d, ir.Move) and p.steps[3].name == "reach"


def test_structure_errors():
    (d,) = error(dsl.parse_procedure, "", "e.yaml")
    assert d.code == "E100"
    ds = error(dsl.parse_procedure, "tiltlab: 1\nprocedure: t\nstep:\n  - home\n", "e.yaml")
    assert [(d.code, d.line) for d in ds] == [("E102", 3), ("E103", 1)] and "steps" in ds[0].hint
    ds = error(proc, "  - measure: step inner to 1 deg\n    axes: [w]\n")
    assert ds[0].code == "E117"
    (d,) = error(proc, "  - measure: step inner by 1 deg\n    axes: [w]\n")
    assert (d.code, d.line, d.column) == ("E107", 5, 12)
    (d,) = error(dsl.parse_procedure, "tiltlab: 2\nprocedure: t\nsteps: [home]\n", "e.yaml")
    assert d.code == "E104"


def test_the_shipped_8_step_file_parses_into_the_papers_steps():
    p = dsl.load_procedure("procedures/paper-triaxial-8step.yaml")
    kinds = [type(s.stmt).__name__ for s in p.steps]
    assert kinds == ["StartImu", "Move", "Move", "Move", "Measure", "Move", "Measure", "Home"]
    assert [s.index for s in p.steps] == list(range(1, 9))
    assert p.station == "stations/paper.yaml"


def test_libyaml_and_python_yaml_give_the_same_procedure(monkeypatch):
    from pathlib import Path

    from tiltlab.engine.lang import source_yaml as srcyaml

    files = sorted(Path("procedures").glob("*.yaml"))
    fast = [dsl.load_procedure(p) for p in files]
    monkeypatch.setattr(srcyaml, "_FAST_LOADER", None)
    slow = [dsl.load_procedure(p) for p in files]
    assert fast == slow  # IR equality includes every Loc
    text = "tiltlab: 1\nprocedure: t\nsteps:\n  - |\n    move iner to 1 deg\n"
    monkeypatch.undo()
    (d_fast,) = error(dsl.parse_procedure, text, "b.yaml")
    monkeypatch.setattr(srcyaml, "_FAST_LOADER", None)
    (d_slow,) = error(dsl.parse_procedure, text, "b.yaml")
    assert (d_fast.line, d_fast.column) == (d_slow.line, d_slow.column) == (5, 10)


@pytest.mark.parametrize("text, value, dim", [
    ("2″", 2 * ARCSEC, u.ANGLE), ("25 °C", 25.0, u.TEMPERATURE), ("5 µg", 5e-6 * u.STANDARD_GRAVITY, u.ACCELERATION),
    ("3 μrad", 3e-6, u.ANGLE), ("10 deg/s^2", math.radians(10), u.ANGULAR_ACCELERATION),
    ("1 m/s^2", 1.0, u.ACCELERATION), (".5 deg", math.radians(0.5), u.ANGLE), ("5 %", 0.05, u.DIMENSIONLESS),
    ("2 min", 120.0, u.TIME), ("200 Hz", 200.0, u.FREQUENCY),
])
def test_units_of_the_reference(text, value, dim):
    n = dsl.parse_expression(text)
    assert n.value == pytest.approx(value, rel=1e-15) and n.dim == dim


def test_positions_inside_a_statement_written_over_several_lines():
    text = "tiltlab: 1\nprocedure: t\nsteps:\n  - move inner to 0 deg,\n      middle to 90 deg,\n      iner to 3 deg\n"
    (d,) = error(dsl.parse_procedure, text, "m.yaml")
    assert (d.code, d.line, d.column) == ("E106", 6, 7)


def test_a_station_file_is_not_a_procedure():
    (d,) = error(dsl.load_procedure, "procedures/stations/paper.yaml")
    assert d.code == "E100" and "station file" in d.message


def test_a_misspelt_unit_in_a_parameter_is_underlined_whole():
    (d,) = error(dsl.parse_procedure, "tiltlab: 1\nprocedure: t\nparams: {step: 2 arcsek}\nsteps:\n  - wait 1 s\n", "f.yaml")
    assert (d.code, d.line, d.column, d.length) == ("E109", 3, 18, len("arcsek"))
    assert d.render(["", "", "params: {step: 2 arcsek}"]).splitlines()[2].endswith("^~~~~~")


def test_a_misspelt_unit_inside_a_compound_unit_is_underlined_alone():
    (d,) = error(stmt, "move inner to 5 deg at 5 degs/s")
    assert d.code == "E109" and d.length == len("degs")


def test_a_list_parameter_says_where_the_list_belongs():
    (d,) = error(dsl.parse_procedure, "tiltlab: 1\nprocedure: t\nparams: {steps: [1 arcsec, 3 arcsec]}\n"
                 "steps:\n  - for: s in $steps\n    steps: [wait 1 s]\n", "f.yaml")
    assert d.code == "E108" and "a parameter cannot be a list; write the list in the `for:` itself" in d.message
    assert "for: s in [1 arcsec, 3 arcsec]" in d.hint and (d.line, d.column) == (3, 17)


# ---------------------------------------------------------------- the parser's cache (docs/decisions.md)

def test_the_parser_tables_are_cached_in_the_users_cache_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(statement_parser, "_parser", None)
    grammar = statement_parser.GRAMMAR.read_text(encoding="utf-8")
    path = statement_parser.parser_cache_file(grammar)
    assert Path(path).parent == tmp_path / "tiltlab" and not Path(path).exists()
    statement_parser.lark_parser()
    assert (tmp_path / "tiltlab").stat().st_mode & 0o777 == 0o700 and Path(path).stat().st_size > 1000
    monkeypatch.setattr(statement_parser, "_parser", None)  # as a second process: loads the file, parses the same
    from lark import Lark

    built = Lark(grammar, parser="lalr", start=statement_parser.STARTS, maybe_placeholders=True)
    for text in ("move inner by 2 arcsec", "wait until table.inner > 1 deg timeout 10 s", "log \"a {clock.t}\""):
        assert statement_parser.lark_parser().parse(text, start="statement") == built.parse(text, start="statement")


def test_an_unwritable_cache_folder_builds_the_parser_in_memory(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # makedirs fails under a regular file
    monkeypatch.setattr(statement_parser, "_parser", None)
    monkeypatch.setattr(statement_parser, "_trees", {})
    assert statement_parser.parser_cache_file("grammar") is None
    assert isinstance(stmt("move inner by 2 arcsec"), ir.Move)
    assert statement_parser._parser is not None


def test_positions_in_folded_scalars_split_the_file_once_not_once_per_position(monkeypatch):
    """A plain scalar over several lines is located by walking the file's lines: split once per file
    (it was split for every position, which made 8,000 such statements take 28 s instead of 0.5)."""

    class Counting(str):
        splits = 0

        def split(self, *args, **kw):
            Counting.splits += 1
            return str.split(self, *args, **kw)

    class Source:  # statement_parser._SOURCE, handing the walk a text that counts its splits
        def set(self, text):
            self.text = Counting(text)

        def get(self):
            return self.text

        def reset(self, token):
            pass

    monkeypatch.setattr(statement_parser, "_SOURCE", Source())
    n = 40
    text = "tiltlab: 1\nprocedure: f\nsteps:\n" + "".join(
        f"  - move inner to\n    {i} deg,\n    middle to 1 deg\n" for i in range(n))
    proc = dsl.parse_procedure(text, "f.yaml")
    middle = proc.steps[-1].stmt.targets[1]
    assert (middle.loc.line, middle.loc.column) == (3 + 3 * n, 5)
    assert Counting.splits == 1


@pytest.mark.parametrize("statement, hint", [
    ("move inner by 10 asec", "did you mean 'arcsec'?"),
    ("move inner by -10 asec", "did you mean 'arcsec'?"),
    ("move inner to 5 deg at 1 deg/secnd", "did you mean 'second'?"),
    ("wait 5 furlong", "time units: s, ms, us, min, h"),
    ("wait until table.in_position timeout 3 degs", "time units: s, ms, us, min, h"),  # 'deg' is nearest
])
def test_a_misspelt_unit_where_a_dimension_is_expected_gets_a_unit_of_it(statement, hint):
    (d,) = error(stmt, statement)
    assert d.code == "E109" and d.hint == hint


def test_a_misspelt_unit_in_a_parameter_of_known_dimension_gets_a_unit_of_it():
    (d,) = error(dsl.parse_procedure, "tiltlab: 1\nprocedure: t\nparams: {step: 10 asec}\nsteps:\n  - wait 1 s\n", "f.yaml")
    assert (d.code, d.hint) == ("E109", "did you mean 'arcsec'?")
    (d,) = error(dsl.parse_procedure, "tiltlab: 1\nprocedure: t\nsteps:\n  - start imu\n  - measure: step inner by 1 arcsec\n"
                 "    axes: [x]\n    dwell: 5 secnds\n", "f.yaml")
    assert (d.code, d.hint) == ("E109", "did you mean 'seconds'?")


def test_on_unit_fault_is_stop_or_continue():
    base = "tiltlab: 1\nprocedure: p\n{extra}steps:\n  - start imu\n"
    assert dsl.parse_procedure(base.format(extra=""), "p.yaml").on_unit_fault == "stop"
    assert dsl.parse_procedure(base.format(extra="on_unit_fault: continue\n"), "p.yaml").on_unit_fault == "continue"
    with pytest.raises(DiagnosticError) as e:
        dsl.parse_procedure(base.format(extra="on_unit_fault: maybe\n"), "p.yaml")
    (d,) = e.value.diagnostics
    assert (d.code, d.line, d.column) == ("E108", 3, 16) and "stop or continue" in d.message
