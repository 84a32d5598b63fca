"""`tiltlab runs` and `tiltlab history`: the run history (docs/history.md).

    tiltlab runs [--out DIR] [--db URL] [--procedure P] [--unit SN] [--station S] [--status ST]
                 [--since DATE] [--until DATE] [--limit N] [--format table|json] [--rebuild]
    tiltlab history --unit SN [--out DIR] [--db URL] [--procedure P] [--report FILE] [--format table|json]
"""

from __future__ import annotations

import json
import re
import sys
from datetime import datetime
from pathlib import Path

import click

from tiltlab.engine.record.history import (
    History,
    HistoryError,
    bracket,
    calibration_values,
    database_url,
)

DB_HELP = "The run history: a postgresql:// URL or a SQLite file (default: $TILTLAB_DB, else DIR/tiltlab.sqlite)."


def _old_runs_option(ctx, param, value):
    """`--runs DIR`, the name these commands had before `--out` (what `tiltlab run` calls the same
    folder): still read, with a warning, so that scripts keep working."""
    if value is not None:
        click.echo("warning: --runs is deprecated; use --out DIR (the name `tiltlab run` gives the runs folder)",
                   err=True)
    return value


def _runs_folder(out, old):
    return old if old is not None and out is None else (out or "runs")


def out_options(help_):
    """--out DIR (the runs folder, as on `tiltlab run`) and its hidden old name --runs."""
    def wrap(f):
        f = click.option("--runs", "old_runs_dir", hidden=True, expose_value=True, callback=_old_runs_option)(f)
        return click.option("--out", "runs_dir", metavar="DIR", help=help_ + "  [default: runs]")(f)
    return wrap


def _date(ctx, param, value):
    if value is None:
        return None
    try:
        datetime.fromisoformat(value.replace("Z", "+00:00"))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not a date (YYYY-MM-DD) or a UTC time (YYYY-MM-DDTHH:MM:SS)") from None
    return value


def _open(runs_dir, db):
    url = database_url(runs_dir, None, db)
    try:
        return History(url)
    except HistoryError as e:
        click.echo(f"error: {e}", err=True)
        sys.exit(1)


def _axes_text(rec) -> str:
    return "  ".join(f"{a.axis} {bracket(a)}" for a in rec.axes) or "—"


def _print_table(title: str, records, extra_cols=()) -> None:
    """Aligned plain columns, one line per run (never wrapped: a pipe or `grep` gets whole rows; the
    folder comes last, whole, to be copied)."""
    head = ("started (UTC)", "procedure", "station", "unit", "operator", "status",
            "resolution brackets (µg)", *(c for c, _ in extra_cols), "folder")
    rows = [head]
    for r in records:
        rows.append(((r.started_at or "")[:19].replace("T", " "), r.procedure or "", r.station or "",
                     r.unit or "", r.operator or "", r.status, _axes_text(r),
                     *(fn(r) for _, fn in extra_cols), r.run_dir))
    widths = [max(len(row[i]) for row in rows) for i in range(len(head) - 1)]
    click.echo(title)
    for row in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(row, widths)) + "  " + row[-1])


@click.command("runs")
@out_options("The runs folder (its SQLite file; --rebuild reads its run folders).")
@click.option("--db", metavar="URL", help=DB_HELP)
@click.option("--procedure", metavar="NAME", help="Only runs of this procedure.")
@click.option("--unit", metavar="SN", help="Only runs of this unit.")
@click.option("--station", metavar="NAME", help="Only runs on this station.")
@click.option("--status", type=click.Choice(["running", "completed", "aborted", "faulted", "incomplete"]), help="Only runs that ended so.")
@click.option("--since", callback=_date, metavar="DATE", help="Runs started on or after DATE (UTC).")
@click.option("--until", callback=_date, metavar="DATE", help="Runs started on or before DATE (UTC; a date covers the whole day).")
@click.option("--limit", type=click.IntRange(min=1), metavar="N", help="Only the N most recent.")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
@click.option("--rebuild", is_flag=True, help="Index every run folder under DIR again first (the folders are the record).")
def runs_command(runs_dir, old_runs_dir, db, procedure, unit, station, status, since, until, limit, fmt, rebuild):
    """List the indexed runs, oldest first, filtered."""
    runs_dir = _runs_folder(runs_dir, old_runs_dir)
    with _open(runs_dir, db) as h:
        if rebuild:
            done = h.rebuild(runs_dir)
            click.echo(f"indexed {len(done)} run folder(s) under {runs_dir}", err=True)
        records = h.runs(procedure=procedure, unit=unit, station=station, status=status, since=since,
                         until=until, limit=limit)
    if fmt == "json":
        click.echo(json.dumps([r.as_json() for r in records], indent=2))
        return
    if not records:
        click.echo("no runs match" if any((procedure, unit, station, status, since, until)) else
                   f"no runs indexed yet (tiltlab runs --rebuild --out {runs_dir} indexes existing folders)")
        return
    _print_table(f"{len(records)} run(s)", records)


@click.command("history")
@click.option("--unit", required=True, metavar="SN", help="The unit's serial number.")
@out_options("The runs folder (its SQLite file; the report's default place).")
@click.option("--db", metavar="URL", help=DB_HELP)
@click.option("--procedure", metavar="NAME", help="Only runs of this procedure.")
@click.option("--report", "report_path", type=click.Path(dir_okay=False, path_type=Path), metavar="FILE",
              help="Where to write the HTML report with the trend plots (default: DIR/history-<SN>.html).")
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True)
def history_command(unit, runs_dir, old_runs_dir, db, procedure, report_path, fmt):
    """A unit's figures across its runs: resolution brackets and calibration parameters, with trend plots."""
    # start-up: the trend report (numpy, the figures' modules) only for `tiltlab history`, not `tiltlab runs`
    from tiltlab.reports.render.trend import render_history

    runs_dir = _runs_folder(runs_dir, old_runs_dir)

    with _open(runs_dir, db) as h:
        records = h.runs(unit=unit, procedure=procedure)
    if fmt == "json":
        click.echo(json.dumps([r.as_json() for r in records], indent=2))
    elif not records:
        click.echo(f"no runs of unit {unit} are indexed")
    else:
        cal_keys = sorted({k for r in records for k in calibration_values(r.calibration)})
        extra = [("calibration", lambda r: ", ".join(f"{k} {v:.6g}" for k, v in calibration_values(r.calibration).items()) or "—")] if cal_keys else []
        _print_table(f"unit {unit}: {len(records)} run(s)", records, extra)
    if not records:
        sys.exit(1)
    path = report_path or Path(runs_dir) / f"history-{_safe(unit)}.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_history(unit, records), encoding="utf-8")
    click.echo(f"report: {path}", err=fmt == "json")


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-") or "unit"
