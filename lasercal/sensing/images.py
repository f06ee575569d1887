"""Image input shared by every command: load one file, expand inputs, pair laser on/off twins.

lasercal holds images in memory as ``(H, W, 3) uint8`` RGB; OpenCV's BGR is converted here, at
the file edge, and nowhere else. Inputs given on a command line may be image files, folders,
glob patterns or video files; :func:`iter_images` expands them in natural sorted order
(``sample2`` before ``sample10``). A laser-off twin frame lets the stripe detector subtract the
scene (:func:`lasercal.sensing.stripe.detect_stripe`); :func:`pair_twins` matches them by name,
and :func:`plan_images` decides, before any pixel is read, which files are frames and which
twin convention applies (by default the one of :data:`TWIN_CONVENTIONS` that pairs files),
naming what pairs with nothing.

Inputs are checked before they cost memory: an image's size is read from its file header and a
video's from its container, and anything above the limits (:mod:`lasercal.sensing.image_header`: 50
megapixels, 20000 px a side by default) is refused before a pixel is decoded. Each file is used
once, whichever folders and globs name it, and a symlink loop under a ``**`` glob is reported, not
followed. OpenCV's and ffmpeg's own messages on stderr are kept off the terminal while lasercal
reads files in the main thread; they go to this module's logger at debug level.

:func:`prefetch` decodes ahead on a thread (``cv2.imdecode`` and ``VideoCapture.read`` release
the GIL), so a command's decoding overlaps its processing. ffmpeg's and OpenCV's own logs stay
silent there too, but a codec that prints with ``fprintf(stderr)`` (libpng on a corrupt file)
reaches the terminal beside lasercal's warning: file descriptor 2 belongs to the whole process
and is redirected in the main thread only.
"""

from __future__ import annotations

import glob
import logging
import os
import queue
import re
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Literal, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, InputImageError, LasercalWarning
from lasercal.sensing.image_header import ImageLimits, image_header_size

