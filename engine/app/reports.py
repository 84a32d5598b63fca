"""A run folder's reports (result.json, report.md, report.html), written from the application layer:
`tiltlab report` (`report`), and at the end of a run or a resume (`write_reports`).

Nothing here prints: a folder the reports cannot read is a ReportError, and reports that could not be
written after a run are a ReportsNotWritten that the CLI says (engine/cli/run.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tiltlab.engine.lang.diagnostics import DiagnosticError
from tiltlab.engine.record.run_folder import REPORTS, samples_path
from tiltlab.reports.analysis.journal import RunFolderError
from tiltlab.reports.analysis.samples import SamplesError
from tiltlab.reports.render.write import write_all


class ReportError(Exception):
    """A run folder the reports cannot read (not a run's, or samples that cannot be read)."""


@dataclass(frozen=True)
class ReportsNotWritten:
    """Why a run's reports were not written: the diagnostics of a file they could not read, or one
    warning line that says what is on disk and how to retry."""

    diagnostics: tuple = ()
    warning: str | None = None


def report(run_dir, *, operator=None, plots=None) -> dict:
    """`tiltlab report`: (re)write result.json, report.md and report.html of a run folder; returns the
    result dict. ReportError for a folder the reports cannot read."""
    try:
        return write_all(run_dir, operator=operator, plots=plots)
    except (RunFolderError, SamplesError) as e:
        raise ReportError(str(e)) from None


def write_reports(run_dir: Path, operator=None, record_errors=(), on_result=None):
    """(result dict, None), or (None, ReportsNotWritten) when the reports cannot be written: the raw
    record is on disk and `tiltlab report RUN_DIR` can retry. `record_errors` are the run's writes that
    failed (RunResult.record_errors); `on_result(result)` is called between report.md and report.html
    (reports.write_all)."""
    try:
        return write_all(run_dir, operator=operator, on_result=on_result), None
    except DiagnosticError as e:
        return None, ReportsNotWritten(diagnostics=tuple(e.diagnostics))
    except Exception as e:  # whatever failed in the reports, the run and its record stand
        kept = [n for n in REPORTS if (Path(run_dir) / n).is_file()]
        record = (f"the run's record (journal.jsonl, {samples_path(run_dir).name}) is complete" if not record_errors else
                  "the run's record is NOT complete (see NOT RECORDED)")
        return None, ReportsNotWritten(warning=(
            f"warning: the reports could not be written ({type(e).__name__}: {e}); {record}; "
            + (f"left from before: {', '.join(kept)}; " if kept else "no report files; ")
            + f"retry with `tiltlab report {run_dir}`"))
