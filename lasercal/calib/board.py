"""Checkerboard detection: inner corners to sub-pixel accuracy, in one consistent order.

The classic detector (``cv2.findChessboardCorners``) finds the board; ``cv2.cornerSubPix`` then
refines each corner in a window sized from the local corner spacing. OpenCV's customary 11x11
half-window reaches the neighbouring corners of a small board and drags edge corners by pixels;
a half-window near a quarter of the spacing does not, but uses few pixels. The default then
moves each corner to the centre of point symmetry of the image around it
(:mod:`lasercal.calib.corner_refine`), in a Gaussian window as large as the spacing allows:
nearly four times closer to the rendered truth (0.011 px RMS against 0.040 px). A corner whose
window is not symmetric (the board's outer squares cut narrower, glare, an occluder) is tried
again in a window half the size, then keeps its ``cornerSubPix`` position. The sector-based
detector (``cv2.findChessboardCornersSB``) is an option, or the fallback when the classic one
fails; its corners are refined in the same way (with ``refine="subpix"`` they are kept as it
returns them).

Corners come back in the order of :meth:`lasercal.scene.Checkerboard.corners_board` (row by row,
x fastest, frame B: origin at the first inner corner, z into the board), whatever order OpenCV
chose: the board is always seen from its printed side, which fixes the handedness, and the
colour of the squares fixes the 180 degree ambiguity when ``cols + rows`` is odd.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.calib.corner_refine import refine_corners_symmetric
from lasercal.errors import ConfigError
from lasercal.scene import Checkerboard

__all__ = ["BoardConfig", "BoardDetection", "alternative_board_sizes", "board_extends",
           "detect_board", "to_gray"]

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)


@dataclass(frozen=True)
class BoardConfig:
    """Tunables of :func:`detect_board`.

    Parameters
    ----------
    detector : {"auto", "classic", "sb"}
        ``classic``: ``findChessboardCorners`` + ``cornerSubPix``; ``sb``: the sector-based
        detector; ``auto``: classic, then sector-based where the classic one fails.
    subpix_fraction : float
        Half-width of the ``cornerSubPix`` window as a fraction of each corner's distance to its
        nearest grid neighbour. 0.25 to 0.3 minimise the RMS on OpenCV's real sample views and on
        0.4 and above reach the neighbouring corners.
    subpix_half_px : int or None
        Fixed half-width for every corner instead (OpenCV's tutorials use 11).
    min_half_px : int
        Smallest half-width (2 px: below it JPEG noise dominates).
    detect_max_side_px : int
        Larger images are searched at reduced size; corners are refined at full size.
    refine : {"symmetry", "subpix"}
        ``symmetry``: ``cornerSubPix``, then the point-symmetry refinement (for either
        detector); ``subpix``: ``cornerSubPix`` only (classic detector; the sector-based
        detector's corners as they are).
    symmetry_sigma_fraction : float
        Standard deviation of the symmetry window's Gaussian as a fraction of each corner's
        distance to its nearest grid neighbour (the window's radius is 2.5 of them): 0.3 reaches
        three quarters of the way to the next corners. 0.25 to 0.35 are equally good on renders.
    max_symmetry_sigma_px : float
        Cap on that standard deviation (large images: more pixels buy little).
    asymmetry_ratio : float
        A corner whose window is this many times less symmetric than the board's median corner
        is tried in a window half the size, then keeps its ``cornerSubPix`` position (rendered
        boards: at most 1.5; cut outer squares on OpenCV's sample views: 4 to 7).
    max_refine_shift_px : float
        The symmetric position is kept only within this distance of ``cornerSubPix``'s.
    """

    detector: Literal["auto", "classic", "sb"] = "auto"
    subpix_fraction: float = 0.3
    subpix_half_px: int | None = None
    min_half_px: int = 2
    detect_max_side_px: int = 1600
    refine: Literal["symmetry", "subpix"] = "symmetry"
    symmetry_sigma_fraction: float = 0.3
    max_symmetry_sigma_px: float = 16.0
    asymmetry_ratio: float = 2.5
    max_refine_shift_px: float = 1.0

    def __post_init__(self) -> None:
        if self.detector not in ("auto", "classic", "sb"):
            raise ConfigError(f"detector: expected auto, classic or sb, got {self.detector!r}")
        if not 0.05 <= self.subpix_fraction <= 0.5:
            raise ConfigError(f"subpix_fraction: expected 0.05..0.5, got {self.subpix_fraction}")
        if self.subpix_half_px is not None and self.subpix_half_px < 1:
            raise ConfigError(f"subpix_half_px: expected >= 1, got {self.subpix_half_px}")
        if self.refine not in ("symmetry", "subpix"):
            raise ConfigError(f"refine: expected symmetry or subpix, got {self.refine!r}")
        if not 0.05 <= self.symmetry_sigma_fraction <= 0.5:
            raise ConfigError("symmetry_sigma_fraction: expected 0.05..0.5, got "
                              f"{self.symmetry_sigma_fraction}")
        if not (self.max_symmetry_sigma_px >= 1 and self.asymmetry_ratio > 1
                and self.max_refine_shift_px > 0):
            raise ConfigError("max_symmetry_sigma_px (>= 1), asymmetry_ratio (> 1), "
                              "max_refine_shift_px (> 0): got "
                              f"{self.max_symmetry_sigma_px}, {self.asymmetry_ratio}, "
                              f"{self.max_refine_shift_px}")

    def key(self) -> str:
        """Short text identifying the settings that change detected corners (for caches)."""
        half = self.subpix_half_px if self.subpix_half_px is not None else self.subpix_fraction
        base = f"{self.detector}-{half}-{self.min_half_px}-{self.detect_max_side_px}"
        if self.refine == "subpix":
            return base
        return (f"{base}-sym{self.symmetry_sigma_fraction}-{self.max_symmetry_sigma_px}-"
                f"{self.asymmetry_ratio}-{self.max_refine_shift_px}")


@dataclass(frozen=True)
class BoardDetection:
    """Inner corners found in one image.

    Attributes
    ----------
    corners_uv : (N, 2) float array, pixels
        Corners in the order of ``Checkerboard.corners_board()``.
    method : str
        ``classic`` or ``sb``.
    half_window_px : (N,) int array
        Half-width of the window whose pixels placed each corner (the symmetry window's radius
        where it was kept, else ``cornerSubPix``'s half-width; 0 for the sector-based detector's
        own corners, with ``refine="subpix"``).
    symmetric : (N,) bool array
        Corners placed by the point-symmetry refinement (False: ``cornerSubPix``'s position).
    """

    corners_uv: NDArray[np.float64]
    method: str
    half_window_px: NDArray[np.int_]
    symmetric: NDArray[np.bool_]


def to_gray(image: NDArray[np.generic]) -> NDArray[np.uint8]:
    """8-bit gray version of a gray, RGB(A) or 16-bit image.

    Parameters
    ----------
    image : (H, W), (H, W, 1), (H, W, 3) or (H, W, 4) array
        Channel order does not matter much for a black-and-white board (RGB weights assumed).

    Returns
    -------
    (H, W) uint8 array

    Raises
    ------
    ValueError
        If the array is not an image.
    """
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(np.ascontiguousarray(img[:, :, :3]), cv2.COLOR_RGB2GRAY)
    if img.ndim != 2 or min(img.shape) < 8:
        raise ConfigError(f"image: expected (H, W) or (H, W, 3), got shape {np.shape(image)}")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        scale = 255.0 if img.max() <= 1 else 1.0  # floats in 0..1, else already 0..255
        img = np.clip(np.asarray(img, dtype=np.float64) * scale, 0, 255).astype(np.uint8)
    return img


def detect_board(
    image: NDArray[np.generic], board: Checkerboard, *, config: BoardConfig | None = None
) -> BoardDetection | None:
    """Find a checkerboard's inner corners in an image.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
        Gray or colour image.
    board : Checkerboard
        ``cols x rows`` inner corners (not squares).
    config : BoardConfig, optional

    Returns
    -------
    BoardDetection or None
        None where the whole board is not found.

    Examples
    --------
    >>> detect_board(np.full((48, 64), 128, np.uint8), Checkerboard(4, 3)) is None
    True
    """
    config = config or BoardConfig()
    gray = to_gray(image)
    pattern = (board.cols, board.rows)
    corners = None
    method = "classic"
    if config.detector in ("auto", "classic"):
        corners = _find_classic(gray, pattern, config.detect_max_side_px)
    if corners is None and config.detector in ("auto", "sb"):
        corners, method = _find_sb(gray, pattern), "sb"
    if corners is None:
        return None
    corners = _canonical_order(corners, board, gray)
    if method == "sb" and config.refine == "subpix":
        zero = np.zeros(len(corners), dtype=int)
        return BoardDetection(corners, method, zero, zero.astype(bool))
    half = _half_windows(corners, board, config)
    refined = _refine(gray, corners, half)
    if config.refine == "subpix":
        return BoardDetection(refined, method, half, np.zeros(len(corners), dtype=bool))
    spacing = _grid_neighbour_distance(refined, board)
    uv, sym, radius = _refine_symmetric(gray, refined, spacing, config)
    reach = np.where(sym, np.ceil(radius), half).astype(int)
    return BoardDetection(uv, method, reach, sym)


def alternative_board_sizes(
    image: NDArray[np.generic], board: Checkerboard
) -> list[tuple[int, int]]:
    """Board sizes near ``board`` (swapped, +-1 corner) that the classic detector finds.

    Used for the hint when the requested size is found in too few images: most often squares
    were counted instead of inner corners, or a corner was left out.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
    board : Checkerboard

    Returns
    -------
    list of (cols, rows)
        Found sizes, those as wide as ``board`` first (a board found both ways round is named
        once, the way ``board`` is given).
    """
    gray = to_gray(image)
    c, r = board.cols, board.rows
    candidates = {(c - 1, r - 1), (c + 1, r + 1), (c - 1, r), (c, r - 1), (c + 1, r), (c, r + 1),
                  (r, c), (r - 1, c - 1)}
    candidates.discard((c, r))
    found = []
    for size in sorted(s for s in candidates if min(s) >= 2):
        flags = _CLASSIC_FLAGS | cv2.CALIB_CB_FAST_CHECK
        ok, _ = cv2.findChessboardCorners(gray, size, flags=flags)
        if ok:
            found.append(size)
    wide = c >= r

    def same_way(size: tuple[int, int]) -> bool:
        return (size[0] >= size[1]) == wide

    found = [s for s in found if same_way(s) or (s[1], s[0]) not in found]
    return sorted(found, key=lambda s: not same_way(s))


def board_extends(image: NDArray[np.generic], corners_uv: NDArray[np.float64],
                  board: Checkerboard) -> tuple[int, int] | None:
    """The larger board a detection is part of, when the checker pattern goes on past its grid.

    A board given one corner short (``--board 8x6`` on a 9x6 board) is found inside the real
    one, and the fit on part of the board says nothing about it. On each side, the grid's last
    three lines of corners are extrapolated (quadratically: lens distortion bends them) two
    lines further, and the image is read at the centres of the outermost squares and of the
    squares a larger board would have beyond them: on a board's margin those are alike, on
    more squares they alternate against the outermost ones, as strongly.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
    corners_uv : (cols * rows, 2) float array
        The detection's inner corners, in ``board.corners_board()`` order.
    board : Checkerboard
        The size the corners were found as.

    Returns
    -------
    (cols, rows) or None
        The inner corners of the larger board (one more per extending side), or None.
    """
    gray = np.asarray(cv2.GaussianBlur(to_gray(image).astype(np.float32), (0, 0), 1.5),
                      np.float32)
    c, r = board.cols, board.rows
    g = np.asarray(corners_uv, np.float64).reshape(r, c, 2)
    lines = {"left": g.transpose(1, 0, 2), "right": g.transpose(1, 0, 2)[::-1],
             "top": g, "bottom": g[::-1]}   # first line of each: the outermost corners
    more = {side for side, ln in lines.items() if len(ln) >= 3 and ln.shape[1] >= 4
            and _continues(gray, ln)}
    if not more:
        return None
    return c + len(more & {"left", "right"}), r + len(more & {"top", "bottom"})


def _continues(gray: NDArray[np.float32], ln: NDArray[np.float64]) -> bool:
    """Whether the squares go on beyond corner line ``ln[0]`` (``ln[1]``, ``ln[2]`` inward)."""
    out1 = 3 * ln[0] - 3 * ln[1] + ln[2]               # the next line of corners, extrapolated
    out2 = 3 * out1 - 3 * ln[0] + ln[1]                # and the one after

    def centres(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        uv = (a[1:] + a[:-1] + b[1:] + b[:-1]) / 4     # centres of the squares between a and b
        inside = ((uv >= 0) & (uv <= np.array(gray.shape[::-1]) - 1)).all(axis=1)
        iu = np.round(uv).astype(int)
        val = gray[iu[:, 1].clip(0, gray.shape[0] - 1), iu[:, 0].clip(0, gray.shape[1] - 1)]
        return np.where(inside, val, np.nan)

    edge, beyond = centres(ln[0], out1), centres(out1, out2)
    ok = np.isfinite(edge) & np.isfinite(beyond)
    if ok.sum() < 3:
        return False
    a, b = beyond[ok] - beyond[ok].mean(), edge[ok] - edge[ok].mean()
    norm = float(np.sqrt((a @ a) * (b @ b)))
    return norm > 0 and float(a @ b) / norm < -0.9 and float(np.ptp(a)) > 0.5 * float(np.ptp(b))


_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE


def _find_classic(
    gray: NDArray[np.uint8], pattern: tuple[int, int], max_side: int
) -> NDArray[np.float64] | None:
    scale = min(1.0, max_side / max(gray.shape))
    small = gray if scale == 1.0 else cv2.resize(gray, None, fx=scale, fy=scale,
                                                 interpolation=cv2.INTER_AREA)
    ok, corners = cv2.findChessboardCorners(small, pattern, flags=_CLASSIC_FLAGS)
    if not ok or corners is None:
        return None
    # resize maps pixel centres: u_full = (u_small + 0.5) / scale - 0.5
    return (corners.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5


def _find_sb(gray: NDArray[np.uint8], pattern: tuple[int, int]) -> NDArray[np.float64] | None:
    ok, corners = cv2.findChessboardCornersSB(gray, pattern, flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok or corners is None:
        return None
    return corners.reshape(-1, 2).astype(np.float64)


def _grid_neighbour_distance(corners: NDArray[np.float64], board: Checkerboard) -> NDArray:
    """Distance from each corner to its nearest grid neighbour, pixels, (N,)."""
    g = corners.reshape(board.rows, board.cols, 2)
    near = np.full((board.rows, board.cols), np.inf)
    dx = np.linalg.norm(np.diff(g, axis=1), axis=2)
    dy = np.linalg.norm(np.diff(g, axis=0), axis=2)
    near[:, :-1] = np.minimum(near[:, :-1], dx)
    near[:, 1:] = np.minimum(near[:, 1:], dx)
    near[:-1, :] = np.minimum(near[:-1, :], dy)
    near[1:, :] = np.minimum(near[1:, :], dy)
    return near.ravel()


def _half_windows(
    corners: NDArray[np.float64], board: Checkerboard, config: BoardConfig
) -> NDArray[np.int_]:
    if config.subpix_half_px is not None:
        return np.full(len(corners), config.subpix_half_px, dtype=int)
    spacing = _grid_neighbour_distance(corners, board)
    half = np.round(config.subpix_fraction * spacing)
    return np.maximum(half, config.min_half_px).astype(int)


def _refine(
    gray: NDArray[np.uint8], corners: NDArray[np.float64], half: NDArray[np.int_]
) -> NDArray[np.float64]:
    """``cornerSubPix`` per group of corners sharing a half-window (a handful of calls)."""
    out = corners.astype(np.float32)
    for h in np.unique(half):
        sel = half == h
        pts = np.ascontiguousarray(out[sel].reshape(-1, 1, 2))
        out[sel] = cv2.cornerSubPix(gray, pts, (int(h), int(h)), (-1, -1),
                                    _SUBPIX_CRITERIA).reshape(-1, 2)
    return out.astype(np.float64)


def _refine_symmetric(
    gray: NDArray[np.uint8], start: NDArray[np.float64], spacing: NDArray[np.float64],
    config: BoardConfig,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
    """Point-symmetry refinement; where it is not trusted, again in half the window, then ``start``.

    Returns the corners, which ones the refinement placed, and their window radii (pixels).
    """
    sigma = np.clip(config.symmetry_sigma_fraction * spacing, 0.5, config.max_symmetry_sigma_px)
    uv, radius = start.copy(), np.zeros(len(start))
    todo = np.ones(len(start), dtype=bool)
    reference = np.inf
    for scale in (1.0, 0.5):
        res = refine_corners_symmetric(gray, start[todo], np.maximum(scale * sigma[todo], 0.5))
        if scale == 1.0 and res.converged.any():  # the board's typical asymmetry: noise, JPEG
            reference = float(np.median(res.asymmetry[res.converged]))
        shift = np.linalg.norm(res.corners_uv - start[todo], axis=1)
        good = (res.converged & (res.asymmetry <= config.asymmetry_ratio * reference)
                & (shift <= config.max_refine_shift_px))
        idx = np.flatnonzero(todo)[good]
        uv[idx], radius[idx] = res.corners_uv[good], res.radius_px[good]
        todo[idx] = False
        if not todo.any():
            break
    return uv, ~todo, radius


def _canonical_order(
    corners: NDArray[np.float64], board: Checkerboard, gray: NDArray[np.uint8]
) -> NDArray[np.float64]:
    """Reorder detected corners to ``Checkerboard.corners_board()`` order.

    Keeps the re-orderings of the grid whose x and y axes have the board's handedness in the
    image (printed side towards the camera), then the one whose square between corners 0, 1,
    ``cols`` and ``cols + 1`` is dark (as in ``Checkerboard.albedo_at``); ties (``cols + rows``
    even) go to the candidate whose first corner is nearest the image's top-left.
    """
    g = corners.reshape(board.rows, board.cols, 2)
    cands = [g, g[::-1, ::-1], g[:, ::-1], g[::-1, :]]
    if board.cols == board.rows:
        cands += [c.transpose(1, 0, 2) for c in cands]
    blurred = cv2.GaussianBlur(gray, (0, 0), 1.0).astype(np.float64)
    best, best_key = g, None
    for c in cands:
        x_dir = (c[:, -1] - c[:, 0]).mean(axis=0)
        y_dir = (c[-1, :] - c[0, :]).mean(axis=0)
        if x_dir[0] * y_dir[1] - x_dir[1] * y_dir[0] <= 0:
            continue
        key = (round(_parity_contrast(c, blurred), 1), float(c[0, 0].sum()))
        if best_key is None or key < best_key:
            best, best_key = c, key
    return best.reshape(-1, 2).copy()


def _parity_contrast(grid: NDArray[np.float64], img: NDArray[np.float64]) -> float:
    """Mean intensity of even-parity squares minus odd ones, in units of the overall contrast."""
    centres = (grid[:-1, :-1] + grid[1:, 1:] + grid[:-1, 1:] + grid[1:, :-1]) / 4
    j, i = np.meshgrid(np.arange(centres.shape[0]), np.arange(centres.shape[1]), indexing="ij")
    u = np.clip(np.round(centres[..., 0]).astype(int), 0, img.shape[1] - 1)
    v = np.clip(np.round(centres[..., 1]).astype(int), 0, img.shape[0] - 1)
    vals = img[v, u]
    even = (i + j) % 2 == 0
    spread = max(float(vals.max() - vals.min()), 1.0)
    if even.all() or not even.any():
        return 0.0
    diff = float(vals[even].mean() - vals[~even].mean()) / spread
    # sign only: dark even squares give -1, the 180-degree flip +1, symmetric boards 0 for both
    return float(np.sign(diff)) if abs(diff) > 0.25 else 0.0
