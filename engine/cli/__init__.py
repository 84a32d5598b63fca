"""tiltlab.engine.cli: the `tiltlab` command: the script's entry, the click group, one module per subcommand, the terminal's summary."""
