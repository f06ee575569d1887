"""The entry point :func:`detect_stripe`: checks the inputs, crops the region, runs the method."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasercal.sensing.stripe.config import StripeConfig
from lasercal.sensing.stripe.core import (
    StripeDetection,
    _check_image,
    _check_off,
    _check_region,
    _shifted,
)
from lasercal.sensing.stripe.paper import _detect_paper
from lasercal.sensing.stripe.peak import _detect_peak
from lasercal.sensing.stripe.steger import _detect_steger

__all__ = ["detect_stripe"]


def detect_stripe(
    image: NDArray[np.uint8],
    *,
    off: NDArray[np.uint8] | None = None,
    config: StripeConfig = StripeConfig(),  # noqa: B008 - frozen, immutable default
    region: tuple[int, int, int, int] | None = None,
) -> StripeDetection:
    """Find the laser stripe: one sub-pixel centre per scanline, with its standard deviation.

    The package docstring (:mod:`lasercal.sensing.stripe`) outlines the methods; each method's
    module (``peak``, ``paper``, ``steger``) describes it and how it fails. A frame with no
    stripe gives an empty detection, not an error.

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB or (H, W) uint8 grey
        The laser-on frame (RGB order: convert OpenCV's BGR at the file edge).
    off : same shape as ``image``, or None
        Laser-off twin frame of the same view; its score is subtracted (``peak`` method only;
        the paper's method ignores it).
    config : StripeConfig
        ``StripeConfig.preset("default" | "fast" | "paper" | "steger")`` or a modified copy.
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
    ConfigError
        For a ``region`` that is not inside the image or holds fewer than 3 rows or columns (a
        ``ValueError``).
    TypeError
        For a ``config`` that is not a :class:`StripeConfig`.

    Notes
    -----
    Eq 1-3 (the RGB window) and eq 4 (the Hough line ``v cos(theta_f) + u sin(theta_f) = rho``)
    of "Real-Time Obstacle Avoidance by Visually Recognizing Laser Patterns" are the ``paper``
    method. The default differs because the window is specific to the paper's camera and
    exposure: on real images the stripe core saturates (``R = 255``) and the window rejects it.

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
    if config.method == "paper":
        det = _detect_paper(image, config)
    elif config.method == "steger":
        det = _detect_steger(image, off, config)
    else:
        det = _detect_peak(image, off, config)
    return det if region is None or (v0, u0) == (0, 0) else _shifted(det, u0, v0)
