"""What the server knows of one open file: the check of its text, by the CLI's own functions.

A procedure is loaded, its station resolved and checked exactly as `tiltlab check` does
(engine/app/check.py), so that the diagnostics are the same objects; a buffer that is the file as saved
is read from disk (the byte-level rules, E002 on a file that is not UTF-8, apply as they do on the
command line), an edited one from its text. A station file is parsed and its driver sections checked.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass, field

from tiltlab.engine.app import check as app_check
from tiltlab.engine.core.check.checker import CheckResult
from tiltlab.engine.lang.diagnostics import Diagnostic, DiagnosticError
from tiltlab.engine.lang.source_yaml import MAX_FILE_BYTES

_TOP_KEY = re.compile(r"^([A-Za-z_][\w-]*)\s*:", re.MULTILINE)


@dataclass
class Analysis:
    path: str
    text: str
    version: int | None
    kind: str  # "procedure" | "station"
    diagnostics: list[Diagnostic]
    result: CheckResult | None = None  # the check, when the file could be checked at all
    proc: object = None  # the parsed procedure (ir.Procedure), when it parsed
    station: object = None  # the station checked against (model.station.Station)
    lines: list[str] = field(default_factory=list)


def is_station_text(text: str) -> bool:
    """The parser's own rule for "this is a station file, not a procedure" (E100): top-level `table:`
    or `imu:` and no `steps:`."""
    keys = set(_TOP_KEY.findall(text))
    return "steps" not in keys and bool(keys & {"table", "imu"})


def as_saved(path: str, text: str) -> bool:
    """Whether `text` is the regular file `path` as an editor shows it (UTF-8, bad bytes replaced)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return False
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError:
        return False
    return data.decode("utf-8-sig", errors="replace") == text.removeprefix("\ufeff")


def analyse(path: str, text: str, version: int | None = None, cancelled=None) -> Analysis:
    """Check `text` as the content of `path`; CheckCancelled when `cancelled()` turns true."""
    saved = as_saved(path, text)
    lines = text.splitlines()
    if is_station_text(text):
        return _station(path, text, version, saved, lines)
    out = Analysis(path, text, version, "procedure", [], lines=lines)
    try:
        out.proc = app_check.load_source(path, None if saved else text)
        out.station = app_check.checker.resolve_station(out.proc)
        out.result = app_check.check(out.proc, out.station, cancelled=cancelled)
    except DiagnosticError as e:
        out.diagnostics = list(e.diagnostics)
        return out
    out.diagnostics = list(out.result.diagnostics)
    return out


def _station(path: str, text: str, version, saved: bool, lines) -> Analysis:
    from tiltlab.engine.model.station import load_station, parse_station

    out = Analysis(path, text, version, "station", [], lines=lines)
    try:
        out.station = load_station(path) if saved else parse_station(text, path)
    except DiagnosticError as e:
        out.diagnostics = list(e.diagnostics)
        return out
    errors = app_check.station_errors(out.station)
    out.diagnostics = list(errors.diagnostics) if errors is not None else []
    return out
