"""The ``peak`` method (presets ``default`` and ``fast``): colour score, adaptive level, centre.

A laser-colour score ``S = C - max(others)`` (``R - max(G, B)`` for a red laser), minus the same
score of a laser-off twin frame when one is given, finds and qualifies the peak of each scanline
(a column for a roughly horizontal stripe, a row for a vertical one, chosen or detected): the
argmax of the (optionally box-smoothed) score, its height above a local background taken at the
window's ends. The centre is measured on a profile: with a twin, the laser channel minus the
twin's (``R_on - R_off``: texture gone, monotonic in the laser light); without one, the score
where the laser channel does not saturate (it cancels grey texture under the stripe) and the
laser channel itself where it does (the score dips where a clipped core whitens; the channel is
a clean plateau): background from the window's ends, an adaptive level ``bg + level * (peak -
bg)``, the run of pixels above it around the peak, and the centre of gravity of the profile above
that level on the run. Where the laser channel saturates (255 within two pixels of the peak, or
250 and more where the score dips: a white core that JPEG or demosaicing reads just below full
scale, whose score peaks on a flank), the centre is instead the midpoint of the two half-height
crossings of the plateau, interpolated on the flanks, so a clipped plateau neither biases nor
quantises it.

Peaks weaker than ``min_peak`` or ``min_snr`` times the robust noise, peaks whose run reaches the
window or the image edge (too wide to measure), and peaks with a second peak beyond the window
within ``ambiguity`` of their height are rejected. It fails on a stripe wider than ``2 *
max_half_width_px`` and on a stripe crossing a scanline twice (only the stronger crossing is
kept, or none when the two are close in strength).

Two engines compute the same results: ``opencv`` (fast) and ``numpy`` (whole-image float64
arithmetic, the reference the benchmark compares against); the per-scanline window code is
shared.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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
    _planes_cv,
)

__all__: list[str] = []

_NEAR_FULL_SCALE = 250  # 8-bit laser channel values this high may be a clipped plateau


def _detect_peak(image: NDArray[np.uint8], off: NDArray[np.uint8] | None,
                 cfg: StripeConfig) -> StripeDetection:
    """The ``peak`` method: fast (OpenCV) or straightforward (numpy) image-wide arithmetic."""
    planes = _planes_np if cfg.engine == "numpy" else _planes_cv
    score: NDArray  # int16 (OpenCV) or float64 (numpy)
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
    return _auto(cfg, lambda o: _peak_pass(_scanlines(score, o), prof, chan, cfg, o, noise,
                                           noise_c, smooth))


def _peak_auto(score: NDArray[np.int16], chan: NDArray, cfg: StripeConfig, noise: float
               ) -> StripeDetection:
    """The method (OpenCV engine, no twin) on a score and laser channel already computed.

    The ``paper`` method takes its scan direction from it.
    """
    return _auto(cfg, lambda o: _peak_pass(_scanlines(score, o), chan, chan, cfg, o, noise, noise,
                                           _smooth_cv))


def _planes_np(image: NDArray[np.uint8], color: str
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`~lasercal.sensing.stripe.core._planes_cv` in float64 numpy arithmetic."""
    if image.ndim == 2 or color == "gray":  # same weights and rounding as cv2.cvtColor
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return gray.astype(np.float64), gray.astype(np.float64)
    img = image.astype(np.float64)
    i = _CHANNEL[color]
    c = img[:, :, i]
    s = c - np.maximum(img[:, :, (i + 1) % 3], img[:, :, (i + 2) % 3])
    return s, c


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
    """Sums of ``k`` pixels along each row, centred, mirrored at the ends (``a`` when 1)."""
    if k == 1:
        return a
    return cv2.boxFilter(a, cv2.CV_32F, (k, 1), normalize=False,
                         borderType=cv2.BORDER_REFLECT_101)  # sums: exact integers


