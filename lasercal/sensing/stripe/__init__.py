"""Find the laser stripe in an image: one sub-pixel centre per scanline, with its uncertainty.

Three methods share one result type, :class:`StripeDetection`:

``peak`` (presets ``default`` and ``fast``)
    A laser-colour score ``S = C - max(others)`` (``R - max(G, B)`` for a red laser), minus the
    same score of a laser-off twin frame when one is given, finds and
    qualifies the peak of each scanline (a column for a roughly horizontal stripe, a row for a
    vertical one, chosen or detected): the argmax of the (optionally box-smoothed) score, its
    height above a local background taken at the window's ends. The centre is measured on a
    profile: with a twin, the laser channel minus the twin's (``R_on - R_off``: texture gone,
    monotonic in the laser light); without one, the score where the laser channel does not
    saturate (it cancels grey texture under the stripe) and the laser channel itself where it
    does (the score dips where a clipped core whitens; the channel is a clean plateau):
    background from the window's ends, an adaptive level ``bg + level * (peak - bg)``, the
    run of pixels above it around the peak, and the centre of gravity of the profile above
    that level on the run. Where the laser channel saturates (255 within two pixels of the
    peak, or 250 and more where the score dips: a white core that JPEG or demosaicing reads
    just below full scale, whose score peaks on a flank), the centre is instead the midpoint
    of the two half-height crossings of the plateau, interpolated on the flanks, so a clipped
    plateau neither biases nor quantises it. Peaks weaker than
    ``min_peak`` or ``min_snr`` times the robust noise, peaks whose run reaches the window or
    the image edge (too wide to measure), and peaks with a second peak beyond the window
    within ``ambiguity`` of their height are rejected. It fails on a stripe wider than
    ``2 * max_half_width_px`` and on a stripe crossing a scanline twice (only the stronger
    crossing is kept, or none when the two are close in strength).

``paper``
    The paper's method for comparison: the fixed RGB window of eq 1-3 and the Hough transform
    of eq 4 (``cv2.HoughLinesP`` on the window's mask). Mask pixels within ``hough_snap_px`` of
    a Hough segment are identified as that line, which gives one point per scanline it crosses;
    the other mask pixels are kept as points (their mean per scanline), as the paper does. A
    scanline may then hold more than one point. On real images the stripe core saturates
    (``R = 255``) and the window rejects it (``../shared/paper-notes.md``).

``steger`` (preset ``steger``)
    Steger's detector for wide or curved stripes: the Hessian of the Gaussian-smoothed colour
    score gives each pixel the line's normal and the sub-pixel offset along it where the
    derivative vanishes; the centre on each scanline is where the line's tangent crosses it,
    and the strongest line point per scanline is kept (ambiguous ones rejected as above). It
    measures at two scales: 2 px where the laser channel does not saturate, and
    ``steger_sigma_px`` (5 px) where it does, since a clipped core widens the stripe and makes
    its score dip. Scanlines within two scales of the image's ends are dropped. Its
    ``sigma_px`` is the first-order pixel noise and the profile's scatter only: on renders the
    centre errors are 1.5-2.7 times larger, mostly a -0.1 px bias of the large scale on
    saturated close-range stripes (``benchmarks/bench_stripe.py``).

``region``, for every method, limits the search to a rectangle of the image: a peak outside the
part of the image where the rig's laser sheet can appear (below its vanishing line for the paper's
rig, 44 % of a VGA frame; :func:`lasercal.sensing.triangulate.plane_region`) cannot be the stripe,
and :class:`lasercal.sensing.reconstruct.FramePipeline` searches only there, in about half the time.

``sigma_px`` is the centre's standard deviation along the scan direction (sampling error): the
first-order propagation of the image's robust pixel noise through the centre of gravity (or the
flank crossings), combined in quadrature with the excess scatter the profile itself shows
(robust second differences at a lag of ``profile_lag`` scanlines, beyond the correlation of blur
and speckle), which catches what the pixel-noise model misses (laser speckle, shot noise in the
stripe), and a small floor for the sampling bias of the centre of gravity. On renders at the
documented defaults RMS(error / sigma_px) is 0.9-1.2 (``benchmarks/bench_stripe.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, InputImageError

__all__ = [
    "StripeConfig",
    "StripeDetection",
    "StripeLine",
    "detect_stripe",
    "stripe_score",
]

Orientation = Literal["horizontal", "vertical"]
_CHANNEL = {"red": 0, "green": 1, "blue": 2}
_NEAR_FULL_SCALE = 250  # 8-bit laser channel values this high may be a clipped plateau


@dataclass(frozen=True)
class StripeConfig:
    """Tunables of :func:`detect_stripe`; use :meth:`preset` for the named sets.

    Parameters
    ----------
    method : {"peak", "paper", "steger"}
        ``peak``: colour score, adaptive level, centre of gravity (default). ``paper``: the RGB
        window of eq 1-3 and the Hough transform of eq 4. ``steger``: Steger's line detector
        on the colour score (Gaussian derivatives, the Hessian's normal), for wide or curved
        stripes.
    engine : {"opencv", "numpy"}
        ``opencv``: the fast implementation. ``numpy``: a deliberately straightforward numpy
        implementation of the same ``peak`` method (whole-image float64 arithmetic and
        smoothing, no OpenCV; the per-scanline window code is shared), kept as the reference
        the benchmark compares against; same results.
    color : {"red", "green", "blue", "gray"}
        Laser colour; ``gray`` scores plain intensity (also used for a grey input image).
    orientation : {"auto", "horizontal", "vertical"}
        ``horizontal``: one centre per column (the paper's rig); ``vertical``: one per row;
        ``auto``: horizontal when that accepts at least half of the columns, else whichever
        accepts the larger fraction of its scanlines (reported in the result).
    smooth_px : int
        Box length along the scanline applied to the score for finding the peak and its
        strength (1: none, odd). The centre uses the unsmoothed profile.
    max_half_width_px : int
        Half-width of the window around the peak; a run of above-level pixels reaching it is
        rejected as too wide.
    level : float
        Fraction of the peak height above the local background where the run starts (0..1).
    min_peak : float
        Smallest accepted peak height above the local background, score units (8-bit DN).
    min_snr : float
        Smallest accepted peak height in units of the image's robust noise.
    ambiguity : float
        Reject a scanline whose strongest score farther than ``max_half_width_px +
        exclusion_px`` from the peak reaches this fraction of the peak's height (>= 1
        disables).
    exclusion_px : int
        Margin beyond the half-width not searched for a second peak, pixels (>= 1).
    noise_step : int
        Every ``noise_step``-th image row enters the robust noise estimate.
    profile_lag : int
        Lag, in scanlines, of the second differences measuring the profile's own scatter (a few
        scanlines: beyond the correlation length of blur and speckle). 0 disables.
    sigma_floor_px : float
        Floor added in quadrature to ``sigma_px`` (sampling bias of the centre of gravity).
    rgb_window : ((lo, hi), (lo, hi), (lo, hi))
        ``paper``: open intervals on R, G, B (eq 1-3: ``240 > R > 180``, ``100 > G > 70``,
        ``100 > B > 70``).
    hough_threshold : int
        ``paper``: accumulator votes for a line (``cv2.HoughLinesP`` threshold).
    hough_min_length_px, hough_max_gap_px : float
        ``paper``: shortest segment and largest gap within one, pixels.
    hough_snap_px : float
        ``paper``: a scanline point within this distance of a Hough segment is on that line.
    steger_sigma_px : float
        ``steger``: scale of the Gaussian derivatives, pixels. Steger's condition for a
        line of half-width ``w`` is ``sigma >= w / sqrt(3)``; a saturated core (close range)
        widens the stripe, and its score dips in the middle, so it needs the larger scales.
    """

    method: Literal["peak", "paper", "steger"] = "peak"
    engine: Literal["opencv", "numpy"] = "opencv"
    color: Literal["red", "green", "blue", "gray"] = "red"
    orientation: Literal["auto", "horizontal", "vertical"] = "auto"
    smooth_px: int = 3
    max_half_width_px: int = 12
    level: float = 0.1
    min_peak: float = 10.0
    min_snr: float = 6.0
    ambiguity: float = 0.8
    exclusion_px: int = 3
    noise_step: int = 8
    profile_lag: int = 4
    sigma_floor_px: float = 0.02
    rgb_window: tuple[tuple[int, int], tuple[int, int], tuple[int, int]] = (
        (180, 240), (70, 100), (70, 100))
    hough_threshold: int = 20
    hough_min_length_px: float = 20.0
    hough_max_gap_px: float = 5.0
    hough_snap_px: float = 2.0
    steger_sigma_px: float = 5.0

    def __post_init__(self) -> None:
        _choice("method", self.method, ("peak", "paper", "steger"))
        _choice("engine", self.engine, ("opencv", "numpy"))
        _choice("color", self.color, ("red", "green", "blue", "gray"))
        _choice("orientation", self.orientation, ("auto", "horizontal", "vertical"))
        for name in ("smooth_px", "max_half_width_px", "noise_step", "exclusion_px"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"StripeConfig.{name}: expected an integer >= 1, "
                                 f"got {getattr(self, name)}")
        if int(self.smooth_px) % 2 == 0:
            raise ConfigError(f"StripeConfig.smooth_px: expected an odd length, "
                             f"got {self.smooth_px}")
        if not 0.0 < self.level < 1.0:
            raise ConfigError(f"StripeConfig.level: expected 0 < level < 1, got {self.level}")
        for name in ("min_peak", "min_snr", "ambiguity", "sigma_floor_px", "profile_lag",
                     "hough_snap_px"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f"StripeConfig.{name}: expected a finite value >= 0, got {value}")
        if not (np.isfinite(self.steger_sigma_px) and 0.5 <= self.steger_sigma_px <= 20):
            raise ConfigError("StripeConfig.steger_sigma_px: expected 0.5 to 20 pixels, got "
                             f"{self.steger_sigma_px}")

    @staticmethod
    def preset(name: Literal["default", "fast", "paper", "steger"]) -> StripeConfig:
        """Return a named configuration.

        Parameters
        ----------
        name : {"default", "fast", "paper", "steger"}
            ``default``: the ``peak`` method with automatic orientation and a smoothed peak
            search (real images). ``fast``: the same method for a horizontal stripe (the
            paper's rig), no smoothing and a sparser noise sample. Its window is as wide as
            the default's: the halo of a saturated core (close range) reaches +-8 px at the
            run's 10 % level, and a +-7 px window rejected those columns as too wide.
            ``paper``: eq 1-4 as published. ``steger``: Steger's detector at 2 px, and at 5 px
            where the core saturates, as the renders' close-range stripes need
            (``benchmarks/bench_stripe.py``).

        Returns
        -------
        StripeConfig

        Raises
        ------
        ValueError
            For another name.
        """
        if name == "default":
            return StripeConfig()
        if name == "fast":
            return StripeConfig(orientation="horizontal", smooth_px=1, noise_step=32)
        if name == "paper":
            return StripeConfig(method="paper")
        if name == "steger":
            return StripeConfig(method="steger")
        raise ConfigError(f"StripeConfig.preset: unknown name {name!r}; "
                         "expected 'default', 'fast', 'paper' or 'steger'")


def _choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ConfigError(f"StripeConfig.{name}: expected one of {allowed}, got {value!r}")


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
# input checks, the score image and the centre profile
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


def _planes_cv(image: NDArray[np.uint8], color: str) -> tuple[NDArray[np.int16], NDArray]:
    """Score ``C - max(others)`` (int16) and the laser channel ``C``, both C-contiguous."""
    if image.ndim == 2 or color == "gray":
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return gray.astype(np.int16), gray
    planes = cv2.split(image)  # one pass; the planes are contiguous for the gathers later
    i = _CHANNEL[color]
    a, b = (planes[j] for j in range(3) if j != i)
    return cv2.subtract(planes[i], cv2.max(a, b), dtype=cv2.CV_16S), planes[i]


def _planes_np(image: NDArray[np.uint8], color: str
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if image.ndim == 2 or color == "gray":  # same weights and rounding as cv2.cvtColor
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return gray.astype(np.float64), gray.astype(np.float64)
    img = image.astype(np.float64)
    i = _CHANNEL[color]
    c = img[:, :, i]
    s = c - np.maximum(img[:, :, (i + 1) % 3], img[:, :, (i + 2) % 3])
    return s, c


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
    return s if off is None else cv2.subtract(s, _planes_cv(off, color)[0])


# ---------------------------------------------------------------------------------------------
# shared pieces of the peak method
# ---------------------------------------------------------------------------------------------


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


def _scanlines(a: NDArray, orientation: Orientation) -> NDArray:
    """The array with one scanline per row (a transposed copy for a horizontal stripe)."""
    if orientation == "vertical":
        return a
    if a.dtype == np.float64:
        return np.ascontiguousarray(a.T)
    # int32: numpy's argmax along a row is 3-4x faster on int32 than on int16
    return cv2.transpose(a).astype(np.int32, copy=False)


def _flat_view(a: NDArray) -> NDArray:
    """1-D view of a 2-D array with evenly spaced rows, for 1-D fancy indexing (2x faster).

    C-contiguous, or one channel of a C-contiguous RGB image (read in place, no copy).
    """
    if a.flags.c_contiguous:
        return a.reshape(-1)
    if a.strides[0] != a.shape[1] * a.strides[1]:
        return np.ascontiguousarray(a).reshape(-1)
    return np.lib.stride_tricks.as_strided(a, shape=(a.size,), strides=(a.strides[1],),
                                           writeable=False)


def _smooth_cv(a: NDArray, k: int) -> NDArray:
    if k == 1:
        return a
    return cv2.boxFilter(a, cv2.CV_32F, (k, 1), normalize=False,
                         borderType=cv2.BORDER_REFLECT_101)  # sums: exact integers


def _smooth_np(a: NDArray, k: int) -> NDArray[np.float64]:
    if k == 1:
        return a.astype(np.float64)
    padded = np.pad(a.astype(np.float64), ((0, 0), (k // 2, k // 2)), mode="reflect")
    return sum(padded[:, j:j + a.shape[1]] for j in range(k))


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


# ---------------------------------------------------------------------------------------------
# the peak method
# ---------------------------------------------------------------------------------------------


def _peak(score: NDArray, prof: NDArray, chan: NDArray, cfg: StripeConfig,
          orientation: Orientation, noise: float, noise_c: float, smooth) -> StripeDetection:
    """Peak, run and centre per scanline.

    ``score`` (scanlines as rows) finds and qualifies the peak; ``prof`` (the laser channel,
    minus the off twin's) gives the centre, ``chan`` (the raw laser channel) flags saturated
    pixels; these two are in image layout (gathered at the windows only, never transposed).
    """
    n, length = score.shape
    k, h, g = int(cfg.smooth_px), int(cfg.max_half_width_px), int(cfg.exclusion_px)
    sm = smooth(score, k)
    i0 = np.argmax(sm, axis=1)
    rows = np.arange(n)[:, None]
    # the window: +-h for the run, one more pixel each side where every run must end
    c = h + 1  # window column of the peak
    rel = np.arange(-c, c + 1)
    idx_c = i0[:, None] + rel
    if i0.min() < c or i0.max() >= length - c:  # np.clip costs as much as a gather
        np.clip(idx_c, 0, length - 1, out=idx_c)  # beyond the image: the edge pixel
    flat = idx_c + rows * length  # flat indices: np.take beats 2-D fancy indexing
    s_win = np.take(score, flat).astype(np.float32)  # score, sm: C-contiguous scanline rows
    bg = 0.5 * np.maximum(s_win[:, 1] + s_win[:, 2], s_win[:, c + h - 1] + s_win[:, c + h])
    peak = s_win[:, c] if sm is score else np.take(sm, flat[:, c]).astype(np.float32) / k
    amp = peak - bg  # sm holds box sums of k pixels
    # prof, chan: image layout, possibly a channel view (no copy), read through a 1-D view
    at = idx_c * n + rows if orientation == "horizontal" else flat
    chan_flat = _flat_view(chan)  # fancy indexing, not np.take: that copies a strided view
    # a saturated run holds its peak, or lies within two pixels of it where the other channels
    # clip too (a white core: the score dips there and peaks on a flank); test those five
    # columns only (maxima of columns, not a reduction along the short axis: numpy is slow)
    cs = chan_flat[at[:, c - 2:c + 3]]
    top = np.maximum(np.maximum(np.maximum(cs[:, 0], cs[:, 1]), np.maximum(cs[:, 2], cs[:, 3])),
                     cs[:, 4])
    sat = top >= 255
    j = np.flatnonzero((top >= _NEAR_FULL_SCALE) & ~sat)
    if j.size:  # a plateau just below full scale (JPEG, demosaicing) counts where the score dips
        dip = s_win[j, c - 2:c + 3] < 0.5 * s_win[j, c:c + 1]
        sat[j] = np.any(dip & (cs[j] >= _NEAR_FULL_SCALE), axis=1)
    if prof is not chan:  # twin: the laser channel's difference, monotonic in the laser light
        v = _flat_view(prof)[at].astype(np.float32)
    else:
        # no twin: where the channel does not saturate, the score (which cancels grey texture
        # under the stripe) is the better profile; a saturated core needs the channel
        v = s_win
        j = np.flatnonzero(sat)
        if j.size:
            v = s_win.copy()
            v[j] = chan_flat[at[j]]
    lim = (np.maximum(-h, -i0), np.minimum(h, length - 1 - i0))  # run limits: window, image
    cen = _centre(v, sat, lim, rel, h, cfg.level)
    ok = (amp >= cfg.min_peak) & (amp >= cfg.min_snr * noise) & cen.ok
    if cfg.ambiguity < 1.0:
        second = _outside_max(sm, i0, h + g).astype(np.float32) / k - bg
        ok &= second < cfg.ambiguity * amp
    scan = np.flatnonzero(ok)
    # pixel noise of the profile each centre was measured on (score or laser channel)
    noise2 = np.where(sat | (prof is not chan), noise_c**2, noise**2)[ok]
    return _finish(scan, i0[ok] + cen.offset[ok].astype(np.float64),
                   noise2 * cen.var[ok].astype(np.float64), amp[ok].astype(np.float64),
                   orientation, n, noise, cfg)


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


@dataclass(frozen=True)
class _Centre:
    ok: NDArray[np.bool_]  # run inside the window and the image, positive weight
    offset: NDArray[np.float32]  # centre relative to the peak, pixels
    var: NDArray[np.float32]  # variance of the offset per unit pixel noise variance


def _run(above: NDArray[np.bool_], c: int, lim: tuple[NDArray[np.int_], NDArray[np.int_]]
         ) -> tuple[NDArray[np.int_], NDArray[np.int_], NDArray[np.bool_]]:
    """Run of True around window column ``c`` (forced True).

    Returns its first and last position relative to the peak, and whether it reaches the
    limits ``lim`` (the window's ``+-h`` or the image edge). The window's first and last
    columns (``+-(h + 1)``) are forced False so that every run ends inside it.
    """
    above[:, 0] = above[:, -1] = False
    above[:, c] = True
    lo = 1 - np.argmin(above[:, c::-1], axis=1)
    hi = np.argmin(above[:, c:], axis=1) - 1
    return lo, hi, (lo <= lim[0]) | (hi >= lim[1])


def _run_at(above: NDArray[np.bool_], anchor: NDArray[np.int_], c: int,
            lim: tuple[NDArray[np.int_], NDArray[np.int_]]
            ) -> tuple[NDArray[np.int_], NDArray[np.int_], NDArray[np.bool_]]:
    """:func:`_run` around a per-row window column ``anchor`` (True there), relative to ``c``."""
    above[:, 0] = above[:, -1] = False
    r = np.arange(above.shape[0])
    above[r, anchor] = True
    start = above.copy()
    start[:, 1:] &= ~above[:, :-1]
    label = np.cumsum(start, axis=1)
    mine = above & (label == label[r, anchor][:, None])
    lo = np.argmax(mine, axis=1) - c
    hi = above.shape[1] - 1 - np.argmax(mine[:, ::-1], axis=1) - c
    return lo, hi, (lo <= lim[0]) | (hi >= lim[1])


def _sum_pow(lo: NDArray[np.int_], hi: NDArray[np.int_]) -> tuple[NDArray, NDArray, NDArray]:
    """Count, sum and sum of squares of the integers lo..hi (closed forms)."""
    x = np.stack([hi, lo - 1]).astype(np.float64)  # both ends at once: half the operations
    t = x * (x + 1.0)
    s1 = 0.5 * t
    s2 = t * (2.0 * x + 1.0) / 6.0
    return x[0] - x[1], s1[0] - s1[1], s2[0] - s2[1]


def _centre(v: NDArray[np.float32], sat: NDArray[np.bool_],
            lim: tuple[NDArray[np.int_], NDArray[np.int_]], rel: NDArray[np.int_], h: int,
            level: float) -> _Centre:
    """Sub-pixel centre of the profile window ``v`` around the peak (column ``len(rel) // 2``).

    Centre of gravity of ``v - thr`` over the run above ``thr = bg + level (peak - bg)``; where
    the laser channel saturates, the midpoint of the two half-height crossings (linear
    interpolation on the flanks), which a clipped plateau does not bias or quantise.
    """
    c = v.shape[1] // 2
    g = c - h
    bg = 0.5 * np.maximum(v[:, g] + v[:, g + 1], v[:, c + h - 1] + v[:, c + h])
    peak = np.maximum(np.maximum(v[:, c - 1], v[:, c]), v[:, c + 1])
    thr = bg + np.float32(level) * (peak - bg)
    lo, hi, touches = _run(v > thr[:, None], c, lim)
    # lo <= rel <= hi as one unsigned comparison: (rel - lo) wraps around below lo
    in_run = (rel - lo[:, None]).view(np.uint64) <= (hi - lo).view(np.uint64)[:, None]
    w = v - thr[:, None]
    w *= in_run
    np.maximum(w, 0.0, out=w)
    wsum = w @ np.ones(w.shape[1], np.float32)  # a matrix product: 4x faster than sum(axis=1)
    safe = np.where(wsum > 0, wsum, 1.0)
    offset = (w @ rel.astype(np.float32)) / safe
    cnt, s1, s2 = _sum_pow(lo, hi)
    var = ((s2 - 2.0 * offset * s1 + offset**2 * cnt) / safe**2).astype(np.float32)
    ok = ~touches & (wsum > 0)
    j = np.flatnonzero(sat & ok)  # saturated scanlines only: usually a few
    if j.size:
        vj = v[j]
        # the plateau, not the peak column: where the other channels clip too (a white core)
        # the colour score dips there and peaks on a flank, up to two pixels off the plateau
        anchor = c - 2 + np.argmax(vj[:, c - 2:c + 3], axis=1)
        r = np.arange(j.size)
        half = 0.5 * (bg[j] + vj[r, anchor])
        lo2, hi2, touches2 = _run_at(vj > half[:, None], anchor, c, (lim[0][j], lim[1][j]))
        a0, a1 = vj[r, c + lo2 - 1], vj[r, c + lo2]  # outside, inside: left flank
        b0, b1 = vj[r, c + hi2 + 1], vj[r, c + hi2]
        dl, dr = np.maximum(a1 - a0, 1e-6), np.maximum(b1 - b0, 1e-6)
        mid = 0.5 * ((lo2 - 1 + (half - a0) / dl) + (hi2 + 1 - (half - b0) / dr))
        keep = ~touches2  # both flanks inside the window, else the centre of gravity stays
        offset, var = offset.astype(np.float64), var.astype(np.float64)
        offset[j[keep]] = mid[keep]
        var[j[keep]] = (0.25 * (1.0 / dl**2 + 1.0 / dr**2))[keep]
    return _Centre(ok, offset, var)


def _peak_method(image: NDArray[np.uint8], off: NDArray[np.uint8] | None,
                 cfg: StripeConfig) -> StripeDetection:
    """The ``peak`` method: fast (OpenCV) or straightforward (numpy) image-wide arithmetic."""
    planes = _planes_np if cfg.engine == "numpy" else _planes_cv
    score, chan = planes(image, cfg.color)
    prof = chan
    if off is not None:
        score_off, chan_off = planes(off, cfg.color)
        if cfg.engine == "numpy":
            score, prof = score - score_off, chan - chan_off
        else:
            score = cv2.subtract(score, score_off)
            prof = cv2.subtract(np.ascontiguousarray(chan), np.ascontiguousarray(chan_off),
                                dtype=cv2.CV_16S)
    noise = _noise(score, cfg.noise_step)
    noise_c = _noise(prof, cfg.noise_step)
    smooth = _smooth_np if cfg.engine == "numpy" else _smooth_cv
    return _auto(cfg, lambda o: _peak(_scanlines(score, o), prof, chan, cfg, o, noise, noise_c,
                                      smooth))

# ---------------------------------------------------------------------------------------------
# the paper's method (eq 1-4)
# ---------------------------------------------------------------------------------------------


def _paper(image: NDArray[np.uint8], cfg: StripeConfig) -> StripeDetection:
    if image.ndim == 2:
        raise InputImageError("image: the paper method (RGB window, eq 1-3) needs an RGB image")
    (r0, r1), (g0, g1), (b0, b1) = cfg.rgb_window
    # eq 1-3 are strict inequalities: lo < value < hi, i.e. lo + 1 .. hi - 1 on integers
    lower, upper = np.array([r0 + 1, g0 + 1, b0 + 1]), np.array([r1 - 1, g1 - 1, b1 - 1])
    mask = cv2.inRange(image, lower, upper)
    score, chan = _planes_cv(image, cfg.color)
    noise = _noise(score, cfg.noise_step)
    peak_cfg = replace(cfg, method="peak", profile_lag=0)
    orientation = _auto(cfg, lambda o: _peak(_scanlines(score, o), chan, chan, peak_cfg, o, noise,
                                             noise, _smooth_cv)).orientation
    segs = cv2.HoughLinesP(mask, 1.0, np.pi / 180.0, int(cfg.hough_threshold),
                           minLineLength=cfg.hough_min_length_px, maxLineGap=cfg.hough_max_gap_px)
    segs = np.zeros((0, 4)) if segs is None else segs.reshape(-1, 4).astype(np.float64)
    v, u = np.nonzero(mask)
    scan, along = (u, v) if orientation == "horizontal" else (v, u)
    line_id = _nearest_line(np.column_stack([u, v]).astype(np.float64), segs, cfg.hough_snap_px)
    parts = [_free_points(scan[line_id < 0], along[line_id < 0].astype(np.float64))]
    for i, seg in enumerate(segs):
        parts.append(_line_points(np.unique(scan[line_id == i]), seg, orientation))
    sc = np.concatenate([p[0] for p in parts])
    ce = np.concatenate([p[1] for p in parts])
    var = np.concatenate([p[2] for p in parts])
    st = np.concatenate([p[3] for p in parts])
    order = np.lexsort((ce, sc))
    sc, ce, var, st = sc[order], ce[order], var[order], st[order]
    uv = (np.column_stack([sc, ce]) if orientation == "horizontal"
          else np.column_stack([ce, sc])).astype(np.float64)
    lines = tuple(_paper_line(s, int(np.count_nonzero(line_id == i))) for i, s in enumerate(segs))
    n_scan = mask.shape[1] if orientation == "horizontal" else mask.shape[0]
    return StripeDetection(uv=uv, sigma_px=np.sqrt(var + cfg.sigma_floor_px**2), strength=st,
                           orientation=orientation, n_scanlines=int(n_scan), lines=lines,
                           noise=noise)


def _nearest_line(pts: NDArray[np.float64], segs: NDArray[np.float64],
                  snap: float) -> NDArray[np.int_]:
    """Index of the Hough segment within ``snap`` px of each mask pixel (nearest), else -1."""
    line_id = np.full(len(pts), -1, dtype=np.int_)
    if segs.size == 0 or pts.size == 0:
        return line_id
    p0, d = segs[:, :2], segs[:, 2:] - segs[:, :2]
    length2 = np.maximum((d**2).sum(axis=1), 1e-12)
    t = np.clip(((pts[:, None, :] - p0[None]) * d[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    dist = np.linalg.norm(pts[:, None, :] - (p0[None] + t[..., None] * d[None]), axis=2)
    best = np.argmin(dist, axis=1)
    on = dist[np.arange(len(pts)), best] <= snap
    line_id[on] = best[on]
    return line_id


def _free_points(scan: NDArray[np.int_], along: NDArray[np.float64]) -> tuple[NDArray, ...]:
    """Mask pixels on no line: one point per scanline, their mean (kept as points, Sec 3)."""
    keys, inv, count = np.unique(scan, return_inverse=True, return_counts=True)
    mean = np.bincount(inv, along, minlength=keys.size) / count
    spread = np.bincount(inv, along**2, minlength=keys.size) / count - mean**2
    var = (1.0 / 12.0 + np.maximum(spread, 0.0)) / count  # quantisation of a binary mask
    return keys, mean, var, count.astype(np.float64)


def _line_points(scan: NDArray[np.int_], seg: NDArray[np.float64],
                 orientation: Orientation) -> tuple[NDArray, ...]:
    """Where a Hough segment crosses each scanline holding its pixels (the line's point)."""
    s0, s1 = (0, 1) if orientation == "horizontal" else (1, 0)  # scan axis, centre axis
    p0, d = seg[:2], seg[2:] - seg[:2]
    if abs(d[s0]) < 1e-9:  # the segment runs along a scanline: it has no one crossing
        scan = scan[:0]
    t = (scan - p0[s0]) / (d[s0] if abs(d[s0]) >= 1e-9 else 1.0)
    centre = p0[s1] + t * d[s1]
    n = np.full(scan.size, 1.0 / 12.0)
    return scan, centre, n, np.ones(scan.size)


def _paper_line(seg: NDArray[np.float64], n_points: int) -> StripeLine:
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


# ---------------------------------------------------------------------------------------------
# Steger's line detector
# ---------------------------------------------------------------------------------------------


def _gauss_kernels(sigma: float) -> tuple[NDArray[np.float32], ...]:
    """Sampled Gaussian and its first two derivatives, with exact discrete moments.

    Normalised so that correlating (OpenCV's ``sepFilter2D``) a ramp ``x`` with the first gives
    1 and a parabola ``x^2 / 2`` with the second gives 1: the responses are derivatives in
    pixel units however coarse the sampling.
    """
    r = int(np.ceil(4.0 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    g1 = x * g
    g1 /= np.sum(x * g1)
    g2 = (x**2 - sigma**2) * g
    g2 -= g2.mean()
    g2 /= np.sum(0.5 * x**2 * g2)
    return g.astype(np.float32), g1.astype(np.float32), g2.astype(np.float32)


def _steger(image: NDArray[np.uint8], off: NDArray[np.uint8] | None,
            cfg: StripeConfig) -> StripeDetection:
    """Steger's detector (1998) on the colour score, one centre per scanline, at two scales.

    The Hessian of the Gaussian-smoothed score gives, per pixel, the line's normal ``n`` (the
    eigenvector of its most negative eigenvalue ``lam``) and the offset along it where the
    derivative vanishes, ``t = -(grad . n) / lam``; a pixel holds a line point when that point
    lies inside it (``|t n_i| <= 0.5``). The centre on the scanline is where the line's tangent
    there crosses it; per scanline the strongest point (``-lam``) is kept, unless a point
    farther than ``max_half_width_px`` reaches ``ambiguity`` of its strength.

    Scale: a narrow stripe is measured best at a small scale, and a saturated one (wide, its
    score dipping in the middle) needs ``sigma >= w / sqrt(3)``. Both run: ``sigma = 2 px``
    where the laser channel does not saturate at the centre, ``steger_sigma_px`` where it does
    or where the small scale finds nothing.
    """
    score = stripe_score(image, off=off, color=cfg.color).astype(np.float32)
    chan = image if image.ndim == 2 or cfg.color == "gray" else image[:, :, _CHANNEL[cfg.color]]
    noise = _noise(score, cfg.noise_step)
    return _auto(cfg, lambda o: _steger_pass(score, chan, cfg, noise, o))


def _steger_pass(score: NDArray[np.float32], chan: NDArray, cfg: StripeConfig, noise: float,
                 orientation: Orientation) -> StripeDetection:
    """Both scales of :func:`_steger` in one scan direction."""
    vertical = orientation == "vertical"
    s = np.ascontiguousarray(score.T) if vertical else score
    c = np.ascontiguousarray(chan.T) if vertical else chan
    small_sigma = min(2.0, cfg.steger_sigma_px)
    large = _steger_columns(s, cfg.steger_sigma_px, cfg, noise)
    small = large if small_sigma == cfg.steger_sigma_px else \
        _steger_columns(s, small_sigma, cfg, noise)
    # the profile's own scatter at a lag beyond the smoothing along the line (4 sigma)
    lag = max(cfg.profile_lag, int(np.ceil(4 * small_sigma)))
    return _finish(*_pick_scale(small, large, c), orientation, s.shape[1], noise,
                   replace(cfg, profile_lag=lag))


def _pick_scale(small: tuple[NDArray, ...], large: tuple[NDArray, ...], chan: NDArray
                ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Per column the small scale's centre, or the large one's where the core saturates."""
    width = chan.shape[1]
    out = np.full((3, width), np.nan)
    have = np.zeros(width, bool)
    for (scan, cen, var, st), is_small in ((large, False), (small, True)):
        keep = np.ones(scan.size, bool)
        if is_small:
            row = np.clip(np.rint(cen).astype(np.intp), 1, chan.shape[0] - 2)
            core = np.maximum(np.maximum(chan[row - 1, scan], chan[row, scan]),
                              chan[row + 1, scan])
            keep = core < 255
        j = scan[keep]
        out[0, j], out[1, j], out[2, j] = cen[keep], var[keep], st[keep]
        have[j] = True
    scan = np.flatnonzero(have)
    return scan, out[0, scan], out[1, scan], out[2, scan]


def _steger_columns(s: NDArray[np.float32], sigma: float, cfg: StripeConfig, noise: float
                    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Steger points of a roughly horizontal line in ``s``: one sub-pixel row per column.

    Returns the columns, their centres, the centres' variances (first order in the pixel
    noise) and strengths ``-lam``.
    """
    height, width = s.shape
    g, g1, g2 = _gauss_kernels(sigma)

    def conv(kx: NDArray, ky: NDArray) -> NDArray[np.float32]:
        return cv2.sepFilter2D(s, cv2.CV_32F, kx, ky, borderType=cv2.BORDER_REFLECT_101)

    def kernel_norm(k: NDArray) -> float:
        return float(np.sqrt(np.sum(k.astype(np.float64) ** 2) * np.sum(g.astype(np.float64) ** 2)))

    ryy = conv(g, g2).ravel()
    # candidates: a second derivative across the line min_snr times its own noise
    cand = np.flatnonzero(-ryy >= cfg.min_snr * noise * kernel_norm(g2))
    rx, ry, rxx, rxy = (conv(kx, ky).ravel()[cand]
                        for kx, ky in ((g1, g), (g, g1), (g2, g), (g1, g1)))
    ryy = ryy[cand]
    half_tr = 0.5 * (rxx + ryy)
    lam = half_tr - np.sqrt(np.maximum(half_tr**2 - (rxx * ryy - rxy**2), 0.0))
    nx, ny = rxy, lam - rxx  # eigenvector of lam
    norm = np.hypot(nx, ny)
    norm[norm == 0] = 1.0
    nx, ny = nx / norm, ny / norm
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -(rx * nx + ry * ny) / lam
        row_off = t / ny  # along the tangent to the pixel's own column
    inside = (np.abs(t * nx) <= 0.5) & (np.abs(t * ny) <= 0.5) & (np.abs(ny) >= 0.5)
    strength = np.zeros(height * width, np.float32)
    strength[cand[inside]] = -lam[inside]
    strength = np.ascontiguousarray(strength.reshape(height, width).T)  # a row per column
    i0 = np.argmax(strength, axis=1)
    peak = strength[np.arange(width), i0]
    # within 2 sigma of the image's ends the kernels see the mirrored image: a sloped line
    # bends there (0.3-0.8 px errors on the last columns)
    edge = int(np.ceil(2.0 * sigma))
    ok = peak > 0
    ok[:edge] = ok[width - edge:] = False
    if cfg.ambiguity < 1.0:
        second = _outside_max(strength, i0, int(cfg.max_half_width_px))
        ok &= second < cfg.ambiguity * peak
    scan = np.flatnonzero(ok)
    at = np.full(height * width, -1, dtype=np.intp)
    at[cand] = np.arange(cand.size)
    k = at[i0[scan] * width + scan]
    centre = i0[scan] + row_off[k].astype(np.float64)
    # first order: t = -r_n / lam, and r_n's noise is the pixel noise times its kernel's norm
    var = (noise * kernel_norm(g1) / (lam[k].astype(np.float64) * ny[k])) ** 2
    return scan, centre, var, (-lam[k]).astype(np.float64)


# ---------------------------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------------------------


def detect_stripe(
    image: NDArray[np.uint8],
    *,
    off: NDArray[np.uint8] | None = None,
    config: StripeConfig = StripeConfig(),  # noqa: B008 - frozen, immutable default
    region: tuple[int, int, int, int] | None = None,
) -> StripeDetection:
    """Find the laser stripe: one sub-pixel centre per scanline, with its standard deviation.

    See the module docstring for the method and how it fails. A frame with no stripe gives an
    empty detection, not an error.

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB or (H, W) uint8 grey
        The laser-on frame (RGB order: convert OpenCV's BGR at the file edge).
    off : same shape as ``image``, or None
        Laser-off twin frame of the same view; its score is subtracted (``peak`` method only;
        the paper's method ignores it).
    config : StripeConfig
        ``StripeConfig.preset("default" | "fast" | "paper")`` or a modified copy.
    region : (v0, v1, u0, u1) or None
        Search only rows ``v0 .. v1 - 1`` and columns ``u0 .. u1 - 1`` (the centres keep full
        image coordinates): pixels outside cannot hold the stripe, such as those above the laser
        sheet's vanishing line (:func:`lasercal.sensing.triangulate.plane_region`). None:
        everywhere.

    Returns
    -------
    StripeDetection

    Raises
    ------
    InputImageError
        For an image that is not 8-bit RGB or grey, or an ``off`` twin of another shape.
    ValueError
        For a ``region`` that is not inside the image or holds fewer than 3 rows or columns.

    Notes
    -----
    Eq 1-3 (the RGB window) and eq 4 (the Hough line ``v cos(theta_f) + u sin(theta_f) = rho``)
    are the ``paper`` method; ``../shared/paper-notes.md`` explains why the default differs.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.arange(40.0)[:, None]
    >>> red = 40 + 150 * np.exp(-0.5 * ((v - 20.3) / 1.5) ** 2) * np.ones((1, 60))
    >>> img = np.stack([red, np.full_like(red, 40), np.full_like(red, 40)], axis=2)
    >>> det = detect_stripe(img.round().astype(np.uint8))
    >>> det.orientation, len(det), round(float(det.uv[:, 1].mean()), 1)
    ('horizontal', 60, 20.3)
    """
    image = _check_image(image, "image")
    if not isinstance(config, StripeConfig):
        raise TypeError(f"config: expected a StripeConfig, got {type(config).__name__}")
    off = _check_off(off, image)
    if region is not None:
        v0, v1, u0, u1 = _check_region(region, image.shape)
        crop = (slice(v0, v1), slice(u0, u1))
        image = np.ascontiguousarray(image[crop])  # a view when only rows are cut
        off = None if off is None else np.ascontiguousarray(off[crop])
    method = {"paper": lambda: _paper(image, config), "steger": lambda: _steger(image, off, config),
              "peak": lambda: _peak_method(image, off, config)}[config.method]
    det = method()
    return det if region is None or (v0, u0) == (0, 0) else _shifted(det, u0, v0)


def _check_region(region: object, shape: tuple[int, ...]) -> tuple[int, int, int, int]:
    try:
        v0, v1, u0, u1 = (int(x) for x in region)  # type: ignore[union-attr]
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
    lines = tuple(_paper_line(np.array([*line.uv0, *line.uv1]) + [du, dv, du, dv], line.n_points)
                  for line in det.lines)
    return replace(det, lines=lines)
