"""Image input shared by every command: load one file, expand inputs, pair laser on/off twins.

lasercal holds images in memory as ``(H, W, 3) uint8`` RGB; OpenCV's BGR is converted here, at
the file edge, and nowhere else. Inputs given on a command line may be image files, folders,
glob patterns or video files; :func:`iter_images` expands them in natural sorted order
(``sample2`` before ``sample10``). A laser-off twin frame lets the stripe detector subtract the
scene (:func:`lasercal.sensing.stripe.detect_stripe`); :func:`pair_twins` matches them by name.
"""

from __future__ import annotations

import glob
import os
import re
import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, InputImageError, LasercalWarning

__all__ = [
    "IMAGE_SUFFIXES",
    "TWIN_CONVENTIONS",
    "VIDEO_SUFFIXES",
    "ImageItem",
    "TwinPairs",
    "expand_inputs",
    "find_twin",
    "iter_images",
    "load_image",
    "pair_twins",
]

#: File name endings read as still images (lower case).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm")
#: File name endings read frame by frame with ``cv2.VideoCapture`` (lower case).
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg")
#: Known twin naming conventions: name -> (laser-on suffix, laser-off suffix) of the file stem.
TWIN_CONVENTIONS: dict[str, tuple[str, str]] = {
    "on_off": ("_on", "_off"),
    "b_a": ("-b", "-a"),  # sampleN-b laser on, sampleN-a off (a hobby range finder's naming)
}


@dataclass(frozen=True, eq=False)
class ImageItem:
    """One frame from :func:`iter_images`.

    Attributes
    ----------
    name : str
        What to call the frame in messages: the file path, or ``video.mp4#000012``.
    path : Path
        The file it came from (the video file for a video frame).
    frame_index : int or None
        Frame number within a video (0-based); None for a still image.
    image : (H, W, 3) uint8 array or None
        RGB pixels; None when the frame could not be read (``error`` says why).
    error : str or None
        Why the frame could not be read.
    """

    name: str
    path: Path
    frame_index: int | None
    image: NDArray[np.uint8] | None
    error: str | None = None


@dataclass(frozen=True)
class TwinPairs:
    """Result of :func:`pair_twins`.

    Attributes
    ----------
    pairs : tuple of (Path, Path)
        ``(laser_on, laser_off)`` files with the same stem apart from the suffixes, sorted.
    unpaired : tuple of Path
        Files with no twin: a laser-on (or plain) image without its off frame, or an off frame
        without its on frame. Reported, not fatal: an on image alone is still usable.
    """

    pairs: tuple[tuple[Path, Path], ...]
    unpaired: tuple[Path, ...]


def _natural_key(path: Path) -> list[object]:
    parts = re.split(r"(\d+)", str(path))
    return [int(p) if p.isdigit() else p.lower() for p in parts]