__all__ = [
    "IMAGE_SUFFIXES",
    "TWIN_CONVENTIONS",
    "VIDEO_SUFFIXES",
    "ImageItem",
    "ImagePlan",
    "TwinPairs",
    "expand_inputs",
    "find_twin",
    "iter_images",
    "load_image",
    "pair_twins",
    "plan_images",
    "prefetch",
    "video_frame_rate",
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

_log = logging.getLogger(__name__)
_T = TypeVar("_T")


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
    off : (H, W, 3) uint8 array or None
        The laser-off twin, when :func:`iter_images` pairs twins and this frame has one.
    """

    name: str
    path: Path
    frame_index: int | None
    image: NDArray[np.uint8] | None
    error: str | None = None
    off: NDArray[np.uint8] | None = None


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


@dataclass(frozen=True)
class ImagePlan:
    """What :func:`iter_images` reads: the frames, and how laser-on/off twins were paired.

    Attributes
    ----------
    frames : tuple of (Path, Path or None)
        The files read as frames, in input order (a still image or a video), each with the
        laser-off twin subtracted from it, or None.
    convention : (str, str) or None
        The ``(on, off)`` stem suffixes used; None: no pairing (turned off, or no known
        convention pairs a file).
    mode : {"auto", "given", "off"}
        How the convention was chosen: among :data:`TWIN_CONVENTIONS`, given as suffixes, or
        pairing turned off.
    pairs : tuple of (Path, Path)
        ``(laser_on, laser_off)`` files, sorted.
    unpaired : tuple of Path
        Files read as laser frames without a twin under ``convention`` (plain images, laser-on
        images whose off frame is missing, videos), in input order; empty without a convention.
    skipped : tuple of Path
        Laser-off frames whose laser-on frame is missing: not read, sorted.
    """

    frames: tuple[tuple[Path, Path | None], ...]
    convention: tuple[str, str] | None = None
    mode: Literal["auto", "given", "off"] = "off"
    pairs: tuple[tuple[Path, Path], ...] = ()
    unpaired: tuple[Path, ...] = ()
    skipped: tuple[Path, ...] = ()

    def twin_summary(self) -> dict[str, Any]:
        """JSON-able account of the pairing, for a command's summary (``"twins"``)."""
        return {"convention": None if self.convention is None else "/".join(self.convention),
                "mode": self.mode, "pairs": len(self.pairs),
                "unpaired": [str(p) for p in self.unpaired],
                "skipped": [str(p) for p in self.skipped]}

    def describe(self) -> str:
        """The pairing in a few words, e.g. ``_on/_off (auto): 3 pairs, 1 unpaired``."""
        if self.convention is None:
            return "off" if self.mode == "off" else "none (no known convention pairs files)"
        n = len(self.pairs)
        parts = [f"{'/'.join(self.convention)} ({self.mode}): {n} pair{'' if n == 1 else 's'}"]
        if self.unpaired:
            parts.append(f"{len(self.unpaired)} unpaired")
        if self.skipped:
            parts.append(f"{len(self.skipped)} laser-off skipped")
        return ", ".join(parts)


def _natural_key(path: Path) -> list[object]:
    parts = re.split(r"(\d+)", str(path))
    return [int(p) if p.isdigit() else p.lower() for p in parts]


@contextmanager
def _quiet_opencv(sink: IO[bytes] | None = None) -> Iterator[None]:
    """Keep OpenCV's, ffmpeg's and the codecs' own messages off stderr; log them at debug level.

    ffmpeg reads ``OPENCV_FFMPEG_LOGLEVEL`` when the first capture opens (``-8``: quiet; a value
    the user set is kept); OpenCV's logger is silenced for the call. libpng, libtiff and OpenCV's
    own AVI reader print with ``fprintf(stderr)``, which only a redirect of file descriptor 2
    catches: that is done in the main thread only, since fd 2 belongs to the whole process and
    two threads swapping it could leave it pointing at a closed file. ``sink``: an open temporary
    file to catch it in, reused across the frames of a video (a new one costs about 30 us).
    """
    import cv2.utils.logging as cv_logging

    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    level = cv_logging.getLogLevel()
    cv_logging.setLogLevel(cv_logging.LOG_LEVEL_SILENT)
    try:
        if threading.current_thread() is threading.main_thread():
            with _stderr_to_debug_log(sink):
                yield
        else:
            yield
    finally:
        cv_logging.setLogLevel(level)


@contextmanager
def _stderr_to_debug_log(sink: IO[bytes] | None = None) -> Iterator[None]:
    """Point file descriptor 2 at a temporary file; log what was written there at debug level."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all: nothing to keep clean
        saved = -1
    if saved < 0:
        yield
        return
    with ExitStack() as stack:
        if sink is None:
            sink = stack.enter_context(tempfile.TemporaryFile())
        sink.seek(0)
        sink.truncate()
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            said = sink.read().decode("utf-8", "replace").strip()
            if said:
                _log.debug("OpenCV/ffmpeg said: %s", said)


def load_image(path: str | os.PathLike[str], *,
               limits: ImageLimits | None = None) -> NDArray[np.uint8]:
    """Read an image file as ``(H, W, 3) uint8`` RGB, its size checked before decoding.

    Grey images are expanded to three equal channels; 16-bit images are scaled to 8 bits (OpenCV's
    ``IMREAD_COLOR``). The size comes from the header
    (:func:`lasercal.sensing.image_header.image_header_size`); a format without a known header is
    decoded by OpenCV (whose own limit is 2**30 pixels) and checked afterwards.

    Parameters
    ----------
    path : path-like
        An image file OpenCV can decode (PNG, JPEG, BMP, TIFF, ...).
    limits : ImageLimits, optional
        Largest size decoded; default :class:`ImageLimits` ``()`` (50 Mpx, 20000 px a side).

    Returns
    -------
    (H, W, 3) uint8 array
        RGB, C-contiguous.

    Raises
    ------
    InputImageError
        When the file is missing, is a folder, is larger than ``limits``, has a corrupt header
        or cannot be decoded; the message names it.
    """
    p = Path(path)
    limits = ImageLimits() if limits is None else limits
    if not p.exists():
        raise InputImageError(f"{p}: no such file; check the path")
    if p.is_dir():
        raise InputImageError(f"{p}: is a folder, expected an image file")
    data = np.fromfile(p, dtype=np.uint8)  # imdecode: non-ASCII paths work everywhere
    try:
        size = image_header_size(data.tobytes())
    except InputImageError as err:
        raise InputImageError(f"{p}: {err}; replace or remove the file") from None
    if size is not None:
        limits.check(str(p), *size)
    bgr = _decode(p, data)
    limits.check(str(p), bgr.shape[1], bgr.shape[0])
    return _rgb(bgr)


def _rgb(bgr: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """OpenCV's BGR as a new C-contiguous RGB array (cvtColor: about 30x faster than slicing)."""
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def _decode(p: Path, data: NDArray[np.uint8]) -> NDArray[np.uint8]:
    try:
        with _quiet_opencv():
            bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    except cv2.error as err:  # OpenCV refuses sizes above its own CV_IO_MAX_IMAGE_PIXELS
        raise InputImageError(f"{p}: OpenCV refused to decode it "
                              f"({str(err).strip().splitlines()[-1]})") from None
    if bgr is None:
        raise InputImageError(
            f"{p}: cannot decode as an image (empty, truncated or not an image format OpenCV "
            "reads); replace or remove the file")
    return np.asarray(bgr, dtype=np.uint8)


def _has_magic(text: str) -> bool:
    return any(ch in text for ch in "*?[")


def _walk_dirs(base: Path, loops: list[str]) -> Iterator[Path]:
    """``base`` and every folder below it, following symlinks but each real folder once.

    A symlink to one of its own ancestors (a loop) is recorded in ``loops`` as ``link -> target``;
    another link to a folder already walked is skipped silently (its files are already in).
    Hidden folders are skipped, as ``glob`` does for ``**``.
    """
    seen = {os.path.realpath(base)}
    for top, dirs, _ in os.walk(base, followlinks=True):
        real_top = os.path.realpath(top)
        keep = []
        for d in sorted(dirs):
            real = os.path.realpath(os.path.join(top, d))
            if d.startswith("."):
                continue
            if real in seen:
                if real == real_top or real_top.startswith(real + os.sep):
                    loops.append(f"{os.path.join(top, d)} -> {real}")
                continue
            seen.add(real)
            keep.append(d)
        dirs[:] = keep
        yield Path(top)


def _glob(pattern: str, loops: list[str]) -> list[Path]:
    """``glob.glob(pattern, recursive=True)``, except that ``**`` never walks a symlink loop."""
    parts = Path(pattern).parts
    if "**" not in parts:
        return [Path(q) for q in glob.glob(pattern)]
    i = parts.index("**")
    head = str(Path(*parts[:i])) if i else "."
    rest = str(Path(*parts[i + 1:])) if i + 1 < len(parts) else "*"
    bases = [Path(q) for q in glob.glob(head)] if _has_magic(head) else [Path(head)]
    out: list[Path] = []
    for base in (b for b in bases if b.is_dir()):
        for d in _walk_dirs(base, loops):
            out += _glob(os.path.join(glob.escape(str(d)), rest), loops)
    return out


def _expand_one(arg: str | os.PathLike[str], wanted: tuple[str, ...]) -> list[Path]:
    p = Path(arg)
    loops: list[str] = []
    if p.is_dir():
        found = [q for q in p.iterdir() if q.is_file() and q.suffix.lower() in wanted]
    elif p.exists():
        found = [p]
    elif _has_magic(str(arg)):
        found = [q for q in _glob(str(arg), loops) if q.is_file() and q.suffix.lower() in wanted]
    else:
        raise InputImageError(f"{arg}: no such file or folder; check the path")
    if loops:
        warnings.warn(f"{arg}: symlink loop {loops[0]} not followed"
                      + (f" ({len(loops)} loops)" if len(loops) > 1 else ""),
                      LasercalWarning, stacklevel=3)
    if not found:
        raise InputImageError(
            f"{arg}: no image or video files found (looked for {', '.join(wanted)})")
    return sorted(found, key=_natural_key)


def expand_inputs(inputs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Expand files, folders and glob patterns into a list of image and video files.

    A folder contributes its image and video files (not recursively); a pattern with ``*``,
    ``?`` or ``[`` that is not itself an existing path is globbed (``**`` recurses, following
    symlinks to folders but never round a loop: a loop is named in a :class:`LasercalWarning`).
    Each argument's files are naturally sorted; the arguments keep their order. A file reached
    twice (the same real path, through two arguments or two links) is used once, where it first
    appears, and one :class:`LasercalWarning` gives the count.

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
    first: dict[str, Path] = {}
    twice: list[tuple[Path, Path]] = []
    for arg in inputs:
        for q in _expand_one(arg, IMAGE_SUFFIXES + VIDEO_SUFFIXES):
            real = os.path.realpath(q)
            if real in first:
                twice.append((first[real], q))
                continue
            first[real] = q
            out.append(q)
    if twice:
        kept, again = twice[0]
        also = "" if again == kept else f", again as {again}"
        warnings.warn(f"inputs: {len(twice)} file(s) given more than once (e.g. {kept}{also}); "
                      "each is used once", LasercalWarning, stacklevel=2)
    return out


def video_frame_rate(path: str | os.PathLike[str]) -> float | None:
    """The frame rate a video's container gives, Hz (None: it cannot be opened or gives none).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    float or None
    """
    with _quiet_opencv():
        cap = cv2.VideoCapture(str(path))
    try:
        rate = float(cap.get(cv2.CAP_PROP_FPS)) if cap.isOpened() else 0.0
    finally:
        cap.release()
    return rate if np.isfinite(rate) and 0.1 <= rate <= 10_000 else None


def _iter_video(path: Path, on_error: str, limits: ImageLimits) -> Iterator[ImageItem]:
    with _quiet_opencv():
        cap = cv2.VideoCapture(str(path))
    stack = ExitStack()
    try:
        if not cap.isOpened():
            yield _failed(path, str(path), None, f"{path}: cannot open as a video", on_error)
            return
        w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        try:
            limits.check(str(path), w, h)
        except InputImageError as err:
            yield _failed(path, str(path), None, str(err), on_error)
            return
        i = 0
        sink = stack.enter_context(tempfile.TemporaryFile())
        while True:
            with _quiet_opencv(sink):
                ok, bgr = cap.read()
            if not ok or bgr is None:
                break
            yield ImageItem(f"{path}#{i:06d}", path, i, _rgb(np.asarray(bgr, dtype=np.uint8)))
            i += 1
        if i == 0:
            yield _failed(path, str(path), None, f"{path}: video has no readable frame",
                          on_error)
    finally:
        stack.close()
        cap.release()


def _failed(path: Path, name: str, index: int | None, msg: str, on_error: str) -> ImageItem:
    if on_error == "raise":
        raise InputImageError(msg)
    warnings.warn(f"{msg}; skipped", LasercalWarning, stacklevel=3)
    return ImageItem(name, path, index, None, msg)


def _orphan_offs(tw: TwinPairs, on: str, off: str) -> list[Path]:
    """Unpaired files that are laser-off frames (their on frame is missing), sorted."""
    # pair_twins tries the longer suffix first (the on suffix when they are as long)
    tried_first = on if len(on) >= len(off) else off
    return [p for p in tw.unpaired if p.stem.endswith(off)
            and not (tried_first == on and p.stem.endswith(on))]


def _auto_convention(stills: list[Path]) -> tuple[tuple[str, str], TwinPairs] | None:
    """The one convention of :data:`TWIN_CONVENTIONS` that pairs files, or None for none."""
    found = []
    for on, off in TWIN_CONVENTIONS.values():
        try:
            tw = pair_twins(stills, on=on, off=off)
        except ConfigError as err:  # two files of one stem: the user's to settle
            raise ConfigError(f"{err}, or turn twin pairing off (--no-twins)") from None
        if tw.pairs:
            found.append(((on, off), tw))
    if len(found) > 1:
        seen = ", ".join(f"{tw.pairs[0][0].name} + {tw.pairs[0][1].name} as {on}/{off}"
                         for (on, off), tw in found)
        raise ConfigError(f"inputs: files pair under two twin conventions ({seen}); choose one "
                          "with --twin-on/--twin-off")
    return found[0] if found else None


def _twin_choice(twin: object) -> tuple[str, str] | Literal["auto"] | None:
    if twin is None:
        return None
    if twin == "auto":
        return "auto"
    if not (isinstance(twin, tuple) and len(twin) == 2
            and all(isinstance(s, str) for s in twin)):
        raise ConfigError(f"twin: expected 'auto', None or (on_suffix, off_suffix), got {twin!r}")
    return _convention(*twin)


def plan_images(
    inputs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    *,
    twin: tuple[str, str] | Literal["auto"] | None = "auto",
) -> ImagePlan:
    """Expand the inputs and pair laser-on/off twins by name, reading no pixel.

    ``twin="auto"`` tries each convention of :data:`TWIN_CONVENTIONS` (``NAME_on``/``NAME_off``,
    ``NAME-b``/``NAME-a``) on the still images and uses the one that pairs files; when both
    do, the choice is the user's and is refused. Given suffixes are used as they are; None
    reads every file as a laser frame (for files that end in ``-a``/``-b`` and are not twins).

    Under the convention used, a laser-off frame is not a frame itself: its on frame carries
    it, and an off frame without its on frame is skipped (read alone it would be taken for a
    laser frame with no stripe). A frame with no twin while others have one (a texture or
    background shot, an on frame whose off frame is missing, a video) is still read, as a
    laser frame without subtraction: the stripe detector needs no twin, and skipping the frame
    would lose what may be the only view of a scene; the warning lets the user remove a file
    that is no laser frame. Either case is named in one
    :class:`LasercalWarning` (the first file and how many more) and listed in the plan.

    Parameters
    ----------
    inputs : path-like or iterable of path-likes
        See :func:`expand_inputs`.
    twin : "auto", (on_suffix, off_suffix) or None
        How to pair twins (see above).

    Returns
    -------
    ImagePlan

    Raises
    ------
    InputImageError
        When an argument matches nothing.
    ConfigError
        For a bad ``twin``, when ``"auto"`` finds two conventions that pair files, or when
        one stem has two laser-on (or two laser-off) files.

    Examples
    --------
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> for name in ("bust_on.png", "bust_off.png"):
    ...     _ = (d / name).write_bytes(b"")
    >>> plan = plan_images(d)
    >>> [(a.name, b.name) for a, b in plan.frames], plan.describe()
    ([('bust_on.png', 'bust_off.png')], '_on/_off (auto): 1 pair')
    """
    choice = _twin_choice(twin)
    paths = expand_inputs(inputs)
    alone = tuple((p, None) for p in paths)
    if choice is None:
        return ImagePlan(alone, mode="off")
    stills = [p for p in paths if p.suffix.lower() not in VIDEO_SUFFIXES]
    mode: Literal["auto", "given"] = "auto" if choice == "auto" else "given"
    if choice == "auto":
        found = _auto_convention(stills)
        if found is None:
            return ImagePlan(alone, mode="auto")
        (on, off), tw = found
    else:
        on, off = choice
        tw = pair_twins(stills, on=on, off=off)
    pair_of = dict(tw.pairs)
    orphans = _orphan_offs(tw, on, off)
    drop = set(pair_of.values()) | set(orphans)
    frames = tuple((p, pair_of.get(p)) for p in paths if p not in drop)
    plan = ImagePlan(frames, convention=(on, off), mode=mode, pairs=tw.pairs,
                     unpaired=tuple(p for p, q in frames if q is None), skipped=tuple(orphans))
    _warn_twins(plan)
    return plan


def _warn_twins(plan: ImagePlan) -> None:
    """One warning for the skipped off frames, one for the frames read without their twin."""
    if plan.convention is None:
        return
    on, off = plan.convention
    if plan.skipped:
        first, n = plan.skipped[0], len(plan.skipped)
        twin_name = first.stem[: len(first.stem) - len(off)] + on
        more = f" (and {n - 1} more like it)" if n > 1 else ""
        warnings.warn(f"{first}: laser-off frame without its laser-on twin {twin_name}; "
                      f"skipped{more}", LasercalWarning, stacklevel=3)
    if plan.pairs and plan.unpaired:
        first, n = plan.unpaired[0], len(plan.unpaired)
        k = len(plan.pairs)
        have = f"{k} frame has one" if k == 1 else f"{k} frames have one"
        more = f" (and {n - 1} more like it)" if n > 1 else ""
        warnings.warn(f"{first}: no laser-off twin ({on}/{off}) while {have}; used as a laser "
                      f"frame without subtraction{more}", LasercalWarning, stacklevel=3)


def iter_images(
    inputs: ImagePlan | str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    *,
    on_error: Literal["warn", "raise"] = "warn",
    twin: tuple[str, str] | Literal["auto"] | None = "auto",
    limits: ImageLimits | None = None,
) -> Iterator[ImageItem]:
    """Yield every frame of the inputs (files, folders, globs, video files) in sorted order.

    Images are decoded lazily, one at a time, so a long folder or video never sits in memory.
    Each image's size, and each video's frame size, is checked against ``limits`` before
    anything is decoded. Laser-on/off twins are paired by name first (:func:`plan_images`):
    a pair is one frame, its off image in ``ImageItem.off``.

    Parameters
    ----------
    inputs : ImagePlan, path-like or iterable of path-likes
        A plan from :func:`plan_images` (already expanded and paired: what the caller reports),
        or inputs as :func:`expand_inputs` takes them, planned here with ``twin``.
    on_error : {"warn", "raise"}
        An unreadable frame: ``"warn"`` issues a :class:`LasercalWarning` naming it and yields an
        :class:`ImageItem` with ``image=None`` and ``error`` set (so the caller can count it);
        ``"raise"`` raises :class:`InputImageError`.
    twin : "auto", (on_suffix, off_suffix) or None
        Twin pairing (:func:`plan_images`): ``"auto"`` uses the known convention that pairs
        files, given suffixes are used as they are, None reads every file as a frame. Leave it
        at ``"auto"`` with a plan (which is paired already).
    limits : ImageLimits, optional
        Largest frame decoded; default :class:`ImageLimits` ``()``.

    Yields
    ------
    ImageItem

    Raises
    ------
    InputImageError
        When an argument matches nothing (always), or a frame is unreadable with
        ``on_error="raise"``.
    ConfigError
        What :func:`plan_images` refuses; ``twin`` given with a plan.
    """
    if on_error not in ("warn", "raise"):
        raise ConfigError(f"on_error: expected 'warn' or 'raise', got {on_error!r}")
    if isinstance(inputs, ImagePlan) and twin != "auto":
        raise ConfigError("twin: the plan is paired already; give twin to plan_images")
    limits = ImageLimits() if limits is None else limits
    plan = inputs if isinstance(inputs, ImagePlan) else plan_images(inputs, twin=twin)
    for path, off_path in plan.frames:
        if path.suffix.lower() in VIDEO_SUFFIXES:
            yield from _iter_video(path, on_error, limits)
            continue
        try:
            image = load_image(path, limits=limits)
            off = None if off_path is None else load_image(off_path, limits=limits)
        except InputImageError as err:
            yield _failed(path, str(path), None, str(err), on_error)
            continue
        yield ImageItem(str(path), path, None, image, off=off)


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


def prefetch(items: Iterable[_T], *, depth: int = 3) -> Iterator[_T]:
    """Iterate ``items`` on a background thread, at most ``depth`` items ahead of the consumer.

    Decoding frames ahead on one thread while the caller processes the previous ones uses the
    second core: OpenCV's decoders release the GIL. The items come in their order; an exception
    raised by ``items`` is raised here, where its item would have come. Closing this iterator
    (leaving a ``for`` loop early, an exception or Ctrl-C in the consumer) stops the thread and
    closes ``items`` there (a generator's ``finally`` runs). Warnings ``items`` issues are
    issued from the thread: ``warnings.catch_warnings`` in the consumer sees them, since Python's
    warning filters are process-wide.

    Parameters
    ----------
    items : iterable
        Read only by the thread from the first ``next()`` on.
    depth : int
        Items decoded ahead (memory: that many frames); 0: no thread, ``items`` as it is.

    Yields
    ------
    The items of ``items``.

    Raises
    ------
    ConfigError
        If ``depth`` is negative.

    Examples
    --------
    >>> list(prefetch(range(5), depth=2))
    [0, 1, 2, 3, 4]
    """
    if depth < 0:
        raise ConfigError(f"depth: expected >= 0 items, got {depth}")
    if depth == 0:
        yield from items
        return
    slots: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=depth)
    stop = threading.Event()
    worker = threading.Thread(target=_produce, args=(iter(items), slots, stop), daemon=True,
                              name="lasercal-prefetch")
    worker.start()
    try:
        while True:
            kind, value = slots.get()
            if kind == "item":
                yield value
            elif kind == "error":
                raise value
            else:
                return
    finally:
        stop.set()
        while worker.is_alive():     # unblock a put() waiting for room
            try:
                slots.get(timeout=0.05)
            except queue.Empty:
                pass
        worker.join()


def _produce(items: Iterator[Any], slots: queue.Queue[tuple[str, Any]],
             stop: threading.Event) -> None:
    """The prefetch thread: put ``("item", x)`` per item, then ``("end", None)`` or the error."""
    try:
        for item in items:
            if not _put(slots, ("item", item), stop):
                return
        _put(slots, ("end", None), stop)
    except BaseException as err:  # noqa: BLE001 - handed to the consumer, raised there
        _put(slots, ("error", err), stop)
    finally:
        close = getattr(items, "close", None)
        if close is not None:
            close()


def _put(slots: queue.Queue[tuple[str, Any]], message: tuple[str, Any],
         stop: threading.Event) -> bool:
    while not stop.is_set():
        try:
            slots.put(message, timeout=0.05)
            return True
        except queue.Full:
            continue
    return False
