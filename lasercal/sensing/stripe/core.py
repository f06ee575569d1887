"""What the stripe methods share: input checks, the colour score, the results, the orientation rule.

:func:`stripe_score` is the laser-colour score every method starts from; :class:`StripeDetection`
(and :class:`StripeLine`, the ``paper`` method's Hough lines) is what every method returns. The
helpers check the image, its laser-off twin and the search region, move a detection made in a
region back to image coordinates, estimate the image's robust noise, choose the scan direction
(``_auto``, one rule for every method) and turn per-scanline centres into a detection with its
``sigma_px`` (``_finish``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal, cast  # cast: cv2's stubs give no dtype (MatLike)

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, InputImageError
from lasercal.sensing.stripe.config import StripeConfig

__all__ = ["StripeDetection", "StripeLine", "stripe_score"]

Orientation = Literal["horizontal", "vertical"]  # a scan direction (a config may say "auto")
_CHANNEL = {"red": 0, "green": 1, "blue": 2}


# ---------------------------------------------------------------------------------------------
# the results
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StripeLine:
    """A Hough line of the ``paper`` method, in the paper's eq 4 convention.

    Attributes
    ----------
    theta_rad : float
        ``theta_f`` of eq 4, ``v cos(theta_f) + u sin(theta_f) = rho``: 0 for a horizontal line
        (``v = rho``), +-pi/2 for a vertical one. OpenCV's ``x cos(t) + y sin(t) = rho`` (x the
        column) has ``t = pi/2 - theta_f``.
    rho_px : float
        Distance from the image origin (pixel ``(0, 0)``'s centre), >= 0, pixels.
    uv0, uv1 : (float, float)
        End points of the segment ``cv2.HoughLinesP`` found, pixels.
    n_points : int
        Scanline points assigned to the line.
    """

    theta_rad: float
    rho_px: float
    uv0: tuple[float, float]
    uv1: tuple[float, float]
    n_points: int


def _line_from_segment(seg: NDArray[np.float64], n_points: int) -> StripeLine:
    """The :class:`StripeLine` through a segment ``(u0, v0, u1, v1)``, in eq 4's convention."""
    u0, v0, u1, v1 = (float(x) for x in seg)
    nu, nv = -(v1 - v0), (u1 - u0)  # normal of the segment direction
    norm = float(np.hypot(nu, nv)) or 1.0
    nu, nv = nu / norm, nv / norm
    rho = nu * u0 + nv * v0
    if rho < 0:
        nu, nv, rho = -nu, -nv, -rho
    theta = float(np.arctan2(nu, nv))  # eq 4: v cos(theta) + u sin(theta) = rho
    return StripeLine(theta_rad=theta, rho_px=float(rho), uv0=(u0, v0), uv1=(u1, v1),
                      n_points=n_points)


@dataclass(frozen=True, eq=False)
class StripeDetection:
    """The stripe found in one image.

    Attributes
    ----------
    uv : (N, 2) float64 array, pixels
        Centres, column first: integer column and sub-pixel row for a horizontal stripe,
        integer row and sub-pixel column for a vertical one; sorted by scanline. One per
        scanline at most, except with the ``paper`` method (a line and loose points).
    sigma_px : (N,) float64 array, pixels
        Standard deviation of the sub-pixel coordinate (sampling error: noise and speckle).
    strength : (N,) float64 array
        Peak height above the local background, score units (8-bit DN); ``paper``: the number
        of mask pixels a loose point averages (1 for a point on a Hough line); ``steger``: the
        second derivative across the line, ``-lam`` (DN per pixel squared).
    orientation : {"horizontal", "vertical"}
        Scan direction used (given or detected).
    n_scanlines : int
        Scanlines searched (the image width for a horizontal stripe, its height otherwise).
    lines : tuple of StripeLine
        Hough lines (``paper`` method only; empty otherwise).
    noise : float
        Robust noise of the score image, score units.
    profile_sigma_px : float
        Scatter of the centres measured from the profile itself (NaN when too few points).
    """

    uv: NDArray[np.float64]
    sigma_px: NDArray[np.float64]
    strength: NDArray[np.float64]
    orientation: Orientation
    n_scanlines: int
    lines: tuple[StripeLine, ...] = field(default=())
    noise: float = float("nan")
    profile_sigma_px: float = float("nan")

    def __len__(self) -> int:
        return int(self.uv.shape[0])

    @property
    def scanline(self) -> NDArray[np.int_]:
        """(N,) integer scanline index of each centre (column or row)."""
        col = 0 if self.orientation == "horizontal" else 1
        return self.uv[:, col].astype(np.int_)

    @property
    def centre(self) -> NDArray[np.float64]:
        """(N,) sub-pixel coordinate of each centre (row or column)."""
        col = 1 if self.orientation == "horizontal" else 0
        return self.uv[:, col]


# ---------------------------------------------------------------------------------------------
# input checks and the search region
# ---------------------------------------------------------------------------------------------


def _check_image(image: object, name: str) -> NDArray[np.uint8]:
    if not isinstance(image, np.ndarray):
        raise InputImageError(f"{name}: expected a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputImageError(f"{name}: expected dtype uint8 (8-bit image), got {image.dtype}; "
                              "convert with lasercal.sensing.images.load_image or "
                              "np.clip(...).astype")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise InputImageError(f"{name}: expected shape (H, W, 3) RGB or (H, W) grey, "
                              f"got {image.shape}")
    if min(image.shape[:2]) < 3:
        raise InputImageError(f"{name}: image {image.shape[:2]} is too small")
    return np.ascontiguousarray(image)


def _check_off(off: object, image: NDArray[np.uint8]) -> NDArray[np.uint8] | None:
    if off is None:
        return None
    off = _check_image(off, "off")
    if off.shape != image.shape:
        raise InputImageError(f"off: shape {off.shape} differs from image {image.shape}; "
                              "the laser-off twin must be the same view")
    return off


def _check_region(region: tuple[int, int, int, int], shape: tuple[int, ...]
                  ) -> tuple[int, int, int, int]:
    try:  # whatever a caller passed
        v0, v1, u0, u1 = (int(x) for x in region)
    except (TypeError, ValueError):
        raise ConfigError(f"region: expected (v0, v1, u0, u1) integers, got {region!r}") from None
    height, width = shape[:2]
    if not (0 <= v0 and v1 <= height and 0 <= u0 and u1 <= width
            and v1 - v0 >= 3 and u1 - u0 >= 3):
        raise ConfigError(f"region: {region!r} is not a rectangle of at least 3 x 3 pixels "
                          f"inside the {height} x {width} image")
    return v0, v1, u0, u1


def _shifted(det: StripeDetection, du: int, dv: int) -> StripeDetection:
    """The detection of a cropped image in the full image's pixel coordinates."""
    det.uv[:, 0] += du  # in place: the detection was just made here (replace() costs 40 us)
    det.uv[:, 1] += dv
    if not det.lines:
        return det
    lines = tuple(_line_from_segment(np.array([*line.uv0, *line.uv1]) + [du, dv, du, dv],
                                     line.n_points)
                  for line in det.lines)
    return replace(det, lines=lines)


# ---------------------------------------------------------------------------------------------
# the colour score and the noise
# ---------------------------------------------------------------------------------------------


def _planes_cv(image: NDArray[np.uint8], color: str) -> tuple[NDArray[np.int16], NDArray]:
    """Score ``C - max(others)`` (int16) and the laser channel ``C``, both C-contiguous."""
    if image.ndim == 2 or color == "gray":
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return gray.astype(np.int16), gray
    planes = cv2.split(image)  # one pass; the planes are contiguous for the gathers later
    i = _CHANNEL[color]
    a, b = (planes[j] for j in range(3) if j != i)
    score = cast("NDArray[np.int16]", cv2.subtract(planes[i], cv2.max(a, b), dtype=cv2.CV_16S))
    return score, planes[i]


def stripe_score(
    image: NDArray[np.uint8],
    *,
    off: NDArray[np.uint8] | None = None,
    color: Literal["red", "green", "blue", "gray"] = "red",
) -> NDArray[np.int16]:
    """Laser-colour score of every pixel: ``C - max(others)`` (``R - max(G, B)`` for red).

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB or (H, W) uint8 grey
    off : same shape as ``image`` or None
        Laser-off twin; its score is subtracted.
    color : {"red", "green", "blue", "gray"}

    Returns
    -------
    (H, W) int16 array
        Score, 8-bit DN (may be negative).

    Raises
    ------
    InputImageError
        For an image that is not 8-bit RGB or grey, or an ``off`` frame of another shape.
    """
    image = _check_image(image, "image")
    off = _check_off(off, image)
    s = _planes_cv(image, color)[0]
    return s if off is None else cast("NDArray[np.int16]",
                                      cv2.subtract(s, _planes_cv(off, color)[0]))


def _noise(score: NDArray[np.generic], step: int) -> float:
    """Robust noise: MAD of differences 2 px apart along every ``step``-th row, / sqrt 2.

    The 2 px lag keeps the estimate honest on images up-sampled 2x from the sensor (every other
    first difference is then exactly zero).
    """
    rows = score[::step].astype(np.int32)  # integer-valued in both engines
    absd = np.abs(rows[:, 2:] - rows[:, :-2]).ravel()
    # exact median of integers through their histogram: a fraction of np.median's cost
    median = int(np.searchsorted(np.cumsum(np.bincount(absd)), (absd.size + 1) // 2))
    return max(1.4826 * median / np.sqrt(2.0), 0.5)  # 0.5 DN: quantisation floor of 8 bits


# ---------------------------------------------------------------------------------------------
# what the methods do per scan direction: orientation, second peak, sigma_px
# ---------------------------------------------------------------------------------------------


def _auto(cfg: StripeConfig, detect: Callable[[Orientation], StripeDetection]
          ) -> StripeDetection:
    """Detect in the configured orientation, or choose it (``orientation="auto"``).

    Auto: the horizontal detection is kept when it accepts at least half of the columns (the
    paper's rig: no extra cost); otherwise the vertical one is also run and the direction that
    accepts the larger fraction of its scanlines wins. Across a stripe the detector finds
    narrow peaks; along it, runs too long for the window, which it rejects (as it rejects wide
    blobs such as lamps), so the right direction wins clearly. Every method uses this rule.
    """
    if cfg.orientation != "auto":
        return detect(cfg.orientation)
    hor = detect("horizontal")
    if len(hor) >= 0.5 * hor.n_scanlines:
        return hor
    ver = detect("vertical")
    return hor if len(hor) / hor.n_scanlines >= len(ver) / ver.n_scanlines else ver


def _outside_max(a: NDArray, i0: NDArray[np.int_], r: int) -> NDArray:
    """Per row of ``a``, the largest value farther than ``r`` from column ``i0`` (the second peak).

    One ``maximum.reduceat`` pass over the array, three segments per row (before, inside and
    after the excluded window): half the cost of blanking the windows and taking the row maxima.
    An empty segment gives the dtype's lowest value.
    """
    n, length = a.shape
    lowest = np.iinfo(a.dtype).min if a.dtype.kind == "i" else -np.inf
    lo, hi = np.maximum(i0 - r, 0), np.minimum(i0 + r + 1, length)
    base = np.arange(n) * length
    idx = np.empty(3 * n, dtype=np.intp)
    idx[0::3], idx[1::3], idx[2::3] = base, base + lo, base + hi
    np.minimum(idx, a.size - 1, out=idx)  # an empty last segment of the last row
    m = np.maximum.reduceat(np.ascontiguousarray(a).reshape(-1), idx)
    return np.maximum(np.where(lo > 0, m[0::3], lowest), np.where(hi < length, m[2::3], lowest))


def _median(x: NDArray[np.float64]) -> float:
    """Median of a non-empty 1-D array (np.partition: less overhead than np.median)."""
    k = x.size // 2
    part = np.partition(x, [k - 1, k] if x.size % 2 == 0 else [k])
    return float(0.5 * (part[k - 1] + part[k])) if x.size % 2 == 0 else float(part[k])


def _profile_sigma(scan: NDArray[np.int_], centre: NDArray[np.float64], lag: int) -> float:
    """Robust std of the centres from second differences at ``lag`` scanlines (NaN if few)."""
    if lag < 1 or scan.size < 3:
        return float("nan")
    dense = np.full(int(scan.max()) + 1, np.nan)  # NaN where a scanline has no centre
    dense[scan] = centre
    d2 = np.abs(dense[:-2 * lag] - 2.0 * dense[lag:-lag] + dense[2 * lag:])
    d2 = d2[~np.isnan(d2)]
    if d2.size < 20:
        return float("nan")
    return 1.4826 * _median(d2) / np.sqrt(6.0)


def _finish(scan: NDArray[np.int_], centre: NDArray[np.float64], var_model: NDArray[np.float64],
            strength: NDArray[np.float64], orientation: Orientation, n_scan: int, noise: float,
            cfg: StripeConfig) -> StripeDetection:
    """The detection of per-scanline centres, ``uv`` column first, with ``sigma_px``.

    ``sigma_px`` combines in quadrature the model variance ``var_model``, the profile's scatter
    beyond its median (:func:`_profile_sigma`) and ``cfg.sigma_floor_px``.
    """
    prof = _profile_sigma(scan, centre, cfg.profile_lag)
    extra = 0.0
    if np.isfinite(prof) and var_model.size:
        extra = max(0.0, prof**2 - _median(var_model))
    sigma = np.sqrt(var_model + extra + cfg.sigma_floor_px**2)
    if orientation == "horizontal":
        uv = np.column_stack([scan.astype(np.float64), centre])
    else:
        uv = np.column_stack([centre, scan.astype(np.float64)])
    return StripeDetection(uv=uv, sigma_px=sigma, strength=strength, orientation=orientation,
                           n_scanlines=n_scan, noise=noise, profile_sigma_px=prof)
