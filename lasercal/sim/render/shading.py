"""Light at ray hits: ambient plus one directional Lambertian light, and the laser sheet.

The laser's irradiance has a Gaussian profile across the sheet, falls off as ``1/r`` along the
fan (a line laser spreads in one dimension) and as the sheet thickens, carries the Lambert
cosine at the surface, is cut at the fan's edges, and is shadowed: the emitter sits a baseline
away from the camera, so the camera sees laser shadows. :class:`_Frame` holds what one view
needs in its scene frame S; the grid pass, the sub-sample pass and the fast mode share
:func:`_shade`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasercal.sim.render.config import LaserSpec, RenderConfig
from lasercal.sim.render.primitives import _MAX_FACES, _Floor, _mul, _Prim, _rowdot

__all__: list[str] = []


@dataclass(frozen=True, eq=False)
class _Frame:
    """Everything one view needs, in scene frame S."""

    prims: list[_Prim]
    R_S_cam: NDArray
    o: NDArray  # camera centre in S
    light: NDArray  # unit direction toward the light, S
    laser: LaserSpec | None
    e: NDArray  # emitter, S
    n: NDArray  # sheet normal, S
    dirc: NDArray  # fan central direction, S
    e2: NDArray  # in-sheet perpendicular, S
    aabb: list[tuple[NDArray, NDArray] | None]  # per primitive bounding box in S (None: unbounded)


def _make_frame(prims: list[_Prim], T_S_cam: NDArray, light_S: NDArray,
                laser: LaserSpec | None) -> _Frame:
    """The view of ``prims`` from a camera at ``T_S_cam``; a laser switched off is None."""
    R, o = T_S_cam[:3, :3], T_S_cam[:3, 3]
    light = np.asarray(light_S, dtype=np.float64)
    light = light / np.linalg.norm(light)
    if laser is not None and not laser.on:
        laser = None
    boxes = [None if (b := p.bounds()) is None else (b.min(axis=0), b.max(axis=0))
             for p in prims]
    if laser is None:
        z = np.zeros(3)
        return _Frame(prims, R, o, light, None, z, z, z, z, boxes)
    return _Frame(prims, R, o, light, laser, R @ laser.origin_cam + o, R @ laser.plane.n,
                  R @ laser.direction_cam, R @ laser._e2, boxes)


@dataclass(frozen=True, eq=False)
class _Shading:
    ambient: NDArray  # (N, 3) radiance without the laser
    laser: NDArray  # (N, 3) laser radiance before speckle
    sdist: NDArray  # (N,) signed distance to the sheet (NaN: no hit or laser off)
    face_id: NDArray  # (N,) prim * _MAX_FACES + face, -1 none
    albedo: NDArray  # (N,) mean albedo
    band: NDArray  # (N,) bool: near the sheet
    shadow: NDArray  # (N,) bool


def _sheet_distance(fr: _Frame, o: NDArray, d: NDArray, t: NDArray, pid: NDArray,
                    cfg: RenderConfig) -> tuple[NDArray, NDArray]:
    """Signed distance of every hit to the sheet (NaN: no hit or laser off) and the band mask."""
    sdist = np.full(len(d), np.nan)
    band = np.zeros(len(d), bool)
    if fr.laser is None:
        return sdist, band
    hit = np.flatnonzero(pid >= 0)
    dh = d[hit]
    s = (t[hit] * _mul(dh, fr.n) + (o - fr.e) @ fr.n).astype(np.float64)
    sdist[hit] = s
    sp = fr.laser
    rng_max = t[hit] * np.sqrt(_rowdot(dh, dh)) + np.linalg.norm(fr.e - fr.o)
    band[hit] = np.abs(s) < cfg.band_sigmas * (sp.thickness_m + sp.divergence_rad * rng_max)
    return sdist, band


def _shade(fr: _Frame, o: NDArray, d: NDArray, t: NDArray, pid: NDArray,
           cfg: RenderConfig) -> _Shading:
    """Ambient and laser radiance of every ray's hit, and the per-ray truth the passes need."""
    n_rays, dt = len(d), d.dtype
    amb = np.empty((n_rays, 3), dtype=dt)
    amb[:] = cfg.background
    albedo = np.zeros(n_rays, dtype=dt)
    face_id = np.full(n_rays, -1, dtype=np.int32)
    las = np.zeros((n_rays, 3), dtype=dt)
    shadow = np.zeros(n_rays, bool)
    sdist, band = _sheet_distance(fr, o, d, t, pid, cfg)
    light = fr.light.astype(dt)
    near: list[tuple[NDArray, ...]] = []
    for i, prim in enumerate(fr.prims):
        idx = np.flatnonzero(pid == i)
        if idx.size == 0:
            continue
        d_i = d[idx]
        p = o + t[idx, None] * d_i
        nrm, alb, face = prim.surface(p, d_i)
        shade = cfg.ambient + cfg.light * np.maximum(_mul(nrm, light), 0)
        amb[idx] = alb * shade[:, None]
        albedo[idx] = alb[:, 0] if prim.name != "target" else alb.mean(axis=1)
        face_id[idx] = i * _MAX_FACES + face
        b = band[idx]
        if np.any(b):
            d_b = d_i[b].astype(np.float64)
            t_b = t[idx[b]].astype(np.float64)
            if dt != np.float64:  # float32 hits are not exact enough for the shadow test
                t_b = prim.intersect(fr.o, d_b)
            p_b = fr.o + np.where(np.isfinite(t_b), t_b, 0)[:, None] * d_b
            near.append((idx[b], p_b, nrm[b].astype(np.float64), alb[b]))
    if near:  # all primitives' points near the sheet at once (one shadow test)
        assert fr.laser is not None  # points near the sheet exist only with the laser on
        idx_b, p_b, n_b, a_b = (np.concatenate(x) for x in zip(*near, strict=True))
        e_las, shadow_b = _laser(fr, p_b, n_b, cfg)
        las[idx_b] = a_b * np.asarray(fr.laser.color_rgb) * e_las[:, None]
        shadow[idx_b] = shadow_b
    return _Shading(amb, las, sdist, face_id, albedo, band, shadow)


