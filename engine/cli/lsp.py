"""`tiltlab lsp`: the language server for procedure and station files, over stdin/stdout (docs/editors.md).

Its own module, so that pygls and lsprotocol load only for this command (tests/cli/test_import_floor.py)."""

from __future__ import annotations

import click

from tiltlab.engine.app.lsp.server import serve


@click.command(name="lsp")
def command():
    """Serve the Language Server Protocol on stdin/stdout: `tiltlab check`'s diagnostics as you type,
    hovers with the dry run's numbers, completion, go to definition and the hints' fixes."""
    serve()
