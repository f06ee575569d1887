"""The ``steger`` method (preset ``steger``): Steger's line detector on the colour score.

For wide or curved stripes: the Hessian of the Gaussian-smoothed colour score gives each pixel
the line's normal and the sub-pixel offset along it where the derivative vanishes; the centre on
each scanline is where the line's tangent crosses it, and the strongest line point per scanline
is kept (ambiguous ones rejected as by the ``peak`` method). It measures at two scales: 2 px
where the laser channel does not saturate, and ``steger_sigma_px`` (5 px) where it does, since a
clipped core widens the stripe and makes its score dip. Scanlines within two scales of the
image's ends are dropped. Its ``sigma_px`` is the first-order pixel noise and the profile's
scatter only: on renders the centre errors are 1.5-2.7 times larger, mostly a -0.1 px bias of the
large scale on saturated close-range stripes (``benchmarks/bench_stripe.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import cast  # cv2's stubs give no dtype (MatLike)

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.sensing.stripe.config import StripeConfig
from lasercal.sensing.stripe.core import (
    _CHANNEL,
    Orientation,
    StripeDetection,
    _auto,
    _finish,
    _noise,
    _outside_max,
    stripe_score,
)

__all__: list[str] = []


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


def _detect_steger(image: NDArray[np.uint8], off: NDArray[np.uint8] | None,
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
    """Both scales of :func:`_detect_steger` in one scan direction."""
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
    # candidates: a second derivative across the line min_snr times its own noise
    pts = _hessian_points(s, (g, g1, g2), cfg.min_snr * noise * _kernel_norm(g2, g))
    strength = np.zeros(height * width, np.float32)
    strength[pts.cand[pts.inside]] = -pts.lam[pts.inside]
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
    at[pts.cand] = np.arange(pts.cand.size)
    k = at[i0[scan] * width + scan]
    centre = i0[scan] + pts.row_off[k].astype(np.float64)
    # first order: t = -r_n / lam, and r_n's noise is the pixel noise times its kernel's norm
    var = (noise * _kernel_norm(g1, g) / (pts.lam[k].astype(np.float64) * pts.ny[k])) ** 2
    return scan, centre, var, (-pts.lam[k]).astype(np.float64)


@dataclass(frozen=True)
class _LinePoints:
    cand: NDArray[np.intp]  # flat indices of the candidate pixels; the rest are per candidate
    lam: NDArray[np.float32]  # the Hessian's most negative eigenvalue
    ny: NDArray[np.float32]  # row component of its unit eigenvector, the line's normal
    row_off: NDArray[np.float32]  # the line's tangent crosses the pixel's column this far off
    inside: NDArray[np.bool_]  # the line point lies inside the pixel


def _hessian_points(s: NDArray[np.float32], kernels: tuple[NDArray[np.float32], ...],
                 threshold: float) -> _LinePoints:
    """Steger's line points at the pixels where ``-r_yy`` (across the line) reaches ``threshold``.

    The offset along the normal where the derivative vanishes is ``t = -(grad . n) / lam``; the
    point lies inside the pixel when ``|t n_i| <= 0.5``.
    """
    g, g1, g2 = kernels

    def conv(kx: NDArray, ky: NDArray) -> NDArray[np.float32]:
        return cast("NDArray[np.float32]",
                    cv2.sepFilter2D(s, cv2.CV_32F, kx, ky, borderType=cv2.BORDER_REFLECT_101))

    ryy = conv(g, g2).ravel()
    cand = np.flatnonzero(-ryy >= threshold)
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
    return _LinePoints(cand, lam, ny, row_off, inside)


def _kernel_norm(k: NDArray[np.float32], g: NDArray[np.float32]) -> float:
    """Noise gain of the separable filter ``k`` by ``g``: the root sum of squares of its taps."""
    return float(np.sqrt(np.sum(k.astype(np.float64) ** 2) * np.sum(g.astype(np.float64) ** 2)))
