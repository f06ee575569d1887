"""Light at ray hits: ambient plus one directional Lambertian light, and the laser sheet.

The laser's irradiance has a Gaussian profile across the sheet, falls off as ``1/r`` along the
fan (a line laser spreads in one dimension) and as the sheet thickens, carries the Lambert
cosine at the surface, is cut at the fan's edges, and is shadowed: the emitter sits a baseline
away from the camera, so the camera sees laser shadows. :class:`_Frame` holds what one view
needs in its scene frame S; the grid pass, the sub-sample pass and the fast mode share
:func:`_shade`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasercal.sim.render.config import LaserSpec, RenderConfig
from lasercal.sim.render.primitives import (
    _MAX_FACES,
    _Cylinder,
    _cylinder_hit,
    _cylinder_params,
    _cylinder_surface,
    _Floor,
    _mul,
    _Prim,
    _rowdot,
    _take,
)

__all__: list[str] = []


@dataclass(frozen=True, eq=False)
class _Frame:
    """Everything one view needs, in scene frame S."""

    prims: Sequence[_Prim]  # a list, or fast mode's obstacles built when first asked for
    R_S_cam: NDArray
    o: NDArray  # camera centre in S
    light: NDArray  # unit direction toward the light, S
    laser: LaserSpec | None
    e: NDArray  # emitter, S
    n: NDArray  # sheet normal, S
    dirc: NDArray  # fan central direction, S
    e2: NDArray  # in-sheet perpendicular, S
    box_lo: NDArray  # (n_prims, 3) bounding box of each primitive in S (-inf, inf: unbounded)
    box_hi: NDArray  # (n_prims, 3)


def _bounding_boxes(prims: Sequence[_Prim]) -> tuple[NDArray, NDArray]:
    """Each primitive's axis-aligned bounding box in S, (n, 3) twice; unbounded: -inf, inf."""
    lo = np.full((len(prims), 3), -np.inf)
    hi = np.full((len(prims), 3), np.inf)
    for i, p in enumerate(prims):
        b = p.bounds()
        if b is not None:
            lo[i], hi[i] = b.min(axis=0), b.max(axis=0)
    return lo, hi


def _make_frame(prims: Sequence[_Prim], T_S_cam: NDArray, light_S: NDArray,
                laser: LaserSpec | None, *,
                boxes: tuple[NDArray, NDArray] | None = None) -> _Frame:
    """The view of ``prims`` from a camera at ``T_S_cam``; a laser switched off is None.

    ``boxes``: the primitives' bounding boxes when known (else from their ``bounds``).
    """
    R, o = T_S_cam[:3, :3], T_S_cam[:3, 3]
    light = np.asarray(light_S, dtype=np.float64)
    light = light / np.linalg.norm(light)
    if laser is not None and not laser.on:
        laser = None
    lo, hi = _bounding_boxes(prims) if boxes is None else boxes
    if laser is None:
        z = np.zeros(3)
        return _Frame(prims, R, o, light, None, z, z, z, z, lo, hi)
    return _Frame(prims, R, o, light, laser, R @ laser.origin_cam + o, R @ laser.plane.n,
                  R @ laser.direction_cam, R @ laser._e2, lo, hi)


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
    dh, th = (d, t) if hit.size == len(d) else (d[hit], t[hit])  # all hit: no copies
    s = (th * _mul(dh, fr.n) + (o - fr.e) @ fr.n).astype(np.float64)
    sdist[hit] = s
    sp = fr.laser
    rng_max = th * np.sqrt(_rowdot(dh, dh)) + np.linalg.norm(fr.e - fr.o)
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
    for i in np.unique(pid[pid >= 0]).tolist():  # the primitives hit, in index order
        prim = fr.prims[i]
        idx = np.flatnonzero(pid == i)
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


def _sheet_light(fr: _Frame, d: NDArray, t: NDArray, pid: NDArray, cfg: RenderConfig
                 ) -> tuple[NDArray, NDArray]:
    """Laser radiance (N, 3) before speckle and shadow flags of float64 hits near the sheet.

    :func:`_shade`'s laser part alone (the same arithmetic), for fast mode's band pixels.
    """
    las = np.zeros((len(d), 3))
    shadow = np.zeros(len(d), bool)
    _, band = _sheet_distance(fr, fr.o, d, t, pid, cfg)
    near: list[tuple[NDArray, ...]] = []
    ids = np.unique(pid[band]).tolist()
    cylinders = [i for i in ids if isinstance(fr.prims[i], _Cylinder)]
    if len(cylinders) > 1:  # their points at once: the same numbers as each one's surface
        near.append(_near_cylinders(fr, d, t, band, pid, cylinders))
        ids = [i for i in ids if i not in cylinders]
    for i in ids:
        idx = np.flatnonzero(band & (pid == i))
        d_i, t_i = d[idx], t[idx]
        nrm, alb, _ = fr.prims[i].surface(fr.o + t_i[:, None] * d_i, d_i)
        p_b = fr.o + np.where(np.isfinite(t_i), t_i, 0)[:, None] * d_i
        near.append((idx, p_b, nrm.astype(np.float64), alb))
    if near:
        assert fr.laser is not None  # points near the sheet exist only with the laser on
        idx_b, p_b, n_b, a_b = (np.concatenate(x) for x in zip(*near, strict=True))
        e_las, shadow_b = _laser(fr, p_b, n_b, cfg)
        las[idx_b] = a_b * np.asarray(fr.laser.color_rgb) * e_las[:, None]
        shadow[idx_b] = shadow_b
    return las, shadow


