"""Quality mode's adaptive anti-aliasing: super-sample the pixels that need it.

Pixels holding an edge, a texture change or the laser sheet (:func:`_flag_pixels`) are replaced
by the mean of ``supersample``^2 sub-samples; those whose sub-samples saw more than one face or
albedo get ``edge_supersample``^2. Sample positions form a rank-1 lattice (every sample on its
own row and column of the fine grid), shifted per pixel so that residual aliasing does not
correlate between neighbours.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.sim.render.config import RenderConfig
from lasercal.sim.render.optics import _RayField
from lasercal.sim.render.primitives import _mul, _parent_cull, _trace
from lasercal.sim.render.shading import _Frame, _shade, _Shading

__all__: list[str] = []

_CHUNK = 600_000  # sub-samples traced at once (memory bound)


def _sample_pattern(ss: int) -> NDArray[np.float64]:
    """``ss^2`` sub-pixel offsets: the rank-1 lattice ``(i / N, frac(i g / N))`` (N = ss^2).

    The generator ``g`` maximises the smallest distance between samples on the torus, so the
    pattern is evenly spread in 2-D, and every sample has its own row and column of the N x N
    fine grid (edges along either axis resolve to 1/N px, where a regular grid gives 1/ss).
    """
    n = ss * ss
    if n == 1:
        return np.zeros((1, 2))
    i = np.arange(n)
    best, best_g = -1.0, 1
    for g in range(1, n):
        if np.gcd(g, n) != 1:
            continue
        dx = i / n
        dy = (i * g % n) / n
        dx, dy = np.minimum(dx, 1 - dx)[1:], np.minimum(dy, 1 - dy)[1:]
        dmin = float(np.min(dx * dx + dy * dy))
        if dmin > best:
            best, best_g = dmin, g
    return np.column_stack([(i + 0.5) / n - 0.5, ((i * best_g) % n + 0.5) / n - 0.5])


def _flag_pixels(sh: _Shading, H: int, W: int) -> NDArray[np.bool_]:
    """Pixels to super-sample: a face or albedo change nearby, or the laser sheet."""
    face = sh.face_id.reshape(H, W)
    alb = sh.albedo.reshape(H, W)
    s = sh.sdist.reshape(H, W)
    edge = np.zeros((H, W), np.uint8)
    for a, b in (((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                 ((slice(1, None), slice(None)), (slice(None, -1), slice(None)))):
        with np.errstate(invalid="ignore"):
            diff = (face[a] != face[b]) | (np.abs(alb[a] - alb[b]) > 1e-3) | (s[a] * s[b] <= 0)
        edge[a] |= diff
        edge[b] |= diff
    edge |= sh.band.reshape(H, W)
    return cv2.dilate(edge, np.ones((3, 3), np.uint8)).astype(bool).ravel()


def _supersample(field: _RayField, fr: _Frame, idx: NDArray, amb: NDArray, las: NDArray,
                 rects: list[tuple[int, int, int, int] | None], ss: int, cfg: RenderConfig
                 ) -> tuple[NDArray, NDArray, NDArray]:
    """Replace pixels ``idx`` of ``amb`` and ``las`` (in place) by the mean of ``ss``^2 sub-samples.

    Returns the new ambient and laser radiance and the pixels whose sub-samples saw more
    than one face or albedo (edge pixels, refined at a higher rate by the caller).
    """
    W = field.camera.width
    off_uv = _sample_pattern(ss)
    per = max(1, _CHUNK // (ss * ss))
    mixed = []
    for start in range(0, idx.size, per):
        chunk = idx[start:start + per]
        pix = np.column_stack([chunk % W, chunk // W])
        # per-pixel toroidal shift of the lattice (R2 sequence of the pixel index): the
        # pattern's residual aliasing becomes uncorrelated between neighbouring pixels
        shift = np.column_stack([chunk * 0.7548776662466927, chunk * 0.5698402909980532]) % 1
        sub = (off_uv[None] + 0.5 + shift[:, None, :]) % 1 - 0.5
        d = _mul(field.subpixel_rays(chunk, sub), fr.R_S_cam.T)
        parent = np.repeat(pix, ss * ss, axis=0)
        t, pid = _trace(fr.prims, fr.o, d, _parent_cull(rects, parent))
        sh = _shade(fr, fr.o, d, t, pid, cfg)
        amb[chunk] = sh.ambient.reshape(-1, ss * ss, 3).mean(axis=1)
        las[chunk] = sh.laser.reshape(-1, ss * ss, 3).mean(axis=1)
        face = sh.face_id.reshape(-1, ss * ss)
        alb = sh.albedo.reshape(-1, ss * ss)
        mixed.append(chunk[np.any(face != face[:, :1], axis=1)
                           | (np.ptp(alb, axis=1) > 1e-3)])
    return amb, las, np.concatenate(mixed) if mixed else np.zeros(0, np.int64)
