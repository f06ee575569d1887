"""Fast mode for world views: the closed-loop simulator's renderer (one ray per pixel).

The scene is moved into a frame S' that turns with the camera's heading (z up, origin under
the camera), so the rays in S' stay the same while the robot drives: they are cached, as are
the floor's hits and shading. Each frame, obstacles no pixel ray can meet (outside the view,
behind the camera) are culled, and the others are traced on their pixel rectangles, in float32
on image-shaped ray tables, all at once and nearest first (:mod:`lasercal.sim.render.batch`).
Laser shading (float64, exact re-intersection, shadows) is evaluated only on pixels near the
sheet, and :class:`~lasercal.sim.render.sensor._FastSensor` forms the image. Depth, lit mask
and stripe truth match quality mode (depth to 1e-4 relative, stripe truth to 1e-6 px).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasercal.frames import rotation_z
from lasercal.scene import World
from lasercal.sim.render.batch import (
    _exact_hits,
    _keys,
    _Obstacles,
    _shade_obstacles,
    _trace_obstacles,
    _TurnedPrims,
)
from lasercal.sim.render.config import LaserSpec, RenderConfig
from lasercal.sim.render.optics import _RayField
from lasercal.sim.render.primitives import _MAX_FACES, _Box, _Cylinder, _Floor, _mul, _rowdot, _Wall
from lasercal.sim.render.sensor import _FastSensor, _speckle_factor
from lasercal.sim.render.shading import _Frame, _make_frame, _sheet_light
from lasercal.sim.render.truth import RenderedView, _no_stripe, _stripe_truth

__all__: list[str] = []


@dataclass(frozen=True, eq=False)
class _FloorRays:
    """The pixel rays in S' (image-shaped x, y, z tables) and the floor's hits and shading."""

    key: tuple[float, float, float]  # camera height, floor albedo, light z
    R: NDArray  # the rotation S' <- C the rays were turned with
    d: tuple[NDArray, NDArray, NDArray]
    t: NDArray  # (H, W) ray parameter of the floor hit (inf: none)
    pid: NDArray  # (H, W) 0 on the floor, -1 elsewhere
    gray: NDArray  # (H, W) float32 ambient radiance
    face: NDArray  # (H, W) face id
    trace_key: NDArray  # (H * W,) the floor's hits as trace keys (:func:`~.batch._keys`)


@dataclass(frozen=True, eq=False)
class _SheetBand:
    """Per pixel ray: where it meets the laser plane, and the band around it (frame C)."""

    key: tuple[bytes, float, float, float, float]
    nd: NDArray  # (H, W) ray . plane normal
    t_sheet: NDArray  # (H, W) float32 ray parameter on the plane (inf: none)
    tol: NDArray  # (H, W) float32: |t - t_sheet| < tol <=> within band_sigmas half-widths
    span: slice  # flat pixel indices from the first to the last with tol > 0 (the others: 0)


class _FastWorld:
    """World views of one camera in fast mode; caches the rays, the floor and the sheet band.

    Only the obstacles whose pixel rectangle is not empty are traced and shaded: one in front
    of the camera outside its view, or wholly behind it, holds no pixel's hit
    (:meth:`_RayField.hull_rects`). ``cull=False`` traces every obstacle on every pixel, the
    reference the culled views are tested against.
    """

    def __init__(self, field: _RayField, config: RenderConfig, *, cull: bool = True) -> None:
        self.field, self.config, self.cull = field, config, cull
        H, W = field.camera.height, field.camera.width
        r = field.centres
        self._rnorm = np.sqrt(_rowdot(r, r)).reshape(H, W)
        self._floor: _FloorRays | None = None
        self._band: _SheetBand | None = None
        self._obstacles: _Obstacles | None = None
        self._sensor = _FastSensor(config, H, W)

    def view(self, laser: LaserSpec | None, world: World, T: NDArray, rng: np.random.Generator,
             stripe_truth: bool, rows: tuple[int, int] | None = None) -> RenderedView:
        """Render ``world`` from ``T_world_cam`` (a camera not looking straight up or down).

        ``rows``: render only rows ``v0 .. v1 - 1`` and the target's (see
        :meth:`Renderer.world_view`).
        """
        cfg, H, W = self.config, self.field.camera.height, self.field.camera.width
        fr, prims, rects, z_near, c = self._turned_frame(laser, world, T)
        kept = None if rows is None else self._rendered_rows(rows, rects, prims)
        t, pid, gray, face, coloured = self._obstacle_pass(fr, prims, rects, z_near, c, kept)
        colour = [] if coloured is None else [
            (coloured[0], coloured[1] - gray.ravel()[coloured[0], None])]
        rng_speckle, rng_noise = rng.spawn(2)
        lit = np.zeros(H * W, bool)
        shadow = np.zeros(H * W, bool)
        sdist = None  # the sheet distance map: with the laser on and stripe truth asked for
        if fr.laser is not None:
            sdist, b_idx, las = self._laser(fr, prims, c, t, pid, shadow, stripe_truth)
            lit[b_idx] = las[:, 0] >= cfg.lit_threshold
            colour.append(self._laser_colour(b_idx, las, rng_speckle))
        image = self._sensor.image(gray, colour, rng_noise)
        if sdist is None:
            s_uv, s_p, orient = _no_stripe()
        else:
            s_uv, s_p, orient = _stripe_truth(fr, self.field, sdist.ravel(), face.ravel(), pid,
                                              shadows=cfg.shadows)
        return RenderedView(
            image=image, depth_m=t, lit=lit.reshape(H, W),
            stripe_uv_true=s_uv, stripe_p_cam_true=s_p, stripe_orientation=orient,
            corners_uv_true=None, corners_in_image=None, shadow=shadow.reshape(H, W),
            surface_id=pid, surface_names=prims.obs.names, T_cam_board=None,
            T_world_cam=T, laser_on=fr.laser is not None)

    def _obstacle_pass(self, fr: _Frame, prims: _TurnedPrims, rects: NDArray, z_near: NDArray,
                   c: _FloorRays, kept: tuple[int, int] | None
                   ) -> tuple[NDArray, NDArray, NDArray, NDArray, tuple[NDArray, NDArray] | None]:
        """Every pixel's hit (t, surface id), ambient radiance and face; the target's colour.

        The obstacles with a pixel rectangle, traced and shaded at once, or (without culling)
        each on every pixel; outside the ``kept`` rows, a flat background.
        """
        t, pid = c.t.copy(), c.pid.copy()
        gray, face = c.gray.copy(), c.face.copy()
        if kept is not None:
            rects = rects.copy()
            rects[:, 0] = np.maximum(rects[:, 0], kept[0])
            rects[:, 1] = np.minimum(rects[:, 1], kept[1])
        if self.cull:
            seen = np.flatnonzero((rects[:, 1] > rects[:, 0]) & (rects[:, 3] > rects[:, 2]))
            if seen.size:
                _trace_obstacles(prims, fr.o, seen + 1, rects[seen], z_near[seen], c.d, t, pid,
                                 c.trace_key)
            coloured = _shade_obstacles(prims, fr, seen + 1, rects[seen], c.d, t, pid, gray,
                                        face, self.config)
        else:
            coloured = _one_by_one(fr, c.d, t, pid, gray, face, self.config)
        if kept is not None:
            for a, v in ((t, np.inf), (pid, -1), (gray, self.config.background), (face, -1)):
                a[:kept[0]], a[kept[1]:] = v, v
        return t, pid, gray, face, coloured

    def _rendered_rows(self, rows: tuple[int, int], rects: NDArray, prims: _TurnedPrims
                       ) -> tuple[int, int]:
        """Rows to render for ``rows`` and the target's rectangle, with the blur's reach.

        A pixel of the image depends on the radiance within the Gaussian blur's kernel
        (OpenCV's reaches at most ``ceil(4 sigma)`` pixels), so those rows are rendered too.
        """
        H = self.field.camera.height
        v0, v1 = rows
        if prims.obs.world.target is not None:
            r = rects[prims.obs.n - 1]  # the target is the last obstacle
            if r[1] > r[0] and r[3] > r[2]:
                v0, v1 = min(v0, int(r[0])), max(v1, int(r[1]))
        reach = int(np.ceil(4 * self.config.blur_sigma_px)) + 1
        return max(v0 - reach, 0), min(v1 + reach, H)

    def _turned_frame(self, laser: LaserSpec | None, world: World, T: NDArray
                      ) -> tuple[_Frame, _TurnedPrims, NDArray, NDArray, _FloorRays]:
        """The view in S', its primitives, their pixel rectangles and nearest depths, the rays.

        S' is frame W turned by the camera's heading, its origin under the camera. The
        obstacles' pixel rectangles (n, 4) and nearest depths (n,) follow their surface ids;
        an obstacle's nearest depth is the least z in frame C of its bounding-box corners: no
        pixel ray (z = 1 in frame C) meets it before that ray parameter.
        """
        R, o = T[:3, :3], T[:3, 3]
        psi = float(np.arctan2(R[1, 2], R[0, 2]))
        Rz = rotation_z(psi)
        T_S = np.eye(4)
        T_S[:3, :3] = Rz.T @ R
        T_S[2, 3] = o[2]
        light = np.array(self.config.light_dir_world, dtype=np.float64)
        light = Rz.T @ (light / np.linalg.norm(light))
        if self._obstacles is None or self._obstacles.world is not world:
            self._obstacles = _Obstacles(world)
        obs = self._obstacles
        xy = obs.turned(psi, o[0], o[1])
        R_S, o_S = T_S[:3, :3], T_S[:3, 3]
        near = np.flatnonzero(self.field.sees(*obs.spheres(xy), R_S, o_S))
        corners = obs.corners(xy, psi, near)
        rects = np.zeros((obs.n, 4), np.int64)
        rects[near] = self.field.hull_rects(corners, R_S, o_S, centres=True)
        z_near = np.full(obs.n, np.inf)
        z_near[near] = ((corners - o_S) @ R_S)[..., 2].min(axis=1)
        lo, hi = obs.boxes(xy, psi)
        unbounded = np.full((1, 3), np.inf)  # the floor
        prims = _TurnedPrims(obs, xy, psi)
        fr = _make_frame(prims, T_S, light, laser,
                         boxes=(np.vstack([-unbounded, lo]), np.vstack([unbounded, hi])))
        c = self._floor_rays(T_S[:3, :3], float(o[2]), world.floor_albedo, float(light[2]))
        return fr, prims, rects, z_near, c

    def _floor_rays(self, R_rest: NDArray, oz: float, floor_albedo: float, light_z: float
                    ) -> _FloorRays:
        key = (oz, floor_albedo, light_z)
        old = self._floor
        # np.allclose(old.R, R_rest, rtol=0, atol=1e-9), faster
        if old is not None and old.key == key and np.abs(old.R - R_rest).max() <= 1e-9:
            return old
        H, W = self.field.camera.height, self.field.camera.width
        d = _mul(self.field.centres, R_rest.T)
        dx, dy, dz = (np.ascontiguousarray(d[:, i].reshape(H, W)) for i in range(3))
        t = _Floor(floor_albedo).hit(np.array([0.0, 0.0, oz]), dx, dy, dz)
        pid = np.where(np.isfinite(t), 0, -1).astype(np.int16)
        cfg = self.config
        floor_val = floor_albedo * (cfg.ambient + cfg.light * max(light_z, 0.0))
        gray = np.where(pid == 0, floor_val, cfg.background).astype(np.float32)
        face = np.where(pid == 0, 0, -1).astype(np.int32)
        self._floor = _FloorRays(key, R_rest.copy(), (dx, dy, dz), t, pid, gray, face,
                                 _keys(t.ravel(), pid.ravel()))
        return self._floor

    def _sheet_band(self, sp: LaserSpec) -> _SheetBand:
        cfg = self.config
        key = (sp.plane.n.tobytes(), sp.plane.k, sp.thickness_m, sp.divergence_rad,
               cfg.band_sigmas)
        if self._band is not None and self._band.key == key:
            return self._band
        nd = _mul(self.field.centres, sp.plane.n).reshape(self._rnorm.shape)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_sheet = np.where(nd * sp.plane.k > 0, sp.plane.k / nd, np.inf)
            w = sp.half_width(t_sheet * self._rnorm + np.linalg.norm(np.asarray(sp.origin_cam)))
            tol = 1.05 * cfg.band_sigmas * w / np.abs(nd)  # |s| < band w <=> |t - t_s| < tol
        tol = np.where(np.isfinite(tol), tol, 0).astype(np.float32)
        live = np.flatnonzero(tol > 0)
        span = slice(int(live[0]), int(live[-1]) + 1) if live.size else slice(0, 0)
        self._band = _SheetBand(key, nd, t_sheet.astype(np.float32), tol, span)
        return self._band

    def _laser(self, fr: _Frame, prims: _TurnedPrims, c: _FloorRays, t: NDArray, pid: NDArray,
               shadow: NDArray, want_sdist: bool) -> tuple[NDArray | None, NDArray, NDArray]:
        """Sheet distance of every pixel; laser radiance (before speckle) of the band pixels.

        The band pixels' hits are found again in float64 (``prims`` are ``fr``'s). Sets their
        shadow flags in ``shadow``.
        """
        sp = fr.laser
        assert sp is not None
        band_c = self._sheet_band(sp)
        span = band_c.span  # no pixel outside is in the band (tol 0)
        with np.errstate(invalid="ignore"):
            band = np.abs(t.ravel()[span] - band_c.t_sheet.ravel()[span]) < band_c.tol.ravel()[span]
        s = None
        if want_sdist:
            with np.errstate(invalid="ignore", over="ignore"):
                s = t * band_c.nd - np.float32(sp.plane.k)
        b_idx = span.start + np.flatnonzero(band)
        pid_b = pid.ravel()[b_idx].astype(np.int64)
        d_b = np.column_stack([a.ravel()[b_idx] for a in c.d]).astype(np.float64)
        t_b = _exact_hits(prims, fr, pid_b, d_b)
        pid_b = np.where(np.isfinite(t_b), pid_b, -1)  # a float32 hit at a silhouette's edge
        las, shadow[b_idx] = _sheet_light(fr, d_b, t_b, pid_b, self.config)
        return s, b_idx, las

    def _laser_colour(self, b_idx: NDArray, las: NDArray, rng_speckle: np.random.Generator
                      ) -> tuple[NDArray, NDArray]:
        """The band pixels' laser light with speckle: ``(flat_index, rgb)`` where it is lit."""
        cfg, W = self.config, self.field.camera.width
        if cfg.speckle_contrast > 0 and b_idx.size:
            vb, ub = np.divmod(b_idx, W)
            v0, u0 = vb.min(), ub.min()
            w = ub.max() - u0 + 1
            fac = _speckle_factor((vb.max() - v0 + 1, w), cfg, rng_speckle,
                                  at=(vb - v0) * w + (ub - u0))
            las = las * fac[:, None]
        keep = las[:, 0] > 0
        return b_idx[keep], las[keep].astype(np.float32)


