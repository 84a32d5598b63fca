"""`tiltlab schema`: print the JSON Schema of procedure files (procedures/tiltlab.schema.json)."""

from __future__ import annotations

import click


@click.command(name="schema")
@click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Write to FILE instead of printing.")
def command(output):
    """Print the JSON Schema of procedure files, for editors (yaml-language-server)."""
    # start-up: the parser (lark) loads for the schema, not for --help
    from tiltlab.engine.lang.schema import schema_json

    text = schema_json()
    if output:
        try:
            with open(output, "w", encoding="utf-8") as f:
                f.write(text)
        except OSError as e:  # a missing folder, no permission, a full disk: a user error, not a traceback
            raise click.ClickException(f"cannot write {output}: {e.strerror or e}") from None
    else:
        click.echo(text, nl=False)
