"""An analytic stripe image: a red Gaussian stripe with known centres, one per column."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["stripe_image"]


def stripe_image(
    centre_v: ArrayLike,
    *,
    height: int = 120,
    amplitude: float = 150.0,
    sigma_px: float = 1.5,
    background: float = 60.0,
    green: float = 0.05,
    noise: float = 0.0,
    extra: NDArray[np.float64] | None = None,
    rng: int | np.random.Generator | None = None,
) -> NDArray[np.uint8]:
    """Draw a roughly horizontal red laser stripe whose centre in each column is known exactly.

    Each column ``u`` holds a Gaussian profile across the rows, ``amplitude * exp(-(v -
    centre_v[u])^2 / (2 sigma_px^2))``, sampled at the pixel centres (integer ``v``), on a grey
    background. The laser light goes to the red channel and a fraction ``green`` of it to green
    and blue, so the colour score ``R - max(G, B)`` is ``(1 - green)`` times the profile. Values
    are rounded and clipped to 8 bits: an amplitude beyond ``255 - background`` clips the core
    to a plateau, as at close range. There is no blur, speckle or lens model
    (:class:`lasercal.sim.render.Renderer` draws those).

    Parameters
    ----------
    centre_v : (W,) float array, pixels
        True sub-pixel row of the stripe in each column; the image is ``W`` columns wide.
    height : int
        Rows of the image.
    amplitude : float
        Peak of the laser light above the background, 8-bit DN.
    sigma_px : float
        Standard deviation of the Gaussian profile across the stripe, pixels.
    background : float
        Grey level of all three channels, DN.
    green : float
        Fraction of the laser light added to the green and blue channels.
    noise : float
        Standard deviation of independent Gaussian noise on every channel of every pixel, DN
        (0: none, and ``rng`` is not used).
    extra : (height, W) float array or None
        Light added to the laser's before the colour mix, DN (a second stripe, a red object).
    rng : int, numpy Generator or None
        Seed or generator of the noise.

    Returns
    -------
    (height, W, 3) uint8 array
        The RGB image.

    Examples
    --------
    >>> img = stripe_image([10.0, 10.5, 11.0], height=24)
    >>> img.shape, img.dtype
    ((24, 3, 3), dtype('uint8'))
    >>> img[10, 0].tolist(), img[0, 0].tolist()  # the centre of column 0, and the background
    ([210, 68, 68], [60, 60, 60])
    """
    centre_v = np.asarray(centre_v, dtype=float)
    v = np.arange(height, dtype=float)[:, None]
    laser = amplitude * np.exp(-0.5 * ((v - centre_v[None, :]) / sigma_px) ** 2)
    if extra is not None:
        laser = laser + extra
    r = background + laser
    g = background + green * laser
    img = np.stack([r, g, g], axis=2)
    if noise:
        img = img + np.random.default_rng(rng).normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)
