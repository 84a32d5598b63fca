"""`tiltlab export RUN_DIR --format csv [-o FILE]`: a run folder's samples in another format.

A run records its samples in samples.rec (docs/run-folder.md); the CSV that runs used to write on every
scan is made here, on demand, with the same columns and formats. Standard output unless `-o` names a
file, which is written whole or not at all (FILE.tmp, then renamed).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click


def _fail(msg: str) -> None:
    click.echo(f"tiltlab export: error: {msg}", err=True)
    sys.exit(1)


@click.command(name="export", help="Write a run folder's samples as CSV (the columns of samples.csv), to stdout or -o FILE.")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--format", "fmt", default="csv", show_default=True, help="Output format: csv.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write to FILE instead of standard output.")
def command(run_dir: Path, fmt: str, output: Path | None) -> None:
    # start-up: the sample readers (numpy) load when samples are exported, not for --help
    from tiltlab.engine.record.run_folder import JOURNAL
    from tiltlab.reports.analysis.samples import SamplesError
    from tiltlab.reports.render.export import FORMATS, csv_chunks

    if fmt not in FORMATS:
        _fail(f"unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    if not (run_dir / JOURNAL).is_file():
        _fail(f"{run_dir}: not a run folder (no {JOURNAL})")
    tmp = None
    try:
        if output is None:
            out = sys.stdout.buffer
        else:
            tmp = output.with_name(output.name + ".tmp")
            out = open(tmp, "wb")
        try:
            for block in csv_chunks(run_dir):
                out.write(block)
            out.flush()
        finally:
            if output is not None:
                out.close()
        if tmp is not None:
            os.replace(tmp, output)
            tmp = None
    except BrokenPipeError:  # `tiltlab export RUN | head`: the reader stopped; say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        sys.exit(1)
    except (SamplesError, ValueError) as e:
        _fail(str(e))
    except OSError as e:
        _fail(f"{output or 'standard output'}: {e.strerror or e}")
    finally:
        if tmp is not None:
            try:
                tmp.unlink()
            except OSError:
                pass
