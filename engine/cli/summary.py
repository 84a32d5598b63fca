"""The closing summary of `tiltlab run` and `tiltlab resume`, and the exit status it announces.

What an operator reads at the end of a run: a box (status, times, samples, the checks, one line per
measured axis with its resolution bracket or why there is none, the exit status and why), then the
measurements in µg. The per-axis lines are the report's (reports/analysis/axis_line.py, from result.json), so
the terminal and the report cannot disagree.
"""

from __future__ import annotations

from tiltlab.engine.core.run.executor import measurement_has_data
from tiltlab.engine.core.run.scan_timing import summary_text
from tiltlab.engine.model.criteria import window_has_data
from tiltlab.reports.analysis import difference

EXIT_OK, EXIT_BAD = 0, 1
NOT_JUDGED = "not judged"


def failed_checks(checks: list[dict]) -> tuple[list[dict], list[dict]]:
    """(failed expects, failed asserts) of a run."""
    expects = [c for c in checks if not c.get("hard") and not c.get("passed")]
    asserts = [c for c in checks if c.get("hard") and not c.get("passed")]
    return expects, asserts


def exit_code(result) -> tuple[int, str]:
    """(exit status, why) of a finished run: 1 when it did not complete or any expect or assert
    failed (a script must not miss a failed expect), else 0."""
    expects, asserts = failed_checks(result.checks)
    why = []
    if result.status != "completed":
        why.append(f"the run {result.status}")
    if expects:
        why.append(f"{len(expects)} expect{'s' if len(expects) > 1 else ''} failed")
    if asserts:
        why.append(f"{len(asserts)} assert{'s' if len(asserts) > 1 else ''} failed")
    if why:
        return EXIT_BAD, "; ".join(why)
    return EXIT_OK, "completed, every check held" if result.checks else "completed"


def checks_rows(checks: list[dict]) -> list[tuple[str, str]]:
    """Summary rows for the `expect` clauses: how many failed, with their lines (a failed expect does
    not stop the run, so the box is where it must not be missed)."""
    expects = [c for c in checks if not c["hard"]]
    if not expects:
        return []
    failed = [c for c in expects if not c["passed"]]
    if not failed:
        return [("expects", f"all {len(expects)} passed")]
    where = "; ".join(f"line {c['line']}: {c['message'] or c['text']}" for c in failed[:3])
    more = f"; … {len(failed) - 3} more" if len(failed) > 3 else ""
    return [("expects failed", f"{len(failed)} of {len(expects)} ({where}{more})")]


def at_word(text: str, limit: int = 160) -> str:
    """`text` on one line, cut at the last word boundary before `limit` characters with "…" (a cut
    mid-word, "about -co", reads as a different statement); the table wraps the rest at words."""
    s = " ".join(str(text).split())
    if len(s) <= limit:
        return s
    cut = s.rfind(" ", 0, limit)
    return (s[:cut] if cut > 0 else s[:limit]).rstrip() + " …"


def verdicts_by_id(report: dict | None) -> dict[int, dict[str, str]]:
    """result.json's verdict per measurement id and measured axis ({} without a report)."""
    if not report:
        return {}
    return {int(m["id"]): dict(m.get("verdict") or {}) for m in report.get("measurements") or []}


def coverage_text(rec: dict) -> str:
    """`after window has 50 of 101 samples`, for the windows of a measurement record that fail the
    coverage rule (engine/model/criteria.py)."""
    wn, wm = rec.get("window_n") or {}, rec.get("window_missing") or {}
    short = [p for p in ("before", "after", "back")
             if p in wn and p in wm and not window_has_data(int(wn[p]), int(wm[p]))]
    return ", ".join(f"{p} window has {wn[p]} of {wn[p] + wm[p]} samples" for p in short)


