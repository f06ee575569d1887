"""``lasercal calibrate`` as a library call: images in, a rig and its evidence out.

:func:`run` expands the checkerboard inputs, detects the corners (cached by file content, so a
re-run with other solver options does not detect again), calibrates the intrinsics
(:mod:`lasercal.calib.intrinsics`) or reuses a rig file's, then calibrates the laser plane from
stripe images (:mod:`lasercal.calib.laser`) or hand-measured distances
(:mod:`lasercal.calib.known_distance`) when asked. :func:`write_report` saves the report folder.
Nothing here prints; problems are :class:`~lasercal.errors.LasercalWarning` or
:class:`~lasercal.errors.LasercalError` naming the file.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import logging
import os
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.calib.board import (
    BoardConfig,
    alternative_board_sizes,
    board_extends,
    detect_board,
)
from lasercal.calib.intrinsics import IntrinsicsConfig, IntrinsicsResult, calibrate_intrinsics
from lasercal.camera import Camera
from lasercal.errors import InputImageError, LasercalError, LasercalWarning
from lasercal.frames import Mount
from lasercal.io.atomic import atomic_path, atomic_write_text
from lasercal.rig import Rig
from lasercal.scene import Checkerboard
from lasercal.sensing.image_header import ImageLimits, image_header_size

if TYPE_CHECKING:
    from lasercal.calib.known_distance import KnownDistanceConfig, KnownDistanceFit
    from lasercal.calib.laser import LaserCalibConfig, LaserCalibration
    from lasercal.calib.projection_uncertainty import ProjectionUncertainty
    from lasercal.sensing.stripe import StripeConfig

__all__ = [
    "CORNER_CACHE_NAME",
    "CalibrationRun",
    "DetectedViews",
    "detect_views",
    "parse_board",
    "run_calibration",
    "valid_region",
    "write_report",
]

_log = logging.getLogger(__name__)

#: File name of the corner cache in the report folder (without one: the user cache folder).
CORNER_CACHE_NAME = ".lasercal-corners.npz"

Progress = Callable[[Iterable[Any], int], Iterable[Any]]
PathSpec = str | os.PathLike[str] | Sequence[str | os.PathLike[str]]


@dataclass(frozen=True, eq=False)
class DetectedViews:
    """Checkerboard corners found in a set of images.

    Attributes
    ----------
    names : tuple of str
        Every input file, in input order.
    corners_uv : tuple of ((N, 2) float array or None)
        Corners in ``Checkerboard.corners_board()`` order; None where no board was found or the
        file was unreadable.
    image_size : (width, height)
    skipped : tuple of (str, str)
        ``(file, reason)`` for every file not used.
    n_cached : int
        Files whose corners came from the cache.
    """

    names: tuple[str, ...]
    corners_uv: tuple[NDArray[np.float64] | None, ...]
    image_size: tuple[int, int]
    skipped: tuple[tuple[str, str], ...]
    n_cached: int = 0


@dataclass(frozen=True, eq=False)
class CalibrationRun:
    """Everything ``lasercal calibrate`` produced.

    Attributes
    ----------
    rig : Rig or None
        None only when no intrinsics are known and no field of view was given (known distances
        fitted in the image-row model only); with ``hfov_deg`` its camera is approximate
        (``provenance["camera_approximate"]``).
    intrinsics : IntrinsicsResult or None
        None when the intrinsics were reused (``camera``).
    views : DetectedViews or None
    laser : LaserCalibration, KnownDistanceFit or None
    summary : dict
        JSON-able: the figures printed by the CLI and saved as ``summary.json``.
    laser_error : str or None
        Why the laser calibration failed when the intrinsics were fitted in this run (``rig``
        then holds the camera only); None when it succeeded or was not asked for.
    """

    rig: Rig | None
    intrinsics: IntrinsicsResult | None
    views: DetectedViews | None
    laser: LaserCalibration | KnownDistanceFit | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    laser_error: str | None = None
    uncertainty: ProjectionUncertainty | None = None


def parse_board(text: str, square_m: float) -> Checkerboard:
    """Board from ``COLSxROWS`` (inner corners) and the square size.

    Parameters
    ----------
    text : str
        For example ``"9x6"``: 9 inner corners along a row, 6 down a column.
    square_m : float
        Square side, metres.

    Returns
    -------
    Checkerboard

    Raises
    ------
    InputImageError
        Malformed size or square.

    Examples
    --------
    >>> parse_board("9x6", 0.025).cols
    9
    """
    parts = text.lower().replace("*", "x").split("x")
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError:
        raise InputImageError(f"--board {text!r}: expected COLSxROWS inner corners, e.g. 9x6"
                              ) from None
    if min(cols, rows) < 2 or not square_m > 0:
        raise InputImageError(f"--board {text!r} --square {square_m}: need at least 2x2 inner "
                              "corners and a positive square size in metres")
    return Checkerboard(cols=cols, rows=rows, square_m=float(square_m))


# --------------------------------------------------------------------------------------------
# Detection with a cache
# --------------------------------------------------------------------------------------------


def _cache_key(data: bytes, board: Checkerboard, config: BoardConfig) -> str:
    digest = hashlib.sha1(data, usedforsecurity=False).hexdigest()[:20]
    return f"{digest}_{len(data)}_{board.cols}x{board.rows}_{config.key()}"


def _load_cache(path: Path | None) -> dict[str, NDArray[np.float64]]:
    if path is None or not path.is_file():
        return {}
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as err:
        _log.debug("ignoring unreadable corner cache %s: %s", path, err)
        return {}


def _save_cache(path: Path | None, entries: dict[str, NDArray[np.float64]]) -> None:
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, allow_pickle=False, **entries)
    except OSError as err:  # an unwritable cache folder: no cache, not an error
        _log.debug("corner cache %s not written: %s", path, err)


def _detect_one(path: Path, board: Checkerboard, config: BoardConfig,
                cache: dict[str, NDArray]) -> tuple[NDArray | None, tuple[int, int] | None,
                                                    str | None, bool]:
    """(corners or None, (w, h) or None, reason skipped or None, from cache)."""
    try:
        data = path.read_bytes()
    except OSError as err:
        return None, None, f"unreadable ({err.strerror})", False
    key = _cache_key(data, board, config)
    if key in cache:
        entry = cache[key]  # row 0: width, height; then the corners (none: board not found)
        size = (int(entry[0, 0]), int(entry[0, 1]))
        found = entry[1:] if len(entry) > 1 else None
        return found, size, None if found is not None else _no_board(board), True
    try:  # the size from the header, before anything is decoded
        header = image_header_size(data)
        if header is not None:
            ImageLimits().check(path.name, *header)
    except InputImageError as err:
        return None, None, str(err).removeprefix(f"{path.name}: "), False
    gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if gray is None or gray.size == 0:
        return None, None, "not a readable PNG/JPEG image (corrupt or another format)", False
    size = (gray.shape[1], gray.shape[0])
    det = detect_board(gray, board, config=config)
    corners = None if det is None else det.corners_uv
    rows = [np.array([size], dtype=np.float64)] + ([] if corners is None else [corners])
    cache[key] = np.vstack(rows)
    return corners, size, None if corners is not None else _no_board(board), False


def _no_board(board: Checkerboard) -> str:
    return f"no {board.cols}x{board.rows} board found"


def detect_views(
    paths: Sequence[Path],
    board: Checkerboard,
    *,
    config: BoardConfig | None = None,
    cache_path: Path | None = None,
    progress: Progress | None = None,
) -> DetectedViews:
    """Detect the board in every image, reusing cached corners.

    Parameters
    ----------
    paths : sequence of Path
        Image files (PNG/JPEG, gray or colour), all the same size.
    board : Checkerboard
    config : BoardConfig, optional
    cache_path : Path, optional
        ``.npz`` cache keyed by file content, size, board and detector settings.
    progress : callable, optional
        ``progress(items, total)`` wraps the loop (a progress bar).

    Returns
    -------
    DetectedViews

    Raises
    ------
    InputImageError
        Images of different sizes (names the odd one).

    Warns
    -----
    LasercalWarning
        For each unreadable or corrupt file (named).
    """
    config = config or BoardConfig()
    cache = _load_cache(cache_path)
    n_before = len(cache)
    loop: Iterable[Path] = progress(paths, len(paths)) if progress else paths
    corners, skipped, size, first, n_cached = [], [], None, "", 0
    for path in loop:
        c, s, reason, hit = _detect_one(Path(path), board, config, cache)
        n_cached += hit
        if s is not None and size is None:
            size, first = s, str(path)
        elif s is not None and size is not None and s != size:
            raise InputImageError(
                f"{path}: image is {s[0]}x{s[1]} but {first} is {size[0]}x{size[1]}; all views "
                "must come from one camera at one resolution")
        if s is None:
            warnings.warn(f"{path}: {reason}; skipped", LasercalWarning, stacklevel=2)
        if reason is not None:
            skipped.append((str(path), reason))
        corners.append(c)
    if size is None:
        raise InputImageError(f"none of the {len(paths)} images could be read: "
                              f"{_list_files(paths)}")
    if len(cache) != n_before:
        _save_cache(cache_path, cache)
    return DetectedViews(tuple(str(p) for p in paths), tuple(corners), size, tuple(skipped),
                         n_cached)


def _list_files(paths: Sequence[str | Path], limit: int = 6) -> str:
    names = [str(p) for p in paths]
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def _no_board_error(views: DetectedViews, board: Checkerboard) -> InputImageError:
    return InputImageError(
        f"no {board.cols}x{board.rows} checkerboard (inner corners) found in any of "
        f"{len(views.names)} images: {_list_files(views.names)}{_board_hint(views, board)}")


def _board_hint(views: DetectedViews, board: Checkerboard) -> str:
    """``"; but a 9x6 board is found in NAME: ..."`` from the first images without the board."""
    missing = [n for n, r in _reasons(views) if r is not None and r.startswith("no ")]
    for name in missing[:3]:
        gray = cv2.imread(name, cv2.IMREAD_GRAYSCALE)
        sizes = [] if gray is None else alternative_board_sizes(gray, board)
        if sizes:
            alt = " or ".join(f"{c}x{r}" for c, r in sizes)
            return (f"; but a {alt} board is found in {name}: --board counts INNER corners "
                    f"(squares minus one), try --board {sizes[0][0]}x{sizes[0][1]}")
    return ""


def _warn_if_inside_a_larger_board(found: Sequence[tuple[str, NDArray[np.float64]]],
                                   board: Checkerboard, n_check: int = 5) -> None:
    """Warn when the checker pattern goes on past the grid found (:func:`board_extends`).

    Up to ``n_check`` views spread over those found are read again; the warning needs two in
    which the pattern goes on (one when only one view was found).
    """
    pick = np.unique(np.linspace(0, len(found) - 1, min(n_check, len(found))).round().astype(int))
    sizes = []
    for i in pick:
        gray = cv2.imread(found[i][0], cv2.IMREAD_GRAYSCALE)
        size = None if gray is None else board_extends(gray, found[i][1], board)
        if size is not None:
            sizes.append((size, found[i][0]))
    if len(sizes) >= min(2, len(pick)):
        (c, r), name = sizes[0]
        warnings.warn(f"{name}: the checker pattern goes on past the {board.cols}x{board.rows} "
                      f"corners found ({len(sizes)} of {len(pick)} views checked): if the board "
                      f"is {c}x{r}, give --board {c}x{r} (--board counts INNER corners); a part "
                      "of the board calibrates worse than the whole", LasercalWarning,
                      stacklevel=2)


def _reasons(views: DetectedViews) -> list[tuple[str, str | None]]:
    why = dict(views.skipped)
    return [(n, why.get(n)) for n in views.names]


# --------------------------------------------------------------------------------------------
# Orchestration
# --------------------------------------------------------------------------------------------


def _image_paths(spec: PathSpec) -> list[Path]:
    from lasercal.sensing.images import VIDEO_SUFFIXES, expand_inputs

    paths = expand_inputs(spec)
    videos = [p for p in paths if p.suffix.lower() in VIDEO_SUFFIXES]
    if videos:
        raise InputImageError(f"{videos[0]}: videos are not read for the checkerboard; extract "
                              "still frames (PNG/JPEG) first")
    return paths


def _cache_location(cache: Path | Literal["auto"] | None, report: Path | None,
                    paths: Sequence[Path]) -> Path | None:
    """The corner cache file: as given, else in the report folder, else in the user cache folder.

    Never beside the inputs (a data folder is not ours to write into). In the user cache folder
    each set of input folders gets its own file, so two data sets do not share (and keep
    rewriting) one cache.
    """
    if cache != "auto":
        return cache
    if report is not None:
        return Path(report) / CORNER_CACHE_NAME
    folders = "\n".join(sorted({str(Path(p).resolve().parent) for p in paths}))
    key = hashlib.sha1(folders.encode(), usedforsecurity=False).hexdigest()[:16]
    return _user_cache_dir() / f"corners-{key}.npz"


def _user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/lasercal``; an unset or relative ``XDG_CACHE_HOME`` means ``~/.cache``."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    root = Path(base) if os.path.isabs(base) else Path.home() / ".cache"
    return root / "lasercal"


def _calibrate_camera(spec: PathSpec, board: Checkerboard, *, board_config: BoardConfig | None,
                      config: IntrinsicsConfig | None, cache: Path | Literal["auto"] | None,
                      report: Path | None, progress: Progress | None
                      ) -> tuple[IntrinsicsResult, DetectedViews]:
    paths = _image_paths(spec)
    if report is not None:
        Path(report).mkdir(parents=True, exist_ok=True)
    views = detect_views(paths, board, config=board_config, progress=progress,
                         cache_path=_cache_location(cache, report, paths))
    found = [(n, c) for n, c in zip(views.names, views.corners_uv, strict=True) if c is not None]
    if not found:
        raise _no_board_error(views, board)
    config = config or IntrinsicsConfig()
    if len(found) < config.min_views:
        raise InputImageError(
            f"the {board.cols}x{board.rows} board was found in only {len(found)} of "
            f"{len(views.names)} images; at least {config.min_views} usable views are needed "
            f"(10 or more recommended); not found in: "
            f"{_list_files([n for n, r in _reasons(views) if r is not None])}"
            f"{_board_hint(views, board)}")
    _warn_if_inside_a_larger_board(found, board)
    result = calibrate_intrinsics([c for _, c in found], board, views.image_size,
                                  names=[Path(n).name for n, _ in found], config=config)
    return result, views


def run_calibration(
    *,
    board: Checkerboard,
    checkerboard: PathSpec | None = None,
    camera: str | os.PathLike[str] | None = None,
    stripes: PathSpec | None = None,
    known_distances: str | os.PathLike[str] | None = None,
    report: str | os.PathLike[str] | None = None,
    cache: str | os.PathLike[str] | Literal["auto"] | None = "auto",
    board_config: BoardConfig | None = None,
    intrinsics_config: IntrinsicsConfig | None = None,
    laser_config: LaserCalibConfig | None = None,
    progress: Progress | None = None,
    mount: Mount | None = None,
    rng: int | np.random.Generator | None = 0,
    known_config: KnownDistanceConfig | None = None,
    stripe_config: StripeConfig | None = None,
    hfov_deg: float | None = None,
    color: str = "auto",
) -> CalibrationRun:
    """Calibrate what the inputs allow: intrinsics, then the laser plane.

    Parameters
    ----------
    board : Checkerboard
        Inner corners and square size (metres).
    checkerboard : path, folder, glob or sequence of them, optional
        Checkerboard views for the intrinsics.
    camera : path, optional
        A rig file whose intrinsics (and mount) are reused instead.
    stripes : path, folder, glob or sequence, optional
        Laser stripe images on the board (:func:`lasercal.calib.laser.calibrate_laser`).
    known_distances : path, optional
        Hand-measured distances: a YAML file of stripe rows
        (:func:`lasercal.calib.known_distance.load_known_distances`) or, for a ``.csv`` file, a
        manifest of images (:func:`lasercal.calib.distance_manifest.load_distance_manifest`);
        fitted by :func:`lasercal.calib.known_distance.fit_known_distances`.
    report : path, optional
        Folder for the report (written by :func:`write_report`) and the corner cache.
    cache : path, "auto" or None
        Corner cache file; ``"auto"``: in ``report``, else in the user cache folder
        (``$XDG_CACHE_HOME/lasercal/``, by default ``~/.cache/lasercal/``), one file per set of
        input folders; never beside the images. None: no cache.
    board_config, intrinsics_config : optional
        Detector and solver settings.
    laser_config : LaserCalibConfig, optional
    progress : callable, optional
        ``progress(items, total)`` wrapping the detection loop.
    mount : Mount, optional
        Where the camera sits on the robot (measured, not calibrated); default: the reused
        rig's mount, else :class:`~lasercal.frames.Mount`'s defaults.
    rng : int, Generator or None
        Seeds the laser fit's RANSAC.
    known_config : KnownDistanceConfig, optional
        The known-distance fit's settings (the distance offset among them).
    stripe_config : StripeConfig, optional
        Stripe detector settings for the images of a known-distance manifest.
    hfov_deg : float, optional
        Known distances without intrinsics: the camera's horizontal field of view, degrees; the
        rig then gets an approximate camera
        (:func:`lasercal.calib.known_distance.approximate_camera`), flagged in its provenance.
    color : {"auto", "red", "green", "blue", "white"}
        The laser's colour in the stripe images and the manifest's images (it replaces
        ``laser_config.color``); ``auto`` chooses it from the images. The colour of stripe
        images is recorded in the rig (``Rig.laser_color``).

    Returns
    -------
    CalibrationRun
        With intrinsics fitted here (``checkerboard``) and a laser calibration that fails with a
        :class:`~lasercal.errors.LasercalError`, the camera-only rig and the error's text in
        ``laser_error``: the intrinsics are not lost.

    Raises
    ------
    InputImageError
        No usable inputs, no board anywhere (with a hint at the right size), too few views,
        mixed image sizes, stripe images or known distances of another size than the camera's,
        a bad known-distance manifest row (named ``file:line``), or contradictory options
        (``hfov_deg`` with intrinsics or without known distances).
    LasercalError
        The laser calibration failed and the intrinsics were reused (``camera``).
    RigFileError
        ``camera`` is not a valid rig file.
    """
    _check_inputs(checkerboard, camera, stripes, known_distances)
    _check_hfov(hfov_deg, checkerboard, camera, known_distances)
    base, intr, views = None, None, None
    if camera is not None:
        from lasercal.io import rigfile

        base = rigfile.load_rig(camera)
    elif checkerboard is not None:
        intr, views = _calibrate_camera(
            checkerboard, board, board_config=board_config, config=intrinsics_config,
            cache=cache if cache in ("auto", None) else Path(cache),
            report=None if report is None else Path(report), progress=progress)
        for msg in intr.warnings:
            warnings.warn(msg, LasercalWarning, stacklevel=2)
    cam = base.camera if base is not None else (intr.camera if intr is not None else None)
    laser, laser_error = None, None
    known = None if known_distances is None else _KnownInputs(
        known_distances, known_config, stripe_config, hfov_deg, color)
    from lasercal.calib.laser import LaserCalibConfig

    laser_config = replace(laser_config or LaserCalibConfig(), color=color)
    try:
        laser = _calibrate_laser(cam, intr, board, stripes, known, laser_config, rng)
    except LasercalError as err:
        if intr is None:  # nothing fitted in this run would be lost
            raise
        laser_error = " ".join(str(err).split())
    unc = None if intr is None else _uncertainty(intr)
    rig = _build_rig(base, intr, views, laser, cam, checkerboard, stripes, known_distances)
    if rig is not None and intr is not None and unc is not None:
        rig = replace(rig, valid_region_px=valid_region(intr.corners_uv),
                      camera_quality={**rig.camera_quality,
                                      "projection_uncertainty": unc.summary_dict()})
    if rig is not None and mount is not None:
        rig = replace(rig, mount=mount)
    summary = _summary(intr, views, laser, base)
    if unc is not None:
        summary["camera"]["projection_uncertainty"] = unc.summary_dict()
    if laser_error is not None:
        summary["laser_error"] = laser_error
    return CalibrationRun(rig=rig, intrinsics=intr, views=views, laser=laser, summary=summary,
                          laser_error=laser_error, uncertainty=unc)


def _check_inputs(checkerboard: PathSpec | None, camera: str | os.PathLike[str] | None,
                  stripes: PathSpec | None, known: str | os.PathLike[str] | None) -> None:
    if checkerboard is not None and camera is not None:
        raise InputImageError("--checkerboard and --camera both given: --camera reuses existing "
                              "intrinsics, so leave out --checkerboard (or --camera)")
    if checkerboard is None and camera is None and known is None:
        raise InputImageError("nothing to calibrate: give --checkerboard DIR (intrinsics) or "
                              "--camera rig.yaml with --stripes DIR or --known-distances FILE")
    if camera is not None and stripes is None and known is None:
        raise InputImageError(f"{camera}: --camera reuses intrinsics for a laser calibration; "
                              "also give --stripes DIR or --known-distances FILE")


def _uncertainty(intr: IntrinsicsResult) -> ProjectionUncertainty:
    from lasercal.calib.projection_uncertainty import projection_uncertainty

    return projection_uncertainty(intr.camera, intr.param_names, intr.cov, intr.corners_uv)


def valid_region(corners_uv: Sequence[ArrayLike]) -> NDArray[np.float64]:
    """The valid-intrinsics region: the convex hull of every corner the fit used, pixels.

    Parameters
    ----------
    corners_uv : sequence of (N_i, 2) arrays
        Each used view's corners (:attr:`IntrinsicsResult.corners_uv`).

    Returns
    -------
    (K, 2) float array
        The hull's vertices, counter-clockwise in image coordinates.
    """
    uv = np.concatenate([np.asarray(c, np.float64).reshape(-1, 2) for c in corners_uv])
    return cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2).astype(np.float64)


@dataclass(frozen=True)
class _KnownInputs:
    """What the known-distance mode was given: the file and its settings."""

    path: str | os.PathLike[str]
    config: KnownDistanceConfig | None
    stripe: StripeConfig | None
    hfov_deg: float | None
    color: str


def _check_hfov(hfov_deg: float | None, checkerboard: PathSpec | None,
                camera: str | os.PathLike[str] | None,
                known: str | os.PathLike[str] | None) -> None:
    if hfov_deg is None:
        return
    if known is None:
        raise InputImageError(f"--hfov-deg {hfov_deg:g}: the field of view builds an approximate "
                              "camera for --known-distances without intrinsics; give "
                              "--known-distances FILE or leave --hfov-deg out")
    if checkerboard is not None or camera is not None:
        given = "--camera" if camera is not None else "--checkerboard"
        raise InputImageError(f"--hfov-deg {hfov_deg:g} with {given}: the intrinsics are known, "
                              "so leave --hfov-deg out")


def _calibrate_laser(cam: Camera | None, intr: IntrinsicsResult | None, board: Checkerboard,
                     stripes: PathSpec | None, known: _KnownInputs | None,
                     config: LaserCalibConfig | None, rng: int | np.random.Generator | None
                     ) -> LaserCalibration | KnownDistanceFit | None:
    if stripes is not None and known is not None:
        raise InputImageError("--stripes and --known-distances both given; choose one laser "
                              "calibration")
    if stripes is not None:
        if cam is None:
            raise InputImageError("--stripes needs intrinsics: add --checkerboard or --camera")
        from lasercal.calib.laser import LaserCalibConfig, calibrate_laser

        # Intrinsics fitted in this run: their uncertainty widens the plane's (a cy error moves
        # the tilt almost one for one).
        return calibrate_laser(stripes, cam, board, config=config or LaserCalibConfig(), rng=rng,
                               intrinsics_cov=None if intr is None else intr.cov,
                               intrinsics_names=None if intr is None else intr.param_names)
    if known is not None:
        return _fit_known(cam, known)
    return None


def _fit_known(cam: Camera | None, known: _KnownInputs) -> KnownDistanceFit:
    """Known distances from a CSV manifest of images or a YAML file of stripe rows."""
    from lasercal.calib import known_distance

    if Path(known.path).suffix.lower() == ".csv":
        from lasercal.calib.distance_manifest import load_distance_manifest

        data = load_distance_manifest(known.path, camera=cam, stripe_config=known.stripe,
                                      color=known.color)
    else:
        data = known_distance.load_known_distances(known.path)
        if cam is not None and data.image_size not in (None, (cam.width, cam.height)):
            w, h = data.image_size
            raise InputImageError(
                f"{known.path}: stripe rows are of {w}x{h} images but the rig's camera is "
                f"{cam.width}x{cam.height}; calibrate the camera at this resolution or measure "
                "rows in images of the rig's size")
    return known_distance.fit_known_distances(
        data, cam, config=known.config or known_distance.KnownDistanceConfig(),
        hfov_deg=known.hfov_deg)


def _approximate(laser: LaserCalibration | KnownDistanceFit | None
                 ) -> tuple[Camera, float] | None:
    """(camera, horizontal field of view in degrees) a known-distance plane was derived with."""
    from lasercal.calib.known_distance import KnownDistanceFit

    if not isinstance(laser, KnownDistanceFit) or laser.camera is None:
        return None
    return laser.camera, float(laser.quality["hfov_deg"])


def _build_rig(base: Rig | None, intr: IntrinsicsResult | None, views: DetectedViews | None,
               laser: LaserCalibration | KnownDistanceFit | None, cam: Camera | None,
               checkerboard: PathSpec | None, stripes: PathSpec | None,
               known: str | os.PathLike[str] | None) -> Rig | None:
    approx = _approximate(laser) if cam is None else None
    if cam is None and approx is not None:
        cam = approx[0]
    if cam is None:
        if laser is not None:
            warnings.warn("no intrinsics (--checkerboard or --camera) and no field of view "
                          "(--hfov-deg): the known-distance fit is the image-row model only and "
                          "no rig file is written", LasercalWarning, stacklevel=3)
        return None
    from importlib.metadata import PackageNotFoundError, version

    try:
        tool = version("lasercal")
    except PackageNotFoundError:
        tool = "unknown"
    provenance: dict[str, Any] = {
        "tool": f"lasercal {tool}", "command": "calibrate",
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "checkerboard": _spec_text(checkerboard), "stripes": _spec_text(stripes),
        "known_distances": _spec_text(known)}
    if approx is not None:
        provenance.update(camera_approximate=True, hfov_deg=approx[1])
        warnings.warn(_approximate_note(approx[1]), LasercalWarning, stacklevel=3)
    kw: dict[str, Any] = {"camera": cam, "provenance": provenance}
    if base is not None:
        kw.update(mount=base.mount, camera_quality=base.camera_quality, laser=base.laser,
                  laser_cov=base.laser_cov, laser_quality=base.laser_quality)
    if intr is not None:
        kw["camera_quality"] = {**intr.quality_dict(), "skipped_images": [
            {"file": Path(f).name, "reason": r} for f, r in (views.skipped if views else ())]}
    if laser is not None:
        kw.update(laser=laser.plane, laser_cov=laser.cov if laser.plane is not None else None,
                  laser_quality=_laser_quality(laser))
        stripes_fit = _stripe_calibration(laser)
        if stripes_fit is not None and stripes_fit.color is not None:
            kw["laser_color"] = stripes_fit.color.color
    return Rig(**kw)


def _approximate_note(hfov_deg: float) -> str:
    return (f"the rig's camera is approximate (horizontal field of view {hfov_deg:g} deg, "
            "principal point at the image centre, square pixels, no distortion): ranges along "
            "the optical axis follow the fitted rows, lateral positions scale with the assumed "
            "field of view; calibrate the camera (--checkerboard) for a full rig")


def _laser_quality(laser: LaserCalibration | KnownDistanceFit) -> dict[str, Any]:
    """The laser result's JSON-able figures (a known-distance fit keeps them as a dict)."""
    q = laser.quality
    return dict(q) if isinstance(q, dict) else q.as_dict()


