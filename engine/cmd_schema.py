"""`tiltlab schema`: print the JSON Schema of procedure files (procedures/tiltlab.schema.json)."""

from __future__ import annotations

import click


@click.command(name="schema")
@click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Write to FILE instead of printing.")
def command(output):
    """Print the JSON Schema of procedure files, for editors (yaml-language-server)."""
    from .schema import schema_json

    text = schema_json()
    if output:
        with open(output, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        click.echo(text, nl=False)