def _smooth_np(a: NDArray, k: int) -> NDArray[np.float64]:
    """:func:`_smooth_cv` in float64 numpy arithmetic."""
    if k == 1:
        return a.astype(np.float64)
    width = a.shape[1]
    padded = np.pad(a.astype(np.float64), ((0, 0), (k // 2, k // 2)), mode="reflect")
    total = padded[:, :width].copy()
    for j in range(1, k):
        total += padded[:, j:j + width]
    return total


def _peak_pass(score: NDArray, prof: NDArray, chan: NDArray, cfg: StripeConfig,
               orientation: Orientation, noise: float, noise_c: float,
               smooth: Callable[[NDArray, int], NDArray]) -> StripeDetection:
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
    sat = _saturated(chan_flat[at[:, c - 2:c + 3]], s_win, c)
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


def _saturated(cs: NDArray, s_win: NDArray[np.float32], c: int) -> NDArray[np.bool_]:
    """Scanlines whose laser channel clips near the peak (window column ``c`` of ``s_win``).

    ``cs`` is the laser channel on the five window columns ``c - 2 .. c + 2``: a saturated run
    holds its peak, or lies within two pixels of it where the other channels clip too (a white
    core: the score dips there and peaks on a flank).
    """
    # maxima of columns, not a reduction along the short axis: numpy is slow at that
    top = np.maximum(np.maximum(np.maximum(cs[:, 0], cs[:, 1]), np.maximum(cs[:, 2], cs[:, 3])),
                     cs[:, 4])
    sat = top >= 255
    j = np.flatnonzero((top >= _NEAR_FULL_SCALE) & ~sat)
    if j.size:  # a plateau just below full scale (JPEG, demosaicing) counts where the score dips
        dip = s_win[j, c - 2:c + 3] < 0.5 * s_win[j, c:c + 1]
        sat[j] = np.any(dip & (cs[j] >= _NEAR_FULL_SCALE), axis=1)
    return sat


@dataclass(frozen=True)
class _Centre:
    ok: NDArray[np.bool_]  # run inside the window and the image, positive weight
    # float32, or float64 where a clipped plateau was measured
    offset: NDArray[np.floating]  # centre relative to the peak, pixels
    var: NDArray[np.floating]  # variance of the offset per unit pixel noise variance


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
        mid, var_mid, keep = _plateau_centre(v[j], bg[j], c, (lim[0][j], lim[1][j]))
        # both flanks inside the window, else the centre of gravity stays
        offset, var = offset.astype(np.float64), var.astype(np.float64)
        offset[j[keep]] = mid[keep]
        var[j[keep]] = var_mid[keep]
    return _Centre(ok, offset, var)


def _plateau_centre(v: NDArray[np.float32], bg: NDArray[np.float32], c: int,
                    lim: tuple[NDArray[np.int_], NDArray[np.int_]]
                    ) -> tuple[NDArray, NDArray, NDArray[np.bool_]]:
    """Midpoint of the half-height crossings of a clipped plateau in the windows ``v``.

    Returns the offsets from window column ``c``, their variances per unit pixel noise
    variance, and whether both flanks lie inside the limits ``lim``.
    """
    # the plateau, not the peak column: where the other channels clip too (a white core)
    # the colour score dips there and peaks on a flank, up to two pixels off the plateau
    anchor = c - 2 + np.argmax(v[:, c - 2:c + 3], axis=1)
    r = np.arange(v.shape[0])
    half = 0.5 * (bg + v[r, anchor])
    lo, hi, touches = _run_at(v > half[:, None], anchor, c, lim)
    a0, a1 = v[r, c + lo - 1], v[r, c + lo]  # outside, inside: left flank
    b0, b1 = v[r, c + hi + 1], v[r, c + hi]
    dl, dr = np.maximum(a1 - a0, 1e-6), np.maximum(b1 - b0, 1e-6)
    mid = 0.5 * ((lo - 1 + (half - a0) / dl) + (hi + 1 - (half - b0) / dr))
    return mid, 0.25 * (1.0 / dl**2 + 1.0 / dr**2), ~touches
