"""From scene radiance to an 8-bit image: speckle, optics blur, noise, gamma, clipping.

Speckle multiplies the laser light; the optics blur the linear image with a Gaussian PSF; the
sensor adds shot and read noise, applies gamma, quantises to 8 bits and saturates at 255.
:func:`_sensor` does this per pixel (quality mode, and board views in fast mode);
:class:`_FastSensor` is the fast mode's approximation (noise in DN from a cached bank).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.sim.render.config import RenderConfig

__all__: list[str] = []


def _speckle_factor(shape: tuple[int, int], cfg: RenderConfig, rng: np.random.Generator,
                    at: NDArray | None = None) -> NDArray[np.float32]:
    """Multiplicative speckle of contrast ``speckle_contrast`` over a region of the image.

    A complex white Gaussian field low-passed by a Gaussian of ``speckle_grain_px`` gives fully
    developed speckle (exponential intensity of mean 1, contrast 1); ``1 + C (I - 1)`` has
    contrast C and stays positive for C <= 1. ``at``: flat indices into the region; the factor
    there only (the same numbers).
    """
    m = int(np.ceil(3 * cfg.speckle_grain_px)) + 1
    field = rng.standard_normal((2, *shape), dtype=np.float32)
    sig = cfg.speckle_grain_px
    norm = _speckle_norm(2 * m + 1, sig)
    re = cv2.GaussianBlur(field[0], (2 * m + 1, 2 * m + 1), sig, borderType=cv2.BORDER_REFLECT)
    im = cv2.GaussianBlur(field[1], (2 * m + 1, 2 * m + 1), sig, borderType=cv2.BORDER_REFLECT)
    if at is not None:
        re, im = re.reshape(-1).take(at), im.reshape(-1).take(at)
    return (1.0 + cfg.speckle_contrast * ((re * re + im * im) / norm - 1.0)).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _speckle_norm(ksize: int, sigma: float) -> float:
    """Mean intensity of the low-passed complex field (kernel size, sigma): the speckle's scale."""
    k = cv2.getGaussianKernel(ksize, sigma).ravel()
    return 2.0 * float(np.sum(k**2)) ** 2


def _speckle(las: NDArray, cfg: RenderConfig, rng: np.random.Generator) -> NDArray:
    """Multiply the laser image (H, W, 3) by speckle; only the region holding laser light."""
    if cfg.speckle_contrast <= 0:
        return las
    rows = np.flatnonzero(las[..., 0].max(axis=1) > 0)
    cols = np.flatnonzero(las[..., 0].max(axis=0) > 0)
    if rows.size == 0:
        return las
    v0, v1, u0, u1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    out = las.copy()
    out[v0:v1, u0:u1] *= _speckle_factor((v1 - v0, u1 - u0), cfg, rng)[..., None]
    return out


def _sensor(amb: NDArray, las: NDArray, cfg: RenderConfig, rng_speckle: np.random.Generator,
            rng: np.random.Generator) -> NDArray[np.uint8]:
    """Speckle, blur, shot and read noise, gamma, 8-bit quantisation with saturation."""
    img = amb + _speckle(las, cfg, rng_speckle)
    if cfg.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), cfg.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
    noise = rng.standard_normal(img.shape, dtype=np.float32)
    std = np.sqrt(np.maximum(img, 0) / cfg.full_well_e + cfg.read_noise**2)
    img = np.clip(img + std * noise, 0.0, 1.0)
    if img.dtype == np.float32:
        lut = np.round(255.0 * np.linspace(0, 1, 65536) ** (1 / cfg.gamma)).astype(np.uint8)
        return lut[(img * 65535 + 0.5).astype(np.uint16)]
    return np.round(255.0 * img ** (1 / cfg.gamma)).astype(np.uint8)


def _mean_level(dn: NDArray[np.float32]) -> int:
    """``int(np.clip(dn.mean(), 0, 255))``, from OpenCV's faster mean where that is sure.

    numpy sums float32 pairwise (relative error ~1e-6); OpenCV in float64. They truncate to
    the same integer unless the mean lies within 0.01 of one, where numpy's decides.
    """
    m = float(cv2.mean(dn)[0])
    if abs(m - round(m)) < 0.01:
        m = float(dn.mean())
    return int(min(max(m, 0.0), 255.0))


