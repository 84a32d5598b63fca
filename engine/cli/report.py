"""`tiltlab report RUN_DIR`: regenerate a run folder's result.json, report.md and report.html.

Works on any run folder, also one whose run aborted, faulted or was killed (the report says so and
covers what was measured before the end). `--format` picks what to print on stdout besides writing the
files: `json` prints result.json, `md` the Markdown report, `html` (default) only the path.
"""

from __future__ import annotations

import sys
import webbrowser
from pathlib import Path

import click

from tiltlab.engine.base import strict_json as jsonout


@click.command(name="report", help="Regenerate the reports of a run folder (result.json, report.md, report.html).")
@click.argument("run_dir", type=click.Path(file_okay=True, dir_okay=True, path_type=Path))
@click.option("--format", "fmt", type=click.Choice(["html", "md", "json"]), default="html", show_default=True,
              help="What to print: the report's path (html), the Markdown report, or result.json.")
@click.option("--open", "open_", is_flag=True, help="Open report.html in the default browser.")
@click.option("--operator", default=None, help="Operator's name for the header (default: the run's, else $TILTLAB_OPERATOR, else $USER).")
@click.option("--no-plots", is_flag=True, help="Leave the figures out of report.html (faster).")
def command(run_dir: Path, fmt: str, open_: bool, operator: str | None, no_plots: bool) -> None:
    # start-up: the reports' modules (numpy) load when a report is made, not for --help
    from tiltlab.engine.app.reports import ReportError, report

    try:
        result = report(run_dir, operator=operator, plots=False if no_plots else None)
    except ReportError as e:
        click.echo(f"tiltlab report: error: {e}", err=True)
        sys.exit(1)
    except (OSError, ValueError) as e:
        click.echo(f"tiltlab report: error: {run_dir}: cannot make the report: {e}", err=True)
        sys.exit(1)
    html_path = Path(run_dir) / "report.html"
    if fmt == "json":
        click.echo(jsonout.dumps(result, indent=2))
    elif fmt == "md":
        click.echo((Path(run_dir) / "report.md").read_text(encoding="utf-8"))
    else:
        click.echo(str(html_path))
    if result["status"] != "completed":
        click.echo(f"note: the run's status is {result['status']}; the report covers what was measured before the end",
                   err=True)
    if open_:
        try:
            opened = webbrowser.open(html_path.resolve().as_uri())
        except Exception:  # webbrowser.Error, or a browser command that cannot start
            opened = False
        if not opened:
            click.echo(f"tiltlab report: could not open a browser here (none found, or it failed to start); "
                       f"open {html_path.resolve()} yourself", err=True)
