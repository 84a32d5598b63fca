"""`--param NAME=VALUE`: a procedure parameter replaced from the command line, its value written as in
the procedure's `params:` (`step=40 arcsec`, `operator='A. N. Other'`) and read by the parser's own
rules, so that a unit missing or of the wrong kind is the same diagnostic as in the file.

The values given are kept on the procedure (`Procedure.params_given`, NAME -> the text given): the run
journals them in run_start (`params_given`), a resume applies them again to the folder's copy, and the
reports print them."""

from __future__ import annotations

from dataclasses import replace

from tiltlab.engine.lang import units as u
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError, Loc

WHERE = "--param"  # the file name of a diagnostic about a value given on the command line


def split(texts) -> dict[str, str]:
    """`["step=40 arcsec", …]` -> {"step": "40 arcsec", …}; the last of a name given twice wins."""
    given: dict[str, str] = {}
    errors = []
    for text in texts:
        name, eq, value = text.partition("=")
        if not eq or not name.strip() or not value.strip():
            errors.append(Diagnostic.at(Loc(WHERE, 1, 1), "error", "E123",
                                        f"--param {text!r}: expected NAME=VALUE",
                                        "e.g. --param 'step=40 arcsec' (the value as written in params:)"))
            continue
        given[name.strip()] = value.strip()
    if errors:
        raise DiagnosticError(errors)
    return given


def apply(proc, given: dict[str, str]):
    """`proc` with the parameters in `given` replaced; a DiagnosticError (file `--param`) for a name the
    procedure has not or a value its parameter cannot take."""
    if not given:
        return proc
    from tiltlab.engine.lang.parser import parse_param_value

    names = [p.name for p in proc.params]
    errors, new = [], {}
    for name, text in given.items():
        if name not in names:
            errors.append(Diagnostic.at(Loc(WHERE, 1, 1), "error", "E123",
                                        f"--param {name}: the procedure has no parameter {name!r}",
                                        u.suggest(name, names) or ("its parameters: " + ", ".join(names)
                                                                   if names else "it has no params:")))
            continue
        try:
            new[name] = parse_param_value(name, text, WHERE)
        except DiagnosticError as e:
            errors.extend(e.diagnostics)
    if errors:
        raise DiagnosticError(errors)
    params = tuple(replace(p, value=new[p.name].value) if p.name in new else p for p in proc.params)
    return replace(proc, params=params, params_given=tuple({**dict(proc.params_given), **given}.items()))


def given_text(given) -> str:
    """`--param step=40 arcsec --param dwell=3 s`, as the reports print it."""
    return " ".join(f"--param {k}={v}" for k, v in dict(given).items())
