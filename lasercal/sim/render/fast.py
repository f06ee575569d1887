"""Fast mode for world views: the closed-loop simulator's renderer (one ray per pixel).

The scene is moved into a frame S' that turns with the camera's heading (z up, origin under
the camera), so the rays in S' stay the same while the robot drives: they are cached, as are
the floor's hits and shading. Only the obstacles' pixel rectangles are traced each frame, in
float32 on image-shaped ray tables. Laser shading (float64, exact re-intersection, shadows) is
evaluated only on pixels near the sheet, and :class:`~lasercal.sim.render.sensor._FastSensor`
forms the image. Depth, lit mask and stripe truth match quality mode (depth to 1e-4 relative,
stripe truth to 1e-6 px).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasercal.frames import rotation_z
from lasercal.scene import World
from lasercal.sim.render.config import LaserSpec, RenderConfig
from lasercal.sim.render.optics import _RayField
from lasercal.sim.render.primitives import (
    _MAX_FACES,
    _Cylinder,
    _Floor,
    _moved_world,
    _mul,
    _Obstacle,
    _rowdot,
    _world_obstacles,
)
from lasercal.sim.render.sensor import _FastSensor, _speckle_factor
from lasercal.sim.render.shading import _Frame, _make_frame, _shade
from lasercal.sim.render.truth import RenderedView, _no_stripe, _stripe_truth

__all__: list[str] = []

_Rect = tuple[int, int, int, int] | None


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


@dataclass(frozen=True, eq=False)
class _SheetBand:
    """Per pixel ray: where it meets the laser plane, and the band around it (frame C)."""

    key: tuple[bytes, float, float, float, float]
    nd: NDArray  # (H, W) ray . plane normal
    t_sheet: NDArray  # (H, W) float32 ray parameter on the plane (inf: none)
    tol: NDArray  # (H, W) float32: |t - t_sheet| < tol <=> within band_sigmas half-widths


class _FastWorld:
    """World views of one camera in fast mode; caches the rays, the floor and the sheet band."""

    def __init__(self, field: _RayField, config: RenderConfig) -> None:
        self.field, self.config = field, config
        H, W = field.camera.height, field.camera.width
        r = field.centres
        self._rnorm = np.sqrt(_rowdot(r, r)).reshape(H, W)
        self._floor: _FloorRays | None = None
        self._band: _SheetBand | None = None
        self._sensor = _FastSensor(config, H, W)

    def view(self, laser: LaserSpec | None, world: World, T: NDArray, rng: np.random.Generator,
             stripe_truth: bool) -> RenderedView:
        """Render ``world`` from ``T_world_cam`` (a camera not looking straight up or down)."""
        cfg, H, W = self.config, self.field.camera.height, self.field.camera.width
        fr, obstacles, c = self._turned_frame(laser, world, T)
        t, pid = c.t.copy(), c.pid.copy()
        rects = self.field.pixel_rects(fr.prims, fr.R_S_cam, fr.o)
        for i, prim in enumerate(obstacles, start=1):
            _trace_obstacle(fr, prim, i, rects[i], c.d, t, pid)
        gray, face = c.gray.copy(), c.face.copy()
        coloured = [_shade_obstacle(fr, prim, i, rects[i], c.d, t, pid, gray, face, cfg)
                    for i, prim in enumerate(obstacles, start=1)]
        colour = [(f, rgb - gray.ravel()[f, None]) for f, rgb in
                  (item for item in coloured if item is not None)]
        rng_speckle, rng_noise = rng.spawn(2)
        lit = np.zeros(H * W, bool)
        shadow = np.zeros(H * W, bool)
        sdist = np.full(H * W, np.nan, dtype=np.float32)
        if fr.laser is not None:
            s_map, b_idx, las = self._laser(fr, c, t, pid, shadow, stripe_truth)
            if s_map is not None:
                sdist = s_map
            lit[b_idx] = las[:, 0] >= cfg.lit_threshold
            colour.append(self._laser_colour(b_idx, las, rng_speckle))
        image = self._sensor.image(gray, colour, rng_noise)
        if fr.laser is None or not stripe_truth:
            s_uv, s_p, orient = _no_stripe()
        else:
            s_uv, s_p, orient = _stripe_truth(fr, self.field, sdist.ravel(), face.ravel(), pid,
                                              shadows=cfg.shadows)
        return RenderedView(
            image=image, depth_m=t, lit=lit.reshape(H, W),
            stripe_uv_true=s_uv, stripe_p_cam_true=s_p, stripe_orientation=orient,
            corners_uv_true=None, corners_in_image=None, shadow=shadow.reshape(H, W),
            surface_id=pid, surface_names=tuple(p.name for p in fr.prims), T_cam_board=None,
            T_world_cam=T, laser_on=fr.laser is not None)

    def _turned_frame(self, laser: LaserSpec | None, world: World, T: NDArray
                      ) -> tuple[_Frame, list[_Obstacle], _FloorRays]:
        """The view in S' (turned by the camera's heading, origin under it) and the ray cache."""
        R, o = T[:3, :3], T[:3, 3]
        psi = float(np.arctan2(R[1, 2], R[0, 2]))
        Rz = rotation_z(psi)
        T_S = np.eye(4)
        T_S[:3, :3] = Rz.T @ R
        T_S[2, 3] = o[2]
        light = np.array(self.config.light_dir_world, dtype=np.float64)
        light = Rz.T @ (light / np.linalg.norm(light))
        obstacles = _world_obstacles(_moved_world(world, psi, o[0], o[1]))
        fr = _make_frame([_Floor(world.floor_albedo), *obstacles], T_S, light, laser)
        c = self._floor_rays(T_S[:3, :3], float(o[2]), world.floor_albedo, float(light[2]))
        return fr, obstacles, c

    def _floor_rays(self, R_rest: NDArray, oz: float, floor_albedo: float, light_z: float
                    ) -> _FloorRays:
        key = (oz, floor_albedo, light_z)
        old = self._floor
        if old is not None and old.key == key and np.allclose(old.R, R_rest, rtol=0, atol=1e-9):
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
        self._floor = _FloorRays(key, R_rest.copy(), (dx, dy, dz), t, pid, gray, face)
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
        self._band = _SheetBand(key, nd, t_sheet.astype(np.float32),
                                np.where(np.isfinite(tol), tol, 0).astype(np.float32))
        return self._band

    def _laser(self, fr: _Frame, c: _FloorRays, t: NDArray, pid: NDArray, shadow: NDArray,
               want_sdist: bool) -> tuple[NDArray | None, NDArray, NDArray]:
        """Sheet distance of every pixel; laser radiance (before speckle) of the band pixels.

        Sets the shadow flags of the band pixels in ``shadow``.
        """
        sp = fr.laser
        assert sp is not None
        band_c = self._sheet_band(sp)
        with np.errstate(invalid="ignore"):
            band = np.abs(t - band_c.t_sheet) < band_c.tol
        s = None
        if want_sdist:
            with np.errstate(invalid="ignore", over="ignore"):
                s = t * band_c.nd - np.float32(sp.plane.k)
        b_idx = np.flatnonzero(band)
        pid_b = pid.ravel()[b_idx]
        d_b = np.column_stack([a.ravel()[b_idx] for a in c.d]).astype(np.float64)
        t_b = np.full(b_idx.size, np.inf)
        for i in np.unique(pid_b):
            m = pid_b == i
            t_b[m] = fr.prims[i].intersect(fr.o, d_b[m])
        pid_b = np.where(np.isfinite(t_b), pid_b, -1)  # a float32 hit at a silhouette's edge
        sh = _shade(fr, fr.o, d_b, t_b, pid_b, self.config)
        shadow[b_idx] = sh.shadow
        return s, b_idx, sh.laser

    def _laser_colour(self, b_idx: NDArray, las: NDArray, rng_speckle: np.random.Generator
                      ) -> tuple[NDArray, NDArray]:
        """The band pixels' laser light with speckle: ``(flat_index, rgb)`` where it is lit."""
        cfg, W = self.config, self.field.camera.width
        if cfg.speckle_contrast > 0 and b_idx.size:
            vb, ub = np.divmod(b_idx, W)
            v0, u0 = vb.min(), ub.min()
            fac = _speckle_factor((vb.max() - v0 + 1, ub.max() - u0 + 1), cfg, rng_speckle)
            las = las * fac[vb - v0, ub - u0][:, None]
        keep = las[:, 0] > 0
        return b_idx[keep], las[keep].astype(np.float32)


