"""docs/dsl.md and docs/checking.md stay true: their examples parse, every code the DSL and the
checker can emit is documented, and nothing documented is unknown to the code."""

import re
from pathlib import Path

from tiltlab.engine import dsl

DSL_MD = Path("docs/dsl.md").read_text(encoding="utf-8")
CHECKING_MD = Path("docs/checking.md").read_text(encoding="utf-8")
SOURCES = ["engine/dsl.py", "engine/checker.py", "engine/expr.py", "engine/srcyaml.py", "engine/station.py"]


def test_every_yaml_example_of_the_language_reference_parses():
    blocks = re.findall(r"```yaml\n(.*?)```", DSL_MD, re.S)
    assert len(blocks) >= 8
    for block in blocks:
        first = block.lstrip()
        if first.startswith(("# yaml", "tiltlab")):
            text = block
        elif first.startswith(("params", "interlocks")):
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


def test_every_code_is_documented_with_its_meaning():
    documented = set(re.findall(r"\*\*([EW]\d{3}) —", CHECKING_MD)) | set(re.findall(r"\*\*(E2\d\d)\*\*", CHECKING_MD))
    missing = emitted_codes() - documented
    assert not missing, f"codes without an entry in docs/checking.md: {sorted(missing)}"


def test_nothing_documented_is_unknown_to_the_code():
    documented = set(re.findall(r"\*\*([EW]\d{3}) —", CHECKING_MD))
    assert documented <= emitted_codes()