def _near_cylinders(fr: _Frame, d: NDArray, t: NDArray, band: NDArray, pid: NDArray,
                    ids: list[int]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """:func:`_sheet_light`'s indices, points, normals and albedos of cylinders ``ids``' hits.

    Each point's cylinder is looked up (the numbers its ``surface`` gives, all at once).
    """
    cyl = [p for p in (fr.prims[i] for i in ids) if isinstance(p, _Cylinder)]
    assert len(cyl) == len(ids)  # the caller picked the cylinders
    slot = np.full(len(fr.prims), -1)
    slot[ids] = np.arange(len(ids))
    idx = np.flatnonzero(band)  # hits (pid >= 0) only
    idx = idx[slot[pid[idx]] >= 0]
    k = slot[pid[idx]]
    d_i, t_i = d[idx], t[idx]
    nrm, alb, _ = _cylinder_surface(
        fr.o + t_i[:, None] * d_i, np.array([c.c for c in cyl])[k],
        np.array([c.r for c in cyl])[k], np.array([c.height for c in cyl])[k],
        np.array([c.albedo for c in cyl])[k])
    p_b = fr.o + np.where(np.isfinite(t_i), t_i, 0)[:, None] * d_i
    return idx, p_b, nrm.astype(np.float64), alb


def _in_fan(fr: _Frame, q: NDArray) -> NDArray:
    """Points ``e + q`` within the fan's angle of its central direction (laser on)."""
    assert fr.laser is not None
    ang = np.arctan2(_mul(q, fr.e2), _mul(q, fr.dirc))
    return np.abs(ang) <= np.deg2rad(fr.laser.fan_deg) / 2


def _occluded(fr: _Frame, q: NDArray) -> NDArray:
    """Segment from the emitter to ``e + q`` blocked by a primitive (self-hit at t = 1 excluded).

    Only primitives whose bounding box meets a segment's are intersected with it (and only
    those meeting all segments' box are looked at); the cylinders' segments in one call of
    their hit kernel.
    """
    blocked = np.zeros(len(q), bool)
    if len(q) == 0:
        return blocked
    seg_lo = np.minimum(fr.e, fr.e + q)
    seg_hi = np.maximum(fr.e, fr.e + q)
    # the box of all segments, column by column (numpy reduces (N, 3) along axis 0 slowly)
    a = [seg_lo[:, k].min() for k in range(3)]
    b = [seg_hi[:, k].max() for k in range(3)]
    lo_all, hi_all = fr.box_lo, fr.box_hi
    meets = ((hi_all[:, 0] >= a[0]) & (lo_all[:, 0] <= b[0]) & (hi_all[:, 1] >= a[1])
             & (lo_all[:, 1] <= b[1]) & (hi_all[:, 2] >= a[2]) & (lo_all[:, 2] <= b[2]))
    cylinders: list[tuple[int, _Cylinder]] = []
    for i in np.flatnonzero(meets).tolist():
        prim, lo, hi = fr.prims[i], fr.box_lo[i], fr.box_hi[i]
        if isinstance(prim, _Cylinder):
            cylinders.append((i, prim))
            continue
        if not np.all(np.isfinite(lo)):  # the floor: the emitter above it sees every point on
            if fr.e[2] > 0 and isinstance(prim, _Floor):  # or above it
                continue
            cand = np.arange(len(q))
        else:
            cand = np.flatnonzero((seg_hi[:, 0] >= lo[0]) & (seg_lo[:, 0] <= hi[0])
                                  & (seg_hi[:, 1] >= lo[1]) & (seg_lo[:, 1] <= hi[1])
                                  & (seg_hi[:, 2] >= lo[2]) & (seg_lo[:, 2] <= hi[2]))
        if cand.size:
            t = prim.intersect(fr.e, q[cand])
            blocked[cand] |= (t > 1e-6) & (t < 1 - 1e-6)
    if cylinders:
        blocked |= _cylinders_block(fr, q, seg_lo, seg_hi, cylinders)
    return blocked


def _cylinders_block(fr: _Frame, q: NDArray, seg_lo: NDArray, seg_hi: NDArray,
                     cylinders: list[tuple[int, _Cylinder]]) -> NDArray:
    """Segments (boxes ``seg_lo``, ``seg_hi``) blocked by the cylinders ``(index, prim)``.

    Each cylinder against the segments whose box meets its box, all pairs in one call of the
    hit kernel.
    """
    ids = [i for i, _ in cylinders]
    lo, hi = fr.box_lo[ids][:, :, None], fr.box_hi[ids][:, :, None]  # (k, 3, 1)
    meets = ((seg_hi[:, 0] >= lo[:, 0]) & (seg_lo[:, 0] <= hi[:, 0])
             & (seg_hi[:, 1] >= lo[:, 1]) & (seg_lo[:, 1] <= hi[:, 1])
             & (seg_hi[:, 2] >= lo[:, 2]) & (seg_lo[:, 2] <= hi[:, 2]))  # (k, N)
    owner, seg = np.nonzero(meets)
    blocked = np.zeros(len(q), bool)
    if seg.size:
        p = _cylinder_params(fr.e, np.array([c.c for _, c in cylinders]),
                             np.array([c.r**2 for _, c in cylinders]),
                             np.array([c.height for _, c in cylinders]), q.dtype)
        t = _cylinder_hit(_take(p, owner), q[seg, 0], q[seg, 1], q[seg, 2])
        blocked[seg[(t > 1e-6) & (t < 1 - 1e-6)]] = True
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
    r = np.maximum(np.sqrt(_rowdot(q, q)), 0.05)  # np.linalg.norm's numbers, faster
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