def load_image(path: str | os.PathLike[str]) -> NDArray[np.uint8]:
    """Read an image file as ``(H, W, 3) uint8`` RGB.

    Grey images are expanded to three equal channels; 16-bit images are scaled to 8 bits
    (OpenCV's ``IMREAD_COLOR``).

    Parameters
    ----------
    path : path-like
        An image file OpenCV can decode (PNG, JPEG, BMP, TIFF, ...).

    Returns
    -------
    (H, W, 3) uint8 array
        RGB, C-contiguous.

    Raises
    ------
    InputImageError
        When the file is missing, is a folder, or cannot be decoded; the message names it.
    """
    p = Path(path)
    if not p.exists():
        raise InputImageError(f"{p}: no such file; check the path")
    if p.is_dir():
        raise InputImageError(f"{p}: is a folder, expected an image file")
    data = np.fromfile(p, dtype=np.uint8)  # imdecode: non-ASCII paths work everywhere
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if bgr is None:
        raise InputImageError(
            f"{p}: cannot decode as an image (empty, truncated or not an image format OpenCV "
            "reads); replace or remove the file")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def expand_inputs(inputs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Expand files, folders and glob patterns into a list of image and video files.

    A folder contributes its image and video files (not recursively); a pattern with ``*``,
    ``?`` or ``[`` that is not itself an existing path is globbed (``**`` recurses). Each
    argument's files are naturally sorted; the arguments keep their order; duplicates are
    dropped.

    Parameters
    ----------
    inputs : path-like or iterable of path-likes

    Returns
    -------
    list of Path

    Raises
    ------
    InputImageError
        When an argument matches nothing (names the argument).
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out: list[Path] = []
    seen: set[Path] = set()
    wanted = IMAGE_SUFFIXES + VIDEO_SUFFIXES
    for arg in inputs:
        p = Path(arg)
        if p.is_dir():
            found = [q for q in p.iterdir() if q.is_file() and q.suffix.lower() in wanted]
        elif p.exists():
            found = [p]
        elif any(ch in str(arg) for ch in "*?["):
            found = [Path(q) for q in glob.glob(str(arg), recursive=True)]
            found = [q for q in found if q.is_file() and q.suffix.lower() in wanted]
        else:
            raise InputImageError(f"{arg}: no such file or folder; check the path")
        if not found:
            raise InputImageError(
                f"{arg}: no image or video files found (looked for {', '.join(wanted)})")
        for q in sorted(found, key=_natural_key):
            if q not in seen:
                seen.add(q)
                out.append(q)
    return out


def _iter_video(path: Path, on_error: str) -> Iterator[ImageItem]:
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            yield _failed(path, str(path), None, f"{path}: cannot open as a video", on_error)
            return
        i = 0
        while True:
            ok, bgr = cap.read()
            if not ok or bgr is None:
                break
            rgb = np.ascontiguousarray(bgr[:, :, ::-1], dtype=np.uint8)
            yield ImageItem(f"{path}#{i:06d}", path, i, rgb)
            i += 1
        if i == 0:
            yield _failed(path, str(path), None, f"{path}: video has no readable frame",
                          on_error)
    finally:
        cap.release()


def _failed(path: Path, name: str, index: int | None, msg: str, on_error: str) -> ImageItem:
    if on_error == "raise":
        raise InputImageError(msg)
    warnings.warn(f"{msg}; skipped", LasercalWarning, stacklevel=3)
    return ImageItem(name, path, index, None, msg)


def iter_images(
    inputs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    *,
    on_error: Literal["warn", "raise"] = "warn",
) -> Iterator[ImageItem]:
    """Yield every frame of the inputs (files, folders, globs, video files) in sorted order.

    Images are decoded lazily, one at a time, so a long folder or video never sits in memory.

    Parameters
    ----------
    inputs : path-like or iterable of path-likes
        See :func:`expand_inputs`.
    on_error : {"warn", "raise"}
        An unreadable frame: ``"warn"`` issues a :class:`LasercalWarning` naming it and yields an
        :class:`ImageItem` with ``image=None`` and ``error`` set (so the caller can count it);
        ``"raise"`` raises :class:`InputImageError`.

    Yields
    ------
    ImageItem

    Raises
    ------
    InputImageError
        When an argument matches nothing (always), or a frame is unreadable with
        ``on_error="raise"``.
    """
    if on_error not in ("warn", "raise"):
        raise ConfigError(f"on_error: expected 'warn' or 'raise', got {on_error!r}")
    for path in expand_inputs(inputs):
        if path.suffix.lower() in VIDEO_SUFFIXES:
            yield from _iter_video(path, on_error)
            continue
        try:
            image = load_image(path)
        except InputImageError as err:
            yield _failed(path, str(path), None, str(err), on_error)
            continue
        yield ImageItem(str(path), path, None, image)


def _convention(on: str | None, off: str | None) -> tuple[str, str]:
    if on is None or off is None:
        raise ConfigError("on, off: give both suffixes (for example on='_on', off='_off')")
    if not on or not off or on == off:
        raise ConfigError(f"on, off: expected two different non-empty suffixes, got {on!r}, "
                          f"{off!r}")
    return on, off


def find_twin(
    path: str | os.PathLike[str],
    convention: tuple[str, str] = ("_on", "_off"),
) -> Path | None:
    """Return the laser-off twin of a laser-on file if it exists on disk, else None.

    Parameters
    ----------
    path : path-like
        A laser-on image whose stem ends with ``convention[0]``.
    convention : (str, str)
        ``(on_suffix, off_suffix)`` of the file stem, e.g. ``("_on", "_off")`` or
        ``("-b", "-a")``; see :data:`TWIN_CONVENTIONS`.

    Returns
    -------
    Path or None
        The twin (same folder, same extension, any case of it), or None.
    """
    on, off = _convention(*convention)
    p = Path(path)
    if not p.stem.endswith(on):
        return None
    stem = p.stem[: len(p.stem) - len(on)] + off
    cand = p.with_name(stem + p.suffix)
    if cand.exists():
        return cand
    for q in sorted(p.parent.glob(glob.escape(stem) + ".*"), key=_natural_key):
        if q.suffix.lower() in IMAGE_SUFFIXES:
            return q
    return None


def pair_twins(
    paths: Sequence[str | os.PathLike[str]],
    *,
    on: str = "_on",
    off: str = "_off",
) -> TwinPairs:
    """Match laser-on and laser-off frames by name: ``NAME<on>.ext`` with ``NAME<off>.ext``.

    Matching uses the folder and the stem without the suffix (the extension may differ).
    A missing twin is reported in ``unpaired``, never an error.

    Parameters
    ----------
    paths : sequence of path-likes
        Files (use :func:`expand_inputs` first for folders and globs).
    on, off : str
        Stem suffixes of the laser-on and laser-off frames: ``"_on"``, ``"_off"`` by default;
        ``on="-b", off="-a"`` for ``sampleN-b`` / ``sampleN-a`` pairs
        (see :data:`TWIN_CONVENTIONS`).

    Returns
    -------
    TwinPairs

    Raises
    ------
    ValueError
        When the suffixes are empty or equal, or a key has two laser-on (or two laser-off) files.

    Examples
    --------
    >>> r = pair_twins(["a/s1-b.jpg", "a/s1-a.jpg", "a/s2-b.jpg"], on="-b", off="-a")
    >>> [(p[0].name, p[1].name) for p in r.pairs], [p.name for p in r.unpaired]
    ([('s1-b.jpg', 's1-a.jpg')], ['s2-b.jpg'])
    """
    on, off = _convention(on, off)
    ons: dict[tuple[Path, str], Path] = {}
    offs: dict[tuple[Path, str], Path] = {}
    plain: list[Path] = []
    for raw in paths:
        p = Path(raw)
        # the longer suffix first, so "_off" is not read as "_o" + "ff" when one ends the other
        for suffix, table in sorted(((on, ons), (off, offs)), key=lambda t: -len(t[0])):
            if p.stem.endswith(suffix):
                key = (p.parent, p.stem[: len(p.stem) - len(suffix)])
                if key in table:
                    raise ConfigError(f"paths: {table[key]} and {p} are both {suffix!r} frames of "
                                     f"{key[1]!r}; keep one")
                table[key] = p
                break
        else:
            plain.append(p)
    pairs = [(ons[k], offs[k]) for k in ons if k in offs]
    unpaired = plain + [ons[k] for k in ons if k not in offs] + [offs[k] for k in offs
                                                                  if k not in ons]
    return TwinPairs(
        pairs=tuple(sorted(pairs, key=lambda t: _natural_key(t[0]))),
        unpaired=tuple(sorted(unpaired, key=_natural_key)),
    )
