"""docs/dsl.md and docs/checking.md stay true: their examples parse, every code the DSL and the
checker can emit is documented, and nothing documented is unknown to the code."""

import re
from pathlib import Path

from tiltlab.engine.lang import parser as dsl

REPO = Path(__file__).resolve().parents[2]
DSL_MD = (REPO / "docs" / "dsl.md").read_text(encoding="utf-8")
CHECKING_MD = (REPO / "docs" / "checking.md").read_text(encoding="utf-8")
# every product module: a code is a string literal "E123" / "W456" wherever it is raised
SOURCES = sorted(p for top in ("engine", "drivers", "reports") for p in (REPO / top).rglob("*.py"))


def test_every_yaml_example_of_the_language_reference_parses():
    blocks = re.findall(r"```yaml\n(.*?)```", DSL_MD, re.S)
    assert len(blocks) >= 8
    for block in blocks:
        first = block.lstrip()
        if first.startswith(("# yaml", "tiltlab")):
            text = block
        elif first.startswith(("params", "interlocks", "spec")):
            text = "tiltlab: 1\nprocedure: doc\n" + block + "steps: [home]\n"
        elif first.startswith("steps:"):
            text = "tiltlab: 1\nprocedure: doc\nparams: {step: 2 arcsec}\n" + block
        else:
            text = "tiltlab: 1\nprocedure: doc\nparams: {step: 2 arcsec, n: 2}\nsteps:\n" + block
        dsl.parse_procedure(text, "docs/dsl.md")


def emitted_codes():
    codes = set()
    for path in SOURCES:
        codes |= set(re.findall(r'"([EW]\d{3})"', Path(path).read_text(encoding="utf-8")))
    return codes


RUNTIME_MD = (REPO / "docs" / "runtime.md").read_text(encoding="utf-8")


def test_every_code_is_documented_with_its_meaning():
    """Every code the product emits has its entry: the dry run's in docs/checking.md, resume's in
    docs/runtime.md's table of them."""
    documented = set(re.findall(r"\*\*([EW]\d{3}) —", CHECKING_MD)) | set(re.findall(r"\*\*(E2\d\d)\*\*", CHECKING_MD))
    documented |= set(re.findall(r"(?m)^\| (E5\d\d) \|", RUNTIME_MD))
    missing = emitted_codes() - documented
    assert not missing, f"codes without an entry in docs/checking.md: {sorted(missing)}"


def test_nothing_documented_is_unknown_to_the_code():
    documented = set(re.findall(r"\*\*([EW]\d{3}) —", CHECKING_MD))
    assert documented <= emitted_codes()


def test_checking_md_says_structural_errors_come_first_and_it_is_so(tmp_path):
    from tiltlab.engine.cli.check import run_check
    from tiltlab.engine.lang.diagnostics import DiagnosticError

    assert "**Structural errors first, then the checker's.**" in CHECKING_MD
    station = Path("procedures/stations/paper.yaml").resolve()
    semantic = ("  - move middle by 0.01 arcsec\n"  # E402 below the table's resolution
                "  - wait until clock.t > 1 h timeout 10 s\n")  # E406
    f = tmp_path / "b.yaml"
    f.write_text(f"tiltlab: 1\nprocedure: b\nstation: {station}\nsteps:\n  - start imu\n"
                 "  - measure: step middle to 1 deg\n    axes: [y]\n" + semantic, encoding="utf-8")
    try:
        run_check(str(f))
    except DiagnosticError as e:
        assert [d.code for d in e.diagnostics] == ["E117"]
    else:
        raise AssertionError("E117 not reported")
    f.write_text(f"tiltlab: 1\nprocedure: b\nstation: {station}\nsteps:\n  - start imu\n" + semantic, encoding="utf-8")
    assert [d.code for d in run_check(str(f)).errors] == ["E402", "E406"]


def test_dsl_md_warns_that_imu_conditions_see_one_sample():
    text = " ".join(DSL_MD.split())
    assert "see the latest single sample, not a mean" in text and "σ = density·√(rate/2)" in text
    # the figure it quotes for the paper station: 2 ug/√Hz at 200 Hz
    from tiltlab.engine.model.station import load_station

    st = load_station("procedures/stations/paper.yaml")
    assert round(st.noise.density * (st.imu_rate / 2) ** 0.5 * 1e6) == 20 and "σ = 20 ug" in text


def test_dsl_md_says_a_parameter_cannot_be_a_list():
    assert "A parameter cannot be a list" in " ".join(DSL_MD.split())