def _in_fan(fr: _Frame, q: NDArray) -> NDArray:
    """Points ``e + q`` within the fan's angle of its central direction (laser on)."""
    assert fr.laser is not None
    ang = np.arctan2(_mul(q, fr.e2), _mul(q, fr.dirc))
    return np.abs(ang) <= np.deg2rad(fr.laser.fan_deg) / 2


def _occluded(fr: _Frame, q: NDArray) -> NDArray:
    """Segment from the emitter to ``e + q`` blocked by a primitive (self-hit at t = 1 excluded)."""
    blocked = np.zeros(len(q), bool)
    seg_lo = np.minimum(fr.e, fr.e + q)
    seg_hi = np.maximum(fr.e, fr.e + q)
    for prim, box in zip(fr.prims, fr.aabb, strict=True):
        if box is None:  # the floor: the emitter above it sees every point on or above it
            if fr.e[2] > 0 and isinstance(prim, _Floor):
                continue
            cand = np.arange(len(q))
        else:  # only segments whose bounding box meets the primitive's
            lo, hi = box
            cand = np.flatnonzero((seg_hi[:, 0] >= lo[0]) & (seg_lo[:, 0] <= hi[0])
                                  & (seg_hi[:, 1] >= lo[1]) & (seg_lo[:, 1] <= hi[1])
                                  & (seg_hi[:, 2] >= lo[2]) & (seg_lo[:, 2] <= hi[2]))
        if cand.size:
            t = prim.intersect(fr.e, q[cand])
            blocked[cand] |= (t > 1e-6) & (t < 1 - 1e-6)
    return blocked


def _laser(fr: _Frame, p: NDArray, normal: NDArray, cfg: RenderConfig
           ) -> tuple[NDArray, NDArray]:
    """Laser irradiance times the Lambert cosine at points near the sheet; and their shadow flag.

    Gaussian profile ``exp(-2 s^2 / w(r)^2)`` across the sheet, ``1 / r`` along the fan (a line
    laser spreads in one dimension), ``w(1 m) / w(r)`` across it, Lambert cosine at the surface.
    """
    sp = fr.laser
    assert sp is not None
    q = p - fr.e
    r = np.maximum(np.linalg.norm(q, axis=1), 0.05)
    s = _mul(q, fr.n)
    w = sp.half_width(r)
    cos_i = np.maximum(_rowdot(normal, -q) / r, 0.0)
    e = sp.power / r * (sp.half_width(np.float64(1.0)) / w) * np.exp(-2 * (s / w) ** 2) * cos_i
    ok = _in_fan(fr, q) & (cos_i > 0)
    shadow = np.zeros(len(p), bool)
    test = ok & ((e > 1e-5) | (np.abs(s) < w))  # light that could matter, or the shadow truth
    if cfg.shadows and np.any(test):
        occ = np.zeros(len(p), bool)
        occ[test] = _occluded(fr, q[test])
        shadow = occ & (np.abs(s) < w)
        ok &= ~occ
    return np.where(ok, e, 0.0), shadow
