"""The ``lasercal`` command: a typer app with one file per command."""

from __future__ import annotations

from typing import Annotated

import typer

from lasercal import __version__
from lasercal.cli._common import Command, Group, handle_errors
from lasercal.cli.calibrate import calibrate
from lasercal.cli.compare import compare
from lasercal.cli.demo import demo
from lasercal.cli.detect import detect
from lasercal.cli.evaluate import evaluate
from lasercal.cli.navigate import navigate
from lasercal.cli.reconstruct import reconstruct
from lasercal.cli.render import render
from lasercal.cli.simulate import simulate
from lasercal.cli.world import world_app

__all__ = ["app", "main"]

app = typer.Typer(
    name="lasercal",
    cls=Group,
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
    verbose: Annotated[bool, typer.Option(
        "--verbose", "-v", metavar="", help="Also print the debug log on stderr (other "
        "libraries' warnings and log lines, which lasercal otherwise keeps off the terminal).")
    ] = False,
) -> None:
    """Calibrate a camera + line-laser rig, reconstruct obstacles, and drive a robot with it."""
    if verbose:
        import logging

        logging.basicConfig(level=logging.DEBUG, format="%(name)s: %(message)s")


for _command in (demo, calibrate, compare, detect, reconstruct, navigate, simulate, evaluate,
                 render):
    app.command(cls=Command)(handle_errors(_command))
app.add_typer(world_app)


def main() -> None:
    """Entry point of the ``lasercal`` console script.

    Usage errors (a missing argument, an option out of range) are one line on stderr with exit 2,
    like every other error, instead of typer's framed usage box.
    """
    import sys

    from lasercal.cli._common import die

    if len(sys.argv) == 1:  # a bare `lasercal`: the help, exit 0
        sys.argv.append("--help")
    try:
        code = app(standalone_mode=False)
    except typer.TyperException as err:  # typer's parsing errors; commands raise LasercalError
        ctx = getattr(err, "ctx", None)
        command = ctx.command_path if ctx is not None else "lasercal"
        message = err.format_message() if hasattr(err, "format_message") else str(err)
        try:
            die(f"{command}: {message} (see {command} --help)")
        except typer.Exit as exit_:
            code = exit_.exit_code
    except typer.Abort:
        code = 130
    sys.exit(code if isinstance(code, int) else 0)
