"""The ``lasercal`` command: a typer app with one file per command."""

from __future__ import annotations

from typing import Annotated

import typer

from lasercal import __version__
from lasercal.cli._common import handle_errors
from lasercal.cli.calibrate import calibrate
from lasercal.cli.demo import demo
from lasercal.cli.navigate import navigate
from lasercal.cli.reconstruct import reconstruct
from lasercal.cli.render import render
from lasercal.cli.simulate import simulate

__all__ = ["app", "main"]

app = typer.Typer(
    name="lasercal",
    help="One camera and one line laser as a calibrated 3-D obstacle sensor for mobile robots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"lasercal {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", metavar="", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Calibrate a camera + line-laser rig, reconstruct obstacles, and drive a robot with it."""


for _command in (demo, calibrate, reconstruct, navigate, simulate, render):
    app.command()(handle_errors(_command))


def main() -> None:
    """Entry point of the ``lasercal`` console script."""
    app()