def _trace_obstacle(fr: _Frame, prim: _Obstacle, i: int, rect: _Rect,
                    d: tuple[NDArray, NDArray, NDArray], t: NDArray, pid: NDArray) -> None:
    """Nearer hits of obstacle ``i`` within its pixel rectangle, into ``t`` and ``pid``."""
    v0, v1, u0, u1 = rect or (0, t.shape[0], 0, t.shape[1])
    if v1 <= v0 or u1 <= u0:
        return
    sl = (slice(v0, v1), slice(u0, u1))
    ti = prim.hit(fr.o, d[0][sl], d[1][sl], d[2][sl])
    better = ti < t[sl]
    t[sl][better] = ti[better]
    pid[sl][better] = i


def _shade_obstacle(fr: _Frame, prim: _Obstacle, i: int, rect: _Rect,
                    d: tuple[NDArray, NDArray, NDArray], t: NDArray, pid: NDArray,
                    gray: NDArray, face: NDArray, cfg: RenderConfig
                    ) -> tuple[NDArray, NDArray] | None:
    """Ambient shading of one obstacle's pixels; returns RGB values for coloured ones."""
    H, W = t.shape
    v0, v1, u0, u1 = rect or (0, H, 0, W)
    if v1 <= v0 or u1 <= u0:
        return None
    sl = (slice(v0, v1), slice(u0, u1))
    mine = pid[sl] == i
    if not mine.any():
        return None
    t_sl = np.where(mine, t[sl], 0)
    val, fc = prim.shade_soa(fr.o, (d[0][sl], d[1][sl], d[2][sl]), t_sl, fr.light, cfg)
    gray[sl] = np.where(mine, val, gray[sl])
    face[sl] = np.where(mine, i * _MAX_FACES + fc, face[sl])
    if not isinstance(prim, _Cylinder) or prim.name != "target":  # the one RGB obstacle
        return None
    vv, uu = np.nonzero(mine)
    ratio = prim.albedo / prim.albedo.mean()
    return (vv + v0) * W + (uu + u0), (val[vv, uu][:, None] * ratio).astype(np.float32)
