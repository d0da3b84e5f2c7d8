"""CLI subcommands, one module each (see ``mjembodied/cli.py``)."""
