"""The ``paper`` method: the RGB window of eq 1-3 and the Hough transform of eq 4.

The method of "Real-Time Obstacle Avoidance by Visually Recognizing Laser Patterns", for
comparison: the fixed RGB window of eq 1-3 and the Hough transform of eq 4 (``cv2.HoughLinesP``
on the window's mask). Mask pixels within ``hough_snap_px`` of a Hough segment are identified as
that line, which gives one point per scanline it crosses; the other mask pixels are kept as
points (their mean per scanline), as the paper does. A scanline may then hold more than one
point. The scan direction is the ``peak`` method's on the colour score.

On real images the stripe core saturates (``R = 255``) and the window rejects it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import cast  # cv2's stubs give no dtype (MatLike)

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.errors import InputImageError
from lasercal.sensing.stripe.config import StripeConfig
from lasercal.sensing.stripe.core import (
    Orientation,
    StripeDetection,
    _line_from_segment,
    _noise,
    _planes_cv,
)
from lasercal.sensing.stripe.peak import _peak_auto

__all__: list[str] = []


def _detect_paper(image: NDArray[np.uint8], cfg: StripeConfig) -> StripeDetection:
    """The paper's method: the window's mask, its Hough segments, their points and loose ones."""
    if image.ndim == 2:
        raise InputImageError("image: the paper method (RGB window, eq 1-3) needs an RGB image")
    mask = _rgb_window(image, cfg.rgb_window)
    score, chan = _planes_cv(image, cfg.color)
    noise = _noise(score, cfg.noise_step)
    peak_cfg = replace(cfg, method="peak", profile_lag=0)
    orientation = _peak_auto(score, chan, peak_cfg, noise).orientation
    found = cv2.HoughLinesP(mask, 1.0, np.pi / 180.0, int(cfg.hough_threshold),
                            minLineLength=cfg.hough_min_length_px,
                            maxLineGap=cfg.hough_max_gap_px)
    segs = np.zeros((0, 4)) if found is None else found.reshape(-1, 4).astype(np.float64)
    v, u = np.nonzero(mask)
    scan, along = (u, v) if orientation == "horizontal" else (v, u)
    line_id = _nearest_line(np.column_stack([u, v]).astype(np.float64), segs, cfg.hough_snap_px)
    parts = [_free_points(scan[line_id < 0], along[line_id < 0].astype(np.float64))]
    for i, seg in enumerate(segs):
        parts.append(_line_points(np.unique(scan[line_id == i]), seg, orientation))
    sc, ce, var, st = _sorted_points(parts)
    uv = (np.column_stack([sc, ce]) if orientation == "horizontal"
          else np.column_stack([ce, sc])).astype(np.float64)
    lines = tuple(_line_from_segment(s, int(np.count_nonzero(line_id == i)))
                  for i, s in enumerate(segs))
    n_scan = mask.shape[1] if orientation == "horizontal" else mask.shape[0]
    return StripeDetection(uv=uv, sigma_px=np.sqrt(var + cfg.sigma_floor_px**2), strength=st,
                           orientation=orientation, n_scanlines=int(n_scan), lines=lines,
                           noise=noise)


def _rgb_window(image: NDArray[np.uint8],
                window: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
                ) -> NDArray[np.uint8]:
    """Eq 1-3: 255 where every channel lies inside its open interval, else 0."""
    (r0, r1), (g0, g1), (b0, b1) = window
    # eq 1-3 are strict inequalities: lo < value < hi, i.e. lo + 1 .. hi - 1 on integers
    lower, upper = np.array([r0 + 1, g0 + 1, b0 + 1]), np.array([r1 - 1, g1 - 1, b1 - 1])
    return cast("NDArray[np.uint8]", cv2.inRange(image, lower, upper))


def _sorted_points(parts: list[tuple[NDArray, ...]]) -> tuple[NDArray, ...]:
    """Scanlines, centres, variances and strengths of all parts, by scanline then centre."""
    sc, ce, var, st = (np.concatenate([p[k] for p in parts]) for k in range(4))
    order = np.lexsort((ce, sc))
    return sc[order], ce[order], var[order], st[order]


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