class _FastSensor:
    """Blur, gamma and noise, mostly on the grey image: colour only where it is.

    Sensor noise is added after gamma, in DN, drawn from a bank (its own seed) at a random
    offset, with the std the linear model gives at the frame's mean level: an approximation of
    :func:`_sensor`'s per-pixel, level-dependent noise.
    """

    def __init__(self, config: RenderConfig, H: int, W: int) -> None:
        cfg = self.config = config
        bank_rng = np.random.default_rng(0x1A5E)
        self._noise_bank = bank_rng.standard_normal((H + 32, W + 32, 3), dtype=np.float32)
        lin = np.linspace(0, 1, 65536)
        self._lut_f = (255.0 * lin ** (1 / cfg.gamma)).astype(np.float32)
        dn = np.arange(256) + 0.5
        v = (dn / 255.0) ** cfg.gamma  # linear signal of each 8-bit level
        slope = 255.0 / cfg.gamma * np.maximum(v, 1e-6) ** (1 / cfg.gamma - 1)
        std = np.sqrt(v / cfg.full_well_e + cfg.read_noise**2)
        self._dn_sigma = np.minimum(slope * std, 255.0 * std ** (1 / cfg.gamma)).astype(np.float32)

    def image(self, gray: NDArray,
              colour: list[tuple[NDArray, NDArray]],
              rng: np.random.Generator) -> NDArray[np.uint8]:
        """The 8-bit RGB image of a linear grey image (H, W) plus sparse colour.

        ``colour`` lists ``(flat_index, rgb_minus_gray)`` pairs (laser light, the target), each
        pair's indices distinct. Blur is linear, so the grey image and the colour residual are
        blurred apart (the residual only over its bounding box). Pixels clipped at full scale
        stay at 255.
        """
        H, W = gray.shape
        sig = self.config.blur_sigma_px
        if sig > 0:
            gray = cv2.GaussianBlur(gray, (0, 0), sig, borderType=cv2.BORDER_REFLECT)
        cv2.min(gray, 1.0, dst=gray)
        dn = self._encode(gray)
        img = np.asarray(cv2.merge([dn, dn, dn]))
        if any(c[0].size for c in colour):
            self._add_colour(img, gray, colour, sig)
        dv, du = rng.integers(0, 32, size=2)
        sigma = float(self._dn_sigma[_mean_level(dn)])
        # clipped at full scale (a stripe core): the signal is far beyond it, so noise cannot
        # pull it below, as in the quality mode; noise on the clipped value would read 250-254
        clipped = img > 254.5
        out = np.asarray(cv2.convertScaleAbs(
            cv2.scaleAdd(self._noise_bank[dv:dv + H, du:du + W], sigma, img)), dtype=np.uint8)
        out[clipped] = 255
        return out

    def _encode(self, lin: NDArray) -> NDArray[np.float32]:
        """Gamma-encoded DN of linear values in [0, 1] (the 16-bit table; intp indices: faster)."""
        return np.take(self._lut_f, (lin * 65535.0).astype(np.uint16).astype(np.intp))

    def _add_colour(self, img: NDArray, gray: NDArray, colour: list[tuple[NDArray, NDArray]],
                    sig: float) -> None:
        """Add sparse colour residuals (linear) to the gamma-encoded image, blurred."""
        W = gray.shape[1]
        flat = np.concatenate([c[0] for c in colour])
        vv, uu = np.divmod(flat, W)
        m = int(np.ceil(3 * sig)) + 1
        v0, v1 = max(vv.min() - m, 0), min(vv.max() + m + 1, gray.shape[0])
        u0, u1 = max(uu.min() - m, 0), min(uu.max() + m + 1, W)
        box = np.zeros(((v1 - v0) * (u1 - u0), 3), np.float32)
        at = (vv - v0) * (u1 - u0) + (uu - u0)
        start = 0
        for idx, res in colour:  # in order, as one sequential sum (distinct within a pair)
            box[at[start:start + idx.size]] += res.astype(np.float32)
            start += idx.size
        box = box.reshape(v1 - v0, u1 - u0, 3)
        if sig > 0:
            box = cv2.GaussianBlur(box, (0, 0), sig, borderType=cv2.BORDER_REFLECT)
        lin = (gray[v0:v1, u0:u1, None] + box).reshape(v1 - v0, -1)  # one channel for OpenCV
        cv2.max(lin, 0.0, dst=lin)  # np.clip, faster
        cv2.min(lin, 1.0, dst=lin)
        img[v0:v1, u0:u1] = self._encode(lin).reshape(v1 - v0, u1 - u0, 3)