def print_summary(result, console, proc) -> None:
    # start-up: rich and the report's analysis only where a summary is printed (not `tiltlab test`)
    from rich.markup import escape
    from rich.table import Table

    from tiltlab.reports.analysis.axis_line import axis_lines

    status_style = {"completed": "green", "aborted": "yellow", "faulted": "red"}.get(result.status, "")
    if result.status != "completed":  # said first, before any figure: these are a partial run's
        console.print(f"the run did not complete ({result.status}): {result.reason}; the figures below are "
                      f"of the measurements finished before it stopped", markup=False, highlight=False, soft_wrap=True)
    report = getattr(result, "report", None)
    verdict = next((ln for ln in (report or {}).get("summary", []) if ln.startswith("spec: ")), None)
    if verdict:  # the specification's verdict, before any figure
        console.print(verdict, markup=False, highlight=False, soft_wrap=True)
    t = Table(title=f"{proc.name}: [{status_style}]{result.status}[/]", show_header=False)
    t.add_row("reason", escape(result.reason))  # a reason quoting "[x, y]" is text, not markup
    t.add_row("station time", f"{result.station_time_s:.1f} s")
    t.add_row("wall time", f"{result.wall_s:.2f} s")
    t.add_row("samples", str(result.samples))
    t.add_row("scans / overruns", f"{result.scans} / {result.overruns}")
    if getattr(result, "scan_timing", None):  # real time: the scheduler apart from the round trips
        t.add_row("scan timing", summary_text(result.scan_timing))
    t.add_row("last completed step", f"{result.last_completed_step} of {len(proc.steps)}")
    for label, text in checks_rows(result.checks):
        t.add_row(label, f"[red]{escape(text)}[/]" if label == "expects failed" else text)
    if result.safe_state_ok is not None:
        t.add_row("safe state", "ok" if result.safe_state_ok else "FAILED")
    for err in result.record_errors:
        t.add_row("NOT RECORDED", escape(err))
    for kept in getattr(result, "record_kept", ()):  # read back from the disk: exactly what is there
        t.add_row("KEPT", escape(kept))
    code, why = exit_code(result)
    t.add_row("exit status", f"{code} ({escape(why)})" if code == EXIT_OK else f"[red]{code} ({escape(why)})[/]")
    console.print(t)
    # the result per axis, each on a line of its own under the box (a table cell would wrap it)
    lines = axis_lines(report) if report else []
    if lines:
        console.print("result per axis:", markup=False, highlight=False)
        for line in lines:
            console.print(line, markup=False, highlight=False, soft_wrap=True)
    said = (report or {}).get("summary") or []
    for title, prefix in (("calibration:", "Calibration"), ("noise per axis:", "Noise of the ")):
        figures = [ln for ln in said if ln.startswith(prefix)]  # the report's own lines, so both agree
        if figures:
            console.print(title, markup=False, highlight=False)
            for line in figures:
                console.print(line, markup=False, highlight=False, soft_wrap=True)
    if not result.measurements:
        return
    verdicts = verdicts_by_id(report)
    # The names are result.json's: "difference" is difference_g there (after − before, or its back
    # design's weighted form: reports/analysis/difference.py), and what it misses the model by is the
    # "error". An axis the measure does not name is shown, not judged.
    m = Table(title="measurements (µg)")
    for col in ("#", "step", "rep", "axis", "expected", difference.label(result.measurements),
                "error (difference − expected)", "verdict"):
        m.add_column(col, justify="left" if col == "verdict" else "right")
    empty, unjudged = [], False
    for rec in result.measurements:
        has_data = measurement_has_data(rec)
        if not has_data:
            empty.append(rec)
        for a in ("x", "y", "z"):
            e, o = rec["expected_g"][a] * 1e6, rec["observed_g"][a] * 1e6
            measured = a in rec["axes"]
            unjudged |= not measured
            if not has_data:
                cells = ("[yellow]no data[/]", "[yellow]no data[/]")
            elif measured:
                cells = (f"{o:+.4f}", f"{o - e:+.4f}")
            else:
                cells = (f"[dim]{o:+.4f}[/]", "[dim]—[/]")
            verdict = verdicts.get(int(rec["id"]), {}).get(a, "—") if measured else f"[dim]{NOT_JUDGED}[/]"
            m.add_row(str(rec["id"]), str(rec["step"]), str(rec["repeat"]), a, f"{e:+.4f}", *cells, verdict)
    console.print(m)
    if unjudged:
        console.print(f"{NOT_JUDGED}: an axis the measure does not name (its axes:); its change is shown "
                      "for information only", markup=False, highlight=False)
    for gone in (report or {}).get("superseded_measurements") or []:  # why the numbers skip
        console.print(gone["note"], markup=False, highlight=False, soft_wrap=True)
    for rec in empty:
        console.print(f"no data in measurement {rec['id']}: {coverage_text(rec)} (fewer than half)",
                      markup=False, highlight=False)


__all__ = ["print_summary", "coverage_text", "at_word", "exit_code", "checks_rows", "failed_checks", "EXIT_OK", "EXIT_BAD", "NOT_JUDGED"]