def _stripe_calibration(laser: LaserCalibration | KnownDistanceFit | None
                        ) -> LaserCalibration | None:
    """The laser result if it came from stripe images (not from known distances)."""
    if laser is None:
        return None
    from lasercal.calib.known_distance import KnownDistanceFit

    return None if isinstance(laser, KnownDistanceFit) else laser


def _spec_text(spec: PathSpec | None) -> str | list[str] | None:
    if spec is None:
        return None
    if isinstance(spec, (str, os.PathLike)):
        return str(spec)
    return [str(s) for s in spec]


def _summary(intr: IntrinsicsResult | None, views: DetectedViews | None,
             laser: LaserCalibration | KnownDistanceFit | None, base: Rig | None
             ) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if intr is not None:
        out["camera"] = intr.quality_dict()
        out["camera"]["image_size"] = list(views.image_size) if views else None
        out["camera"]["skipped_images"] = [
            {"file": Path(f).name, "reason": r} for f, r in (views.skipped if views else ())]
        out["camera"]["n_images"] = len(views.names) if views else None
        out["camera"]["n_cached"] = views.n_cached if views else 0
    elif base is not None:
        out["camera"] = {"reused": True, "rms_px": base.camera_quality.get("rms_px")}
    approx = _approximate(laser) if intr is None and base is None else None
    if approx is not None:
        cam, hfov = approx
        out["camera"] = {"approximate": True, "hfov_deg": hfov, "fx": cam.fx, "fy": cam.fy,
                         "cx": cam.cx, "cy": cam.cy, "image_size": [cam.width, cam.height],
                         "warning": _approximate_note(hfov)}
    if laser is not None:
        stripes = _stripe_calibration(laser)
        out["laser"] = _laser_quality(laser)
        out["laser"]["skipped"] = [list(s) for s in (stripes.skipped if stripes else [])]
        if stripes is not None and stripes.color is not None:
            out["laser"]["laser_color"] = stripes.color.to_json()
    return out


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def write_report(result: CalibrationRun, folder: str | os.PathLike[str]) -> list[Path]:
    """Write the report folder: summary JSON and, with intrinsics, three figures.

    ``summary.json``; ``per_view_error.png`` (RMS per view); ``residuals.png`` (residual vectors
    over the image, magnified); ``coverage.png`` (corners per image cell); with a laser fit,
    ``laser_residuals.png`` and ``laser_loo_miss.png``. For a report folder replaced as a whole
    or not at all (what ``lasercal calibrate --report`` does), pass the folder
    :func:`lasercal.io.outdir.output_folder` yields.

    Parameters
    ----------
    result : CalibrationRun
    folder : path
        Created if missing.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputImageError
        The folder cannot be created or written.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        written = [folder / "summary.json"]
        atomic_write_text(written[0], json.dumps(result.summary, indent=2, default=_jsonable))
        if result.intrinsics is not None:
            written += _write_figures(result.intrinsics, folder)
        if result.uncertainty is not None:
            written += _write_uncertainty(result.uncertainty, folder)
        stripes = _stripe_calibration(result.laser)
        if stripes is not None:
            written += _write_laser_figures(stripes, folder)
    except OSError as err:
        raise InputImageError(f"{folder}: cannot write the report ({err.strerror})") from None
    return written


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-able: {type(o).__name__}")


def _write_figures(intr: IntrinsicsResult, folder: Path) -> list[Path]:
    from lasercal.plots import calibration as plots

    return _save_figures(intr, folder, (("per_view_error.png", plots.plot_per_view_error, (7, 4)),
                                        ("residuals.png", plots.plot_residuals, (8, 6)),
                                        ("coverage.png", plots.plot_coverage, (8, 6))))


def _write_uncertainty(unc: ProjectionUncertainty, folder: Path) -> list[Path]:
    from lasercal.plots.projection import plot_projection_uncertainty

    return _save_figures(unc, folder, (("projection_uncertainty.png",
                                        plot_projection_uncertainty, (8, 6)),))


def _write_laser_figures(laser: LaserCalibration, folder: Path) -> list[Path]:
    from lasercal.plots import laser as plots

    return _save_figures(laser, folder,
                         (("laser_residuals.png", plots.plot_stripe_residuals, (7, 4)),
                          ("laser_loo_miss.png", plots.plot_loo_miss, (7, 4))))


def _save_figures(result: IntrinsicsResult | LaserCalibration | ProjectionUncertainty,
                  folder: Path,
                  figures: Iterable[tuple[str, Callable[..., Any], tuple[int, int]]]
                  ) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out = []
    for name, fn, size in figures:
        fig = Figure(figsize=size, layout="constrained")
        fn(fig.add_subplot(), result)
        with atomic_path(folder / name) as tmp:
            fig.savefig(tmp, dpi=100)
        out.append(folder / name)
    return out

