"""Command-line interface: a thin typer layer over the library (one file per command)."""
