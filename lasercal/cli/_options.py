"""Options the commands share: the frame pipeline's, output folders', quiet and JSON output.

Each option is defined once here, help text included, so the commands cannot drift apart; the
defaults stay in each command's signature (typer takes them from there). Flags get an empty
metavar: ``--help`` shows no ``<bool>`` for them.

``--strict`` and the rule "no usable frame, no output" are here too (:func:`check_strict`,
:func:`refuse_no_frame`), for ``reconstruct`` and ``navigate`` alike.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from collections.abc import Iterator

    from lasercal.sensing.image_header import ImageLimits
    from lasercal.sensing.reconstruct import FrameInput

__all__ = ["SKIPPED_EXIT_CODE", "ColorOption", "CropOption", "ForceOption", "JsonOption",
           "MaxMegapixelsOption", "OrientationOption", "PresetOption", "QuietOption",
           "StrictOption", "TwinOffOption", "TwinOnOption", "check_strict", "frame_inputs",
           "image_limits", "refuse_no_frame", "twin_suffixes"]

#: Exit code of a ``--strict`` run that skipped frames (its outputs are written all the same).
SKIPPED_EXIT_CODE = 3

PresetOption = Annotated[str, typer.Option(
    help="Stripe detector: default, fast, paper or steger.")]
OrientationOption = Annotated[str | None, typer.Option(
    help="Stripe orientation: horizontal (a point per image column), vertical (per row) or auto "
    "(chosen per frame). Default: the preset's (horizontal for fast, else auto).")]
ColorOption = Annotated[str, typer.Option(
    help="Laser colour: red, green, blue or white (plain intensity); default red.")]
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
ForceOption = Annotated[bool, typer.Option(
    "--force", metavar="", help="Replace the output folder even if lasercal did not write it "
    "(it is not empty and has no .lasercal-run.json).")]
StrictOption = Annotated[bool, typer.Option(
    "--strict", metavar="", help=f"Exit {SKIPPED_EXIT_CODE} if any input frame was unreadable "
    "and skipped (the outputs are still written); without it such a run exits 0 and counts "
    "them in its summary.")]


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


def refuse_no_frame(n_frames: int, n_skipped: int, first_error: str | None) -> None:
    """Refuse a run in which no frame could be read: it has nothing to write.

    Parameters
    ----------
    n_frames : int
        Input frames, skipped ones included.
    n_skipped : int
        Unreadable ones among them.
    first_error : str or None
        Why the first one was skipped.

    Raises
    ------
    InputImageError
        If no frame was usable (including when the inputs hold no frame at all).
    """
    from lasercal.errors import InputImageError

    if n_frames == 0:
        raise InputImageError("no frame in the inputs (an empty or unreadable video?); nothing "
                              "written")
    if n_skipped == n_frames:
        raise InputImageError(f"no usable frame: all {n_frames} input frame(s) were unreadable "
                              f"(first: {first_error}); nothing written")


def check_strict(strict: bool, n_skipped: int, n_frames: int) -> None:
    """With ``--strict``, end a run that skipped frames with exit :data:`SKIPPED_EXIT_CODE`.

    Call it after the outputs are written and the summary printed.

    Parameters
    ----------
    strict : bool
        The ``--strict`` flag.
    n_skipped, n_frames : int
        Skipped and all input frames.
    """
    from lasercal.cli._common import die

    if strict and n_skipped:
        die(f"--strict: {n_skipped} of {n_frames} input frame(s) skipped (unreadable); the "
            "outputs were written", code=SKIPPED_EXIT_CODE)


MaxMegapixelsOption = Annotated[float, typer.Option(
    min=0.01, max=2000.0, help="Largest frame decoded, megapixels (checked from the file header "
    "before decoding; at most 20000 px a side). Raise it for genuine large images.")]


def image_limits(max_megapixels: float) -> ImageLimits:
    """The :class:`lasercal.sensing.image_header.ImageLimits` of ``--max-megapixels``.

    Parameters
    ----------
    max_megapixels : float
        The option's value.

    Returns
    -------
    ImageLimits
    """
    from lasercal.sensing.image_header import ImageLimits

    return ImageLimits(max_pixels=round(max_megapixels * 1e6))


def frame_inputs(inputs: list[str], *, twin_on: str | None, twin_off: str | None,
                 max_megapixels: float) -> Iterator[FrameInput]:
    """The frames of a command's inputs, as the shared options ask for them.

    The options are checked now (a lone ``--twin-on`` is refused before any work starts); the
    frames are read one by one as the command consumes them
    (:func:`lasercal.sensing.reconstruct.iter_frames`).

    Parameters
    ----------
    inputs : list of str
        Files, folders, globs or videos.
    twin_on, twin_off : str or None
        ``--twin-on`` and ``--twin-off``.
    max_megapixels : float
        ``--max-megapixels``.

    Returns
    -------
    iterator of FrameInput
    """
    from lasercal.sensing.reconstruct import iter_frames

    twin = twin_suffixes(twin_on, twin_off)
    return iter_frames(inputs, twin=twin, limits=image_limits(max_megapixels))
