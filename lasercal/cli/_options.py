"""Options of the commands that run the frame pipeline (``reconstruct``, ``navigate``).

Each option is defined once here, help text included, so the commands cannot drift apart; the
defaults stay in each command's signature (typer takes them from there). Flags get an empty
metavar: ``--help`` shows no ``<bool>`` for them.
"""

from __future__ import annotations

from typing import Annotated

import typer

__all__ = ["CropOption", "JsonOption", "OrientationOption", "PresetOption", "QuietOption",
           "TwinOffOption", "TwinOnOption", "twin_suffixes"]

PresetOption = Annotated[str, typer.Option(
    help="Stripe detector: default, fast, paper or steger.")]
OrientationOption = Annotated[str | None, typer.Option(
    help="Stripe orientation: horizontal (a point per image column), vertical (per row) or auto "
    "(chosen per frame). Default: the preset's (horizontal for fast, else auto).")]
CropOption = Annotated[bool, typer.Option(
    "--crop/--no-crop", metavar="", help="Search only the image rows the rig's laser sheet can "
    "reach (below its vanishing line), or the whole frame.")]
TwinOnOption = Annotated[str | None, typer.Option(
    help="Stem suffix of laser-on frames, e.g. _on (with --twin-off: subtract the laser-off "
    "twin).")]
TwinOffOption = Annotated[str | None, typer.Option(
    help="Stem suffix of laser-off frames, e.g. _off.")]
QuietOption = Annotated[bool, typer.Option(
    "--quiet", "-q", metavar="", help="Print nothing but errors.")]
JsonOption = Annotated[bool, typer.Option("--json", metavar="", help="Print the summary as JSON.")]


def twin_suffixes(on: str | None, off: str | None) -> tuple[str, str] | None:
    """The ``(on, off)`` stem suffixes of ``--twin-on``/``--twin-off``, or None for neither.

    Parameters
    ----------
    on, off : str or None
        The two options' values.

    Returns
    -------
    (str, str) or None
        For :func:`lasercal.sensing.reconstruct.iter_frames`.

    Raises
    ------
    ConfigError
        If only one of them is given.
    """
    from lasercal.errors import ConfigError

    if on is None and off is None:
        return None
    if on is None or off is None:
        raise ConfigError("--twin-on and --twin-off: give both (for example --twin-on _on "
                          "--twin-off _off)")
    return on, off
