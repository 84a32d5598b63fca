"""Gather: the diagnostics of a station's independent settings collected in one pass, so that a file
with several mistakes is told all of them at once (drivers/factory.py validate_station, and the
simulators' settings, drivers/sim/settings.py)."""

from __future__ import annotations

from typing import Callable

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.model.station import Settings


class Gather:
    """Collects the diagnostics of independent settings, so that one pass reports all of them.

    `g(fn, fallback)` returns fn() or, when it raises a DiagnosticError, records its diagnostics and
    returns `fallback` (a value that lets the remaining checks go on without errors of their own);
    `g.section(s, key)` is `s.section(key)` with an empty section as fallback; `g.done()` raises
    everything recorded as one DiagnosticError.
    """

    def __init__(self) -> None:
        self.diagnostics: list = []

    def __call__(self, fn: Callable, fallback=None):
        try:
            return fn()
        except DiagnosticError as e:
            self.diagnostics.extend(e.diagnostics)
            return fallback

    def add(self, error: DiagnosticError) -> None:
        self.diagnostics.extend(error.diagnostics)

    def section(self, s: Settings, key: str) -> Settings:
        return self(lambda: s.section(key), Settings(None, f"{s.where}.{key}", s.file, s.loc_of(key)))

    def done(self) -> None:
        if self.diagnostics:
            raise DiagnosticError(self.diagnostics)