def _one_by_one(fr: _Frame, d: tuple[NDArray, NDArray, NDArray], t: NDArray, pid: NDArray,
                gray: NDArray, face: NDArray, cfg: RenderConfig
                ) -> tuple[NDArray, NDArray] | None:
    """The reference trace and shading: each obstacle's own ``hit`` on every pixel, in order.

    Returns the target's pixels and RGB values, as :func:`_shade_obstacles`.
    """
    obstacles = [(i, fr.prims[i]) for i in range(1, len(fr.prims))]
    for i, prim in obstacles:
        assert isinstance(prim, _Box | _Cylinder | _Wall)  # the obstacles (not the floor)
        ti = prim.hit(fr.o, *d)
        better = ti < t
        t[better], pid[better] = ti[better], i
    coloured = None
    for i, prim in obstacles:
        assert isinstance(prim, _Box | _Cylinder | _Wall)
        mine = pid == i
        val, fc = prim.shade_soa(fr.o, d, np.where(mine, t, 0), fr.light, cfg)
        gray[mine], face[mine] = val[mine], i * _MAX_FACES + fc[mine]
        if isinstance(prim, _Cylinder) and prim.name == "target":
            ratio = prim.albedo / prim.albedo.mean()
            coloured = (np.flatnonzero(mine), (val[mine][:, None] * ratio).astype(np.float32))
    return coloured
