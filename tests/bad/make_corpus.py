"""Writes the bad-file corpus (tests/bad/*.yaml). Run from the repository root after editing a case.

Each case gives the file's text and where its first error must be: the code, the line, and a piece of
text on that line whose first character is the column (so the expected place is stated independently
of what the checker reports). The place goes into the file's first line, `# expect: CODE LINE:COL`,
which tests/test_bad_corpus.py compares with `tiltlab check`.
"""

from pathlib import Path

HEAD = "tiltlab: 1\nprocedure: bad\nstation: ../../procedures/stations/paper.yaml\n"
LIMITED = "tiltlab: 1\nprocedure: bad\nstation: stations/limited.yaml\n"
PARAMS = "params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}\n"


def steps(*lines, head=HEAD + PARAMS):
    return head + "steps:\n" + "".join(f"  {line}\n" for line in lines)


LONG_TEXT = "x" * 5000
# a "billion laughs": 9 levels of 10 aliases each would expand to 10^9 strings
LAUGHS = ('a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
          + "".join(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]\n" for i in range(1, 10)))


def deep_flow(levels: int, first_depth: int) -> str:
    """Nested flow mappings whose keys name their YAML depth (`d4` sits 4 levels deep)."""
    keys = [f"d{d}" for d in range(first_depth + 1, first_depth + levels + 1)]
    return "".join("{" + k + ": " for k in keys) + "1" + "}" * levels

VERY_LONG = "move inner to 0 deg" + ", outer to 0 deg" * 800

# name: (text, code, line of the error counted in `text` (1-based), text at the column)
CASES = {
    "yaml-unclosed-flow": (HEAD + "params: {step: 2 arcsec\nsteps:\n  - home\n", "E002", 5, ":"),
    "yaml-bad-indent": (HEAD + "steps:\n  - home\n bad: 1\n", "E002", 6, "bad"),
    "yaml-tab-indent": (HEAD + "steps:\n\t- home\n", "E002", 5, "\t"),
    "yaml-duplicate-key": (HEAD + "steps: [home]\nsteps: [home]\n", "E003", 5, "steps"),
    "yaml-merge-key": (HEAD + "base: &b {a: 1}\nsteps:\n  - <<: *b\n", "E001", 6, "<<"),
    "yaml-alias": (steps("- &m move inner to 1 deg", "- *m"), "E001", 7, "*m"),
    "yaml-recursive-alias": (HEAD + "steps: &s [home, *s]\n", "E001", 4, "*s"),
    "yaml-billion-laughs": (HEAD + LAUGHS + "steps: [home]\n", "E001", 5, "*a0"),
    "yaml-nested-too-deep": (HEAD + "steps:\n  - " + deep_flow(150, 3) + "\n", "E002", 5, "d101:"),
    "yaml-nested-far-too-deep": (HEAD + "steps:\n  - " + deep_flow(3000, 3) + "\n", "E002", 5, "d101:"),
    "yaml-integer-too-long": ("tiltlab: " + "9" * 5000 + "\nprocedure: bad\nsteps: [home]\n", "E002", 1, "9"),
    "yaml-integer-too-long-repeat": (steps("- repeat: " + "7" * 5000, "  steps: [home]"), "E002", 6, "7"),
    "empty-file": ("", "E100", 1, None),
    "only-comments": ("# nothing here\n# at all\n", "E100", 1, None),
    "top-level-list": ("- move inner to 0 deg\n- home\n", "E100", 1, "-"),
    "unknown-top-key": (HEAD + "setps:\n  - home\n", "E102", 4, "setps"),
    "missing-steps": (HEAD + PARAMS, "E103", 1, "tiltlab"),
    "empty-steps": (HEAD + "steps: []\n", "E108", 4, "[]"),
    "version-2": ("tiltlab: 2\nprocedure: bad\nsteps: [home]\n", "E104", 1, "2"),
    "unknown-statement": (steps("- spin inner to 5 deg"), "E105", 6, "spin"),
    "misspelt-statement": (steps("- start imu", "- wiat 5 s"), "E105", 7, "wiat"),
    "block-as-string": (steps("- repeat 3"), "E105", 6, "repeat"),
    "unknown-block-key": (steps("- loop: 3", "  steps: [home]"), "E105", 6, "loop"),
    "misspelt-frame": (steps("- move iner to 0 deg"), "E106", 6, "iner"),
    "misspelt-frame-in-measure": (steps("- start imu", "- measure: step midle by $step", "  axes: [z]"), "E106", 7, "midle"),
    "frame-twice": (steps("- move inner to 0 deg, inner to 1 deg"), "E106", 6, "inner to 1"),
    "misspelt-axis": (steps("- start imu", "- measure: step middle by $step", "  axes: [x, w]"), "E107", 8, "w]"),
    "empty-axes": (steps("- start imu", "- measure: step middle by $step", "  axes: []"), "E107", 8, "[]"),
    "missing-unit-move": (steps("- move inner to 90"), "E110", 6, "90"),
    "missing-unit-wait": (steps("- wait 5"), "E110", 6, "5"),
    "missing-unit-param": (HEAD + "params: {step: 2 arcsec, dwell: 60}\nsteps: [home]\n", "E110", 4, "60"),
    "wrong-dimension-move": (steps("- move inner to 5 s"), "E111", 6, "5 s"),
    "wrong-dimension-param": (HEAD + "params: {bound: 1 deg}\nsteps: [home]\n", "E111", 4, "1 deg"),
    "wrong-dimension-rate": (steps("- move inner to 5 deg at 1 deg"), "E111", 6, "1 deg"),
    "unknown-unit": (steps("- wait 3 furlong"), "E109", 6, "furlong"),
    "misspelt-unit-param": (HEAD + "params: {step: 2 arcsek}\nsteps: [home]\n", "E109", 4, "arcsek"),
    "unit-exponent-zero-denominator": (steps("- move inner to 1 deg^-1/0"), "E109", 6, "-1/0"),
    "unit-exponent-overflow": (steps("- move inner to 1 deg^-99999999999999999999"), "E109", 6, "-999"),
    "gram-is-not-a-unit-here": (steps("- wait until imu.x > 1 gram"), "E109", 6, "gram"),
    "missing-to-or-by": (steps("- move inner 5 deg"), "E101", 6, "5 deg"),
    "unbalanced-paren": (steps("- wait (5 s"), "E101", 6, "$END"),
    "unclosed-string": (steps("- 'log \"abc'"), "E101", 6, "\"abc"),
    "unclosed-log-brace": (steps("- 'log \"pose {table.inner\"'"), "E118", 6, "{"),
    "unknown-signal": (steps("- wait until table.innr > 1 deg timeout 5 s"), "E303", 6, "table.innr"),
    "unknown-function": (steps("- set a = sinn(30 deg)"), "E307", 6, "sinn"),
    "undefined-param": (steps("- move inner by $stpe"), "E301", 6, "$stpe"),
    "undefined-variable": (steps("- move inner to angle"), "E302", 6, "angle"),
    "condition-not-boolean": (steps("- if: 3 deg", "  then: [home]"), "E304", 6, "3 deg"),
    "add-time-and-angle": (steps("- wait 1 s + 1 deg"), "E305", 6, "+"),
    "division-by-zero": (steps("- set a = 1 deg / 0"), "E306", 6, "/"),
    "reserved-variable": (steps("- set inner = 1 deg"), "E113", 6, "inner"),
    "measure-absolute": (steps("- start imu", "- measure: step inner to 1 deg", "  axes: [x]"), "E117", 7, "inner"),
    "measure-unknown-key": (steps("- start imu", "- measure: step inner by $step", "  axis: [x]"), "E102", 8, "axis"),
    "measure-repeat-fraction": (steps("- start imu", "- measure: step inner by $step", "  axes: [x]", "  repeat: 2.5"), "E114", 9, "2.5"),
    "beyond-travel": (steps("- move middle to 95 deg", head=LIMITED + PARAMS), "E401", 6, "95 deg"),
    "beyond-travel-relative": (steps("- move middle to 89 deg", "- move middle by 2 deg", head=LIMITED + PARAMS), "E401", 7, "2 deg"),
    "below-resolution": (steps("- move inner by 0.05 arcsec"), "E402", 6, "0.05"),
    "below-resolution-param": (HEAD + "params: {step: 0.02 arcsec}\nsteps:\n  - start imu\n  - measure: step inner by $step\n    axes: [x]\n", "E402", 7, "$step"),
    "rate-too-high": (steps("- move inner to 10 deg at 100 deg/s"), "E403", 6, "100"),
    "huge-loop": (steps("- repeat: 100000000", "  steps:", "    - wait 1 s"), "E404", 6, "repeat"),
    "nested-huge-loops": (steps("- repeat: 1000", "  steps:", "    - repeat: 1000", "      steps:", "        - wait 1 s"), "E404", 6, "repeat"),
    "endless-repeat": (steps("- repeat: .inf", "  steps: [home]"), "E405", 6, ".inf"),
    "endless-wait": (steps("- wait until table.middle > 1 deg"), "E405", 6, "table.middle"),
    "wait-times-out": (steps("- wait until clock.t > 1 h timeout 10 s"), "E406", 6, "clock.t"),
    "assert-false": (steps("- move middle to 10 deg", "- assert table.middle < 5 deg"), "E407", 7, "table.middle"),
    "interlock-false": (HEAD + PARAMS + "interlocks: [\"table.middle < 45 deg\"]\nsteps:\n  - move middle to 90 deg\n  - home\n", "E409", 5, "table.middle"),
    "exceeds-bound": (steps("- start imu", "- move middle to 45 deg", "- measure: step middle by $step", "  axes: [y]"), "E410", 8, "measure"),
    "measure-without-imu": (steps("- measure: step middle by $step", "  axes: [z]"), "E413", 6, "measure"),
    "wait-too-long": (steps("- wait 1 s", "- wait 1e12 s"), "E411", 7, "wait 1e12"),
    "dwell-too-long": (steps("- start imu", "- measure: step inner by $step", "  axes: [z]", "  dwell: 1e12 s"), "E411",
                       7, "measure"),
    "rate-far-too-low": (steps("- move inner to 10 deg at 1e-300 deg/s"), "E411", 6, "move"),
    "move-overflows": (steps("- move middle to 1e308 deg * 10 * 10"), "E411", 6, "move"),
    "arithmetic-overflow": (steps("- set a = round(1e308 * 10)"), "E306", 6, "* 10"),
    "procedure-name-too-long": ("tiltlab: 1\nprocedure: " + "n" * 300 + "\nstation: ../../procedures/stations/paper.yaml\n"
                                "steps: [home]\n", "E122", 2, "nnn"),
    "lone-surrogate": (steps('- "log \\"pose \\ud800\\""'), "E002", 6, '"log'),
    "station-not-a-station-file": ("tiltlab: 1\nprocedure: bad\nstation: /proc/self/environ\nsteps: [home]\n", "E120", 3,
                                   "/proc"),
    "station-not-found": ("tiltlab: 1\nprocedure: bad\nstation: stations/nope.yaml\nsteps: [home]\n", "E120", 3, "stations/nope"),
    "very-long-line": (steps(f'- log "{LONG_TEXT} {{table.innr}}"'), "E303", 6, "table.innr"),
    "statement-too-long": (steps(f"- {VERY_LONG}"), "E116", 6, "move"),
    "nested-too-deep": (steps("- set a = " + "(" * 40 + "1" + ")" * 40, "- set b = " + "-" * 3 + "$nope"), "E301", 7, "$nope"),
}


def main() -> None:
    here = Path(__file__).parent
    for old in here.glob("*.yaml"):
        old.unlink()
    for name, (text, code, line, marker) in CASES.items():
        lines = text.split("\n")
        col = 1
        if marker is None:  # the file as a whole: its first line
            line = 0
        if marker == "$END":
            col = len(lines[line - 1]) + 1
        elif marker is not None:
            if marker not in lines[line - 1]:
                print("MARKER", name, marker, repr(lines[line - 1][:60]))
                continue
            col = lines[line - 1].index(marker) + 1
        header = f"# expect: {code} {line + 1}:{col}\n"
        (here / f"{name}.yaml").write_text(header + text, encoding="utf-8")
    # binary junk: NUL bytes on line 3, and bytes that are not UTF-8 on line 2 column 6
    (here / "binary-nul.yaml").write_bytes(b"# expect: E002 3:1\ntiltlab: 1\n\x00\x01\x02junk\n")
    (here / "binary-not-utf8.yaml").write_bytes(b"# expect: E002 2:6\nsteps\xc3\x28: \xff\xfe\n")


if __name__ == "__main__":
    main()
