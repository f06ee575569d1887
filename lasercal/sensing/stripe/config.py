"""Tunables of the stripe detectors: :class:`StripeConfig` and its named presets."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from lasercal.errors import ConfigError

__all__ = ["StripeConfig"]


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
            run's 10 % level, and a +-7 px window would reject those columns as too wide.
            ``paper``: eq 1-4 as published. ``steger``: Steger's detector at 2 px, and at 5 px
            where the core saturates, as the renders' close-range stripes need
            (``benchmarks/bench_stripe.py``).

        Returns
        -------
        StripeConfig

        Raises
        ------
        ConfigError
            For another name (a ``ValueError``).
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
