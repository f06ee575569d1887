"""Ground-truth renderer: what the camera of a camera + line-laser rig sees, with exact truth.

A vectorised ray tracer. Each pixel's ray comes from :meth:`lasercal.camera.Camera.rays`, so the
image has exactly the camera model's lens distortion, plus an extra sensor tilt the model does not
have (``RenderConfig.sensor_tilt_deg``). Rays meet the scene's primitives (checkerboard, floor,
boxes, vertical cylinders, walls, the target post); the nearest hit gives depth, normal and albedo.
Light is ambient plus one directional Lambertian light; the laser adds a Gaussian sheet profile,
``1/r`` fall-off, the Lambert cosine at the surface, a fan, and shadows (the emitter sits a
baseline away from the camera, so it casts shadows the camera sees). Speckle multiplies the laser
light; then the optics blur, the sensor adds shot and read noise, applies gamma, quantises to 8 bits
and saturates. Quality mode super-samples every pixel that holds an edge, a texture change or the
laser sheet; fast mode shoots one cached ray per pixel. See ``docs/renderer.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.camera import Camera
from lasercal.errors import ConfigError
from lasercal.scene import Checkerboard, World
from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec, RenderConfig

__all__ = [
    "RenderedView",
    "Renderer",
    "cast_rays",
    "render_board_view",
    "render_world_view",
    "sensor_tilt_homography",
]

_MAX_FACES = 8  # face ids: primitive index * _MAX_FACES + face
_CHUNK = 600_000  # sub-samples traced at once in quality mode (memory bound)


# --------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True, eq=False)
class RenderedView:
    """One rendered image with its truth.

    Attributes
    ----------
    image : (H, W, 3) uint8, RGB
    depth_m : (H, W) float32
        z in frame C of the surface seen at each pixel centre, metres (inf where nothing).
    lit : (H, W) bool
        Pixels whose laser radiance (red, super-sampled, before speckle/blur/noise) reaches
        ``RenderConfig.lit_threshold``; all False with the laser off.
    stripe_uv_true : (M, 2) float64
        True stripe centres: for a roughly horizontal stripe, in each column ``u`` (integer) the
        sub-pixel row where the visible surface crosses the laser plane (a vertical stripe
        swaps the roles). Crossings on depth discontinuities, in shadow or out of the fan are
        left out; a column may hold more than one. Empty with the laser off.
    stripe_p_cam_true : (M, 3) float64
        The 3-D point of each true centre, frame C, metres (on the surface and on the plane).
    stripe_orientation : str
        ``"horizontal"`` or ``"vertical"``.
    corners_uv_true : (N, 2) float64 or None
        Board views: the board's inner corners in the image, OpenCV order (NaN if behind the
        camera).
    corners_in_image : (N,) bool or None
        Corners inside the image and in front of the camera.
    shadow : (H, W) bool
        Pixel centres within the sheet's 1/e^2 half-width, inside the fan and facing the
        emitter, but occluded from it (laser shadows the camera sees).
    surface_id : (H, W) int16
        Index of the primitive seen at each pixel centre (-1: nothing); see ``surface_names``.
    surface_names : tuple of str
        Name of each primitive (``"board"``, ``"floor"``, ``"box0"``, ``"cylinder1"``, ...).
    T_cam_board : (4, 4) float array or None
    T_world_cam : (4, 4) float array or None
    laser_on : bool
    """

    image: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    lit: NDArray[np.bool_]
    stripe_uv_true: NDArray[np.float64]
    stripe_p_cam_true: NDArray[np.float64]
    stripe_orientation: str
    corners_uv_true: NDArray[np.float64] | None
    corners_in_image: NDArray[np.bool_] | None
    shadow: NDArray[np.bool_]
    surface_id: NDArray[np.int16]
    surface_names: tuple[str, ...]
    T_cam_board: NDArray[np.float64] | None
    T_world_cam: NDArray[np.float64] | None
    laser_on: bool


# --------------------------------------------------------------------------------------------
# Primitives (scene frame S: frame C for board views, frame W for world views)


class _Prim(Protocol):
    name: str

    def bounds(self) -> NDArray[np.float64] | None: ...

    def intersect(self, o: NDArray, d: NDArray) -> NDArray: ...

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]: ...


def _mul(a: NDArray, M: NDArray) -> NDArray:
    """``a @ M`` for tall ``a`` (N, k) by columns: avoids BLAS threads on tiny inner dimensions."""
    M = np.asarray(M)
    cols = [a[:, 0] * a.dtype.type(M[0, j]) if M.ndim == 2 else a[:, 0] * a.dtype.type(M[0])
            for j in range(M.shape[1] if M.ndim == 2 else 1)]
    for i in range(1, M.shape[0]):
        for j in range(len(cols)):
            cols[j] = cols[j] + a[:, i] * a.dtype.type(M[i, j] if M.ndim == 2 else M[i])
    return np.stack(cols, axis=1) if M.ndim == 2 else cols[0]


def _rowdot(a: NDArray, b: NDArray) -> NDArray:
    """Row-wise dot product of two (N, k) arrays."""
    out = a[:, 0] * b[:, 0]
    for i in range(1, a.shape[1]):
        out = out + a[:, i] * b[:, i]
    return out


def _gray(a: float, n: int, dtype: type) -> NDArray:
    return np.full((n, 3), a, dtype=dtype)


def _facing(normal: NDArray, d: NDArray) -> NDArray:
    """Flip normals to face the incoming ray."""
    flip = _rowdot(normal, d) > 0
    normal[flip] *= -1
    return normal


def _positive(t: NDArray) -> NDArray:
    return np.where(np.isfinite(t) & (t > 0), t, np.inf)


class _Floor:
    """The floor z = 0 of frame W (infinite)."""

    def __init__(self, albedo: float) -> None:
        self.name, self.albedo = "floor", float(albedo)

    def bounds(self) -> None:
        return None

    def intersect(self, o: NDArray, d: NDArray) -> NDArray:
        return self.hit(o, d[:, 0], d[:, 1], d[:, 2])

    def hit(self, o: NDArray, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return _positive(dz.dtype.type(-o[2]) / dz)

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        n = np.zeros_like(p)
        n[:, 2] = 1.0
        return n, _gray(self.albedo, len(p), p.dtype), np.zeros(len(p), np.int16)


class _Board:
    """A checkerboard with its margin; frame B given by ``T_S_board``."""

    def __init__(self, board: Checkerboard, T_S_board: NDArray) -> None:
        self.name, self.board = "board", board
        self.R, self.c = T_S_board[:3, :3], T_S_board[:3, 3]
        self.n = self.R[:, 2]
        self.ext = board.extent_board()

    def bounds(self) -> NDArray:
        x0, x1, y0, y1 = self.ext
        xy = np.array([[x0, y0, 0], [x1, y0, 0], [x0, y1, 0], [x1, y1, 0]])
        return xy @ self.R.T + self.c

    def intersect(self, o: NDArray, d: NDArray) -> NDArray:
        n = self.n.astype(d.dtype)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = _positive(((self.c - o) @ n) / _mul(d, n))
        hit = np.isfinite(t)
        xy = _mul((o - self.c) + t[hit, None] * d[hit], self.R[:, :2])
        x0, x1, y0, y1 = self.ext
        inside = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        t[np.flatnonzero(hit)[~inside]] = np.inf
        return t

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        xy = _mul(p - self.c, self.R[:, :2])
        a = np.nan_to_num(self.board.albedo_at(np.asarray(xy, np.float64)), nan=self.board.white)
        n = _facing(np.broadcast_to(self.n, p.shape).astype(p.dtype), d)
        return n, np.repeat(a[:, None], 3, axis=1).astype(p.dtype), np.zeros(len(p), np.int16)


class _Box:
    """A box standing on the floor, yawed about z."""

    def __init__(self, name: str, center: tuple[float, float], size: tuple[float, float, float],
                 yaw: float, albedo: float) -> None:
        self.name, self.albedo = name, float(albedo)
        self.h = np.array(size, dtype=np.float64) / 2
        self.c = np.array([center[0], center[1], self.h[2]])
        cz, sz = np.cos(yaw), np.sin(yaw)
        self.R = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])  # local -> S

    def bounds(self) -> NDArray:
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        return (signs * self.h) @ self.R.T + self.c

    def intersect(self, o: NDArray, d: NDArray) -> NDArray:
        return self.hit(o, d[:, 0], d[:, 1], d[:, 2])

    def hit(self, o: NDArray, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
        """Slab method in the box's frame; arrays of any shape (structure of arrays)."""
        f = dx.dtype.type
        c, s_ = self.R[0, 0], self.R[1, 0]
        o_l = (o - self.c) @ self.R
        t_near = t_far = None
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for d_l, o_a, h in ((dx * f(c) + dy * f(s_), o_l[0], self.h[0]),
                                (dy * f(c) - dx * f(s_), o_l[1], self.h[1]),
                                (dz, o_l[2], self.h[2])):
                inv = 1 / d_l
                t1 = (f(-h - o_a)) * inv
                t2 = (f(h - o_a)) * inv
                lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
                t_near = lo if t_near is None else np.maximum(t_near, lo)
                t_far = hi if t_far is None else np.minimum(t_far, hi)
            return np.where((t_far >= t_near) & (t_near > 0), t_near, f(np.inf))

    def shade_soa(self, o: NDArray, d: tuple, t: NDArray, light: NDArray, cfg: RenderConfig
                  ) -> tuple[NDArray, NDArray]:
        """Ambient radiance and face of hits (structure of arrays); faces are flat."""
        f = t.dtype.type
        c, s_ = self.R[0, 0], self.R[1, 0]
        px, py, pz = (f(o[k] - self.c[k]) + t * d[k] for k in range(3))
        lx, ly = px * f(c) + py * f(s_), py * f(c) - px * f(s_)
        ax, ay, az = np.abs(lx) / f(self.h[0]), np.abs(ly) / f(self.h[1]), np.abs(pz) / f(self.h[2])
        face = np.where((ax >= ay) & (ax >= az), (lx > 0).astype(np.int32),
                        np.where(ay >= az, 2 + (ly > 0), 4 + (pz > 0)))
        normals = np.array([[-c, -s_, 0], [c, s_, 0], [s_, -c, 0], [-s_, c, 0], [0, 0, -1],
                            [0, 0, 1]])
        shade = self.albedo * (cfg.ambient + cfg.light * np.maximum(normals @ light, 0))
        return shade.astype(t.dtype)[face], face

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        p_l = _mul(p - self.c, self.R)
        axis = np.argmax(np.abs(p_l) / self.h, axis=1)
        sign = np.sign(p_l[np.arange(len(p)), axis])
        n_l = np.zeros_like(p)
        n_l[np.arange(len(p)), axis] = sign
        face = (2 * axis + (sign > 0)).astype(np.int16)
        return _mul(n_l, self.R.T), _gray(self.albedo, len(p), p.dtype), face


class _Cylinder:
    """A vertical cylinder on the floor, with a top cap; RGB albedo (the target is one)."""

    def __init__(self, name: str, center: tuple[float, float], radius: float, height: float,
                 albedo_rgb: tuple[float, float, float]) -> None:
        self.name = name
        self.c = np.array(center, dtype=np.float64)
        self.r, self.height = float(radius), float(height)
        self.albedo = np.array(albedo_rgb, dtype=np.float64)

    def bounds(self) -> NDArray:
        xy = self.c + self.r * np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]])
        return np.vstack([np.column_stack([xy, np.full(4, z)]) for z in (0.0, self.height)])

    def intersect(self, o: NDArray, d: NDArray) -> NDArray:
        return self.hit(o, d[:, 0], d[:, 1], d[:, 2])

    def hit(self, o: NDArray, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
        """Side (nearer root of the quadratic) and top cap; arrays of any shape."""
        f = dx.dtype.type
        ox, oy = f(o[0] - self.c[0]), f(o[1] - self.c[1])
        a = dx * dx + dy * dy
        b = dx * ox + dy * oy
        cc = f(ox * ox + oy * oy - self.r**2)
        disc = b * b - a * cc
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t_side = (-b - np.sqrt(np.maximum(disc, 0))) / a
            z = f(o[2]) + t_side * dz
            t_side = np.where((disc >= 0) & (z >= 0) & (z <= self.height) & (t_side > 0),
                              t_side, f(np.inf))
            t_cap = f(self.height - o[2]) / dz
            px, py = ox + t_cap * dx, oy + t_cap * dy
            t_cap = np.where((px * px + py * py <= f(self.r**2)) & (t_cap > 0), t_cap,
                             f(np.inf))
        return np.minimum(t_side, t_cap)

    def shade_soa(self, o: NDArray, d: tuple, t: NDArray, light: NDArray, cfg: RenderConfig
                  ) -> tuple[NDArray, NDArray]:
        """Ambient radiance (mean over RGB) and face (0 side, 1 cap) of hits."""
        f = t.dtype.type
        px, py = f(o[0] - self.c[0]) + t * d[0], f(o[1] - self.c[1]) + t * d[1]
        pz = f(o[2]) + t * d[2]
        rho = np.sqrt(px * px + py * py)
        cap = np.abs(pz - f(self.height)) < np.abs(rho - f(self.r))
        with np.errstate(invalid="ignore", divide="ignore"):
            cos_side = (px * f(light[0]) + py * f(light[1])) / rho
        cos_l = np.where(cap, f(light[2]), cos_side)
        a = f(self.albedo.mean())
        return a * (f(cfg.ambient) + f(cfg.light) * np.maximum(cos_l, 0)), cap.astype(np.int32)

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        rel = p[:, :2] - self.c
        rho = np.sqrt(_rowdot(rel, rel))
        cap = np.abs(p[:, 2] - self.height) < np.abs(rho - self.r)
        n = np.zeros_like(p)
        with np.errstate(invalid="ignore"):  # rows of rays that missed are NaN; masked later
            n[:, :2] = rel / np.maximum(rho, 1e-12)[:, None]
        n[cap] = (0.0, 0.0, 1.0)
        albedo = np.broadcast_to(self.albedo.astype(p.dtype), p.shape).copy()
        return n, albedo, cap.astype(np.int16)


class _Wall:
    """A vertical wall of zero thickness from ``start`` to ``end``, both sides visible."""

    def __init__(self, name: str, start: tuple[float, float], end: tuple[float, float],
                 height: float, albedo: float) -> None:
        self.name, self.albedo, self.height = name, float(albedo), float(height)
        self.a = np.array([start[0], start[1], 0.0])
        e = np.array([end[0] - start[0], end[1] - start[1], 0.0])
        self.length = float(np.linalg.norm(e))
        if self.length <= 0:
            raise ConfigError(f"{name}: start and end coincide")
        self.u = e / self.length
        self.n = np.array([-self.u[1], self.u[0], 0.0])

    def bounds(self) -> NDArray:
        b = self.a + self.length * self.u
        return np.array([self.a, b, self.a + [0, 0, self.height], b + [0, 0, self.height]])

    def intersect(self, o: NDArray, d: NDArray) -> NDArray:
        return self.hit(o, d[:, 0], d[:, 1], d[:, 2])

    def hit(self, o: NDArray, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
        """A vertical rectangle; arrays of any shape."""
        f = dx.dtype.type
        nx, ny, ux, uy = (f(v) for v in (self.n[0], self.n[1], self.u[0], self.u[1]))
        ox, oy = f(o[0] - self.a[0]), f(o[1] - self.a[1])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = -(ox * nx + oy * ny) / (dx * nx + dy * ny)
            s = (ox + t * dx) * ux + (oy + t * dy) * uy
            z = f(o[2]) + t * dz
            ok = (t > 0) & (s >= 0) & (s <= self.length) & (z >= 0) & (z <= self.height)
        return np.where(ok, t, f(np.inf))

    def shade_soa(self, o: NDArray, d: tuple, t: NDArray, light: NDArray, cfg: RenderConfig
                  ) -> tuple[NDArray, NDArray]:
        """Ambient radiance of hits: one value, the side facing the camera."""
        n = self.n if (o[:2] - self.a[:2]) @ self.n[:2] > 0 else -self.n
        val = self.albedo * (cfg.ambient + cfg.light * max(float(n @ light), 0.0))
        return np.full(t.shape, val, dtype=t.dtype), np.zeros(t.shape, np.int32)

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        n = _facing(np.broadcast_to(self.n, p.shape).astype(p.dtype), d)
        return n, _gray(self.albedo, len(p), p.dtype), np.zeros(len(p), np.int16)


def _rot_z(psi: float) -> NDArray[np.float64]:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _moved_world(world: World, psi: float, x0: float, y0: float) -> World:
    """The world in a frame turned by ``psi`` about z with its origin at ``(x0, y0)``."""
    c, s = np.cos(psi), np.sin(psi)

    def pt(q: tuple[float, ...]) -> tuple[float, float]:
        x, y = q[0] - x0, q[1] - y0
        return (float(c * x + s * y), float(-s * x + c * y))

    return replace(
        world,
        boxes=tuple(replace(b, center=pt(b.center), yaw=b.yaw - psi) for b in world.boxes),
        cylinders=tuple(replace(cy, center=pt(cy.center)) for cy in world.cylinders),
        walls=tuple(replace(w, start=pt(w.start), end=pt(w.end)) for w in world.walls),
        target=None if world.target is None else replace(world.target,
                                                          position=pt(world.target.position)))


def _world_prims(world: World) -> list[_Prim]:
    prims: list[_Prim] = [_Floor(world.floor_albedo)]
    for i, b in enumerate(world.boxes):
        prims.append(_Box(f"box{i}", b.center, b.size, b.yaw, b.albedo))
    for i, c in enumerate(world.cylinders):
        prims.append(_Cylinder(f"cylinder{i}", c.center, c.radius, c.height, (c.albedo,) * 3))
    for i, w in enumerate(world.walls):
        prims.append(_Wall(f"wall{i}", w.start, w.end, w.height, w.albedo))
    if world.target is not None:
        t = world.target
        prims.append(_Cylinder("target", t.position, t.radius, t.height, t.color))
    return prims


def cast_rays(world: World, origin: NDArray, dirs: NDArray) -> NDArray[np.float64]:
    """Distance along rays from one point to the first surface of a world (frame W).

    The same primitives the renderer draws (floor, boxes, cylinders, walls, the target post),
    without shading: the simulator's exact laser sensor and its line-of-sight tests use it.

    Parameters
    ----------
    world : World
    origin : (3,) float array, metres, frame W
    dirs : (N, 3) float array, frame W
        Directions; the result is in units of their length.

    Returns
    -------
    (N,) float array
        Ray parameter of the nearest hit; inf where the ray hits nothing.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    t, _ = _trace(_world_prims(world), o, d, lambda _i: None)
    return t.astype(np.float64)


# --------------------------------------------------------------------------------------------
# Sensor tilt: the distortion lasercal's camera model does not have


def sensor_tilt_homography(camera: Camera, tilt_deg: tuple[float, float]) -> NDArray[np.float64]:
    """Pixel homography of a tilted sensor, OpenCV's ``tauX, tauY`` (14-term model).

    The sensor is rotated by ``tauX`` about x and ``tauY`` about y; OpenCV's tilt matrix keeps the
    principal ray fixed. Applied after the lens distortion: ``uv_sensor = H(uv_model)`` with
    ``H = K T(tau) K^-1``.

    Parameters
    ----------
    camera : Camera
    tilt_deg : (2,) floats
        ``tauX, tauY``, degrees.

    Returns
    -------
    (3, 3) float array
    """
    tx, ty = np.deg2rad(tilt_deg[0]), np.deg2rad(tilt_deg[1])
    Rx = np.array([[1, 0, 0], [0, np.cos(tx), np.sin(tx)], [0, -np.sin(tx), np.cos(tx)]])
    Ry = np.array([[np.cos(ty), 0, -np.sin(ty)], [0, 1, 0], [np.sin(ty), 0, np.cos(ty)]])
    R = Ry @ Rx
    P = np.array([[R[2, 2], 0, -R[0, 2]], [0, R[2, 2], -R[1, 2]], [0, 0, 1]])
    return camera.K @ (P @ R) @ np.linalg.inv(camera.K)


def _ripple(camera: Camera, uv: NDArray, amplitude_px: float, period: float) -> NDArray:
    """Radial ripple about the principal point: ``a sin(2 pi rho / period)`` px outward.

    ``rho`` is the normalised radius ``|((u - cx) / fx, (v - cy) / fy)|``. A mid-spatial-
    frequency lens error (polishing ripple): no low-order polynomial absorbs it.
    """
    if amplitude_px == 0:
        return uv
    du, dv = uv[:, 0] - camera.cx, uv[:, 1] - camera.cy
    rho = np.hypot(du / camera.fx, dv / camera.fy)
    r_px = np.hypot(du, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(r_px > 1e-9, amplitude_px * np.sin(2 * np.pi * rho / period) / r_px, 0.0)
    return np.column_stack([uv[:, 0] + k * du, uv[:, 1] + k * dv])


def _apply_h(H: NDArray, uv: NDArray) -> NDArray:
    q = uv @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


# --------------------------------------------------------------------------------------------
# The renderer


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
    aabb: list  # per primitive (lo, hi) bounding box in S, or None (unbounded)


class Renderer:
    """Renders views of one camera; caches its rays (no global state).

    Parameters
    ----------
    camera : Camera
    config : RenderConfig

    Examples
    --------
    >>> from lasercal.sim.render.config import paper_laser
    >>> from lasercal.scene import Checkerboard
    >>> cam = Camera.ideal(64, 48, f=60.0)
    >>> T = np.eye(4); T[:3, 3] = (-0.1, -0.06, 0.5)
    >>> view = Renderer(cam).board_view(paper_laser(), Checkerboard(), T, rng=0)
    >>> view.image.shape, view.image.dtype.name
    ((48, 64, 3), 'uint8')
    """

    def __init__(self, camera: Camera, *, config: RenderConfig = DEFAULT_RENDER) -> None:
        self.camera, self.config = camera, config
        self._dtype = np.float32 if config.mode == "fast" else np.float64
        self._H = sensor_tilt_homography(camera, config.sensor_tilt_deg)
        self._H_inv = np.linalg.inv(self._H)
        W, H = camera.width, camera.height
        uu, vv = np.meshgrid(np.arange(-1.0, W + 1), np.arange(-1.0, H + 1))
        uv = np.column_stack([uu.ravel(), vv.ravel()])
        self._ray_grid = self._exact_rays(uv).reshape(H + 2, W + 2, 3)  # padded by one pixel
        self._rays = np.ascontiguousarray(self._ray_grid[1:-1, 1:-1].reshape(-1, 3),
                                          dtype=self._dtype)
        xy = self._ray_grid[..., :2]
        c = xy[1:-1, 1:-1]
        self._taylor = [a.reshape(-1, 2) for a in (  # ray xy and its derivatives at pixel centres
            c, (xy[1:-1, 2:] - xy[1:-1, :-2]) / 2, (xy[2:, 1:-1] - xy[:-2, 1:-1]) / 2,
            (xy[1:-1, 2:] - 2 * c + xy[1:-1, :-2]) / 2, (xy[2:, 1:-1] - 2 * c + xy[:-2, 1:-1]) / 2,
            (xy[2:, 2:] - xy[2:, :-2] - xy[:-2, 2:] + xy[:-2, :-2]) / 4)]
        self._fast_cache: dict = {}
        self._noise_bank: NDArray[np.float32] | None = None
        self._lut_f: NDArray[np.float32] | None = None
        self._dn_sigma: NDArray[np.float32] | None = None
        self._xy_lim = (xy[..., 0].min(), xy[..., 0].max(), xy[..., 1].min(), xy[..., 1].max())

    # ---- geometry helpers -------------------------------------------------------------------

    def _warp(self, uv_model: NDArray) -> NDArray:
        """Camera-model pixels to sensor pixels: radial ripple, then the sensor tilt."""
        return _apply_h(self._H, _ripple(self.camera, uv_model, self.config.ripple_px,
                                         self.config.ripple_period))

    def _unwarp(self, uv_sensor: NDArray) -> NDArray:
        """Sensor pixels to camera-model pixels (the ripple inverted by fixed-point steps)."""
        uv = _apply_h(self._H_inv, uv_sensor)
        a, period = self.config.ripple_px, self.config.ripple_period
        if a == 0:
            return uv
        x = uv.copy()
        for _ in range(8):  # contraction factor 2 pi a / (period f) ~ 0.005
            x = uv - (_ripple(self.camera, x, a, period) - x)
        return x

    def _exact_rays(self, uv_sensor: NDArray) -> NDArray:
        if len(uv_sensor) == 0:
            return np.zeros((0, 3))
        return self.camera.rays(self._unwarp(uv_sensor))

    def rays(self, uv: NDArray) -> NDArray[np.float64]:
        """True rays of sensor pixels: the inverse of :meth:`project` (ripple and tilt undone).

        ``Camera.rays`` of the same pixels differs by the unmodelled ripple (up to
        ``RenderConfig.ripple_px``): use this to back-project rendered truth exactly.

        Parameters
        ----------
        uv : (N, 2) float array, sensor pixels

        Returns
        -------
        (N, 3) float array, frame C, z = 1
        """
        return self._exact_rays(np.asarray(uv, dtype=np.float64).reshape(-1, 2))

    def project(self, p_cam: NDArray) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Sensor pixels of points in frame C (camera model, then ripple and sensor tilt).

        Parameters
        ----------
        p_cam : (N, 3) float array, metres, frame C

        Returns
        -------
        uv : (N, 2) float array, pixels (NaN where not projectable)
        in_image : (N,) bool
            In front of the camera, inside the image, and not folded back by the distortion
            polynomial beyond its valid range.
        """
        uv_m, valid = self.camera.project_masked(p_cam)
        uv = np.full_like(uv_m, np.nan)
        uv[valid] = self._warp(uv_m[valid])
        W, H = self.camera.width, self.camera.height
        with np.errstate(invalid="ignore"):
            inside = valid & (uv[:, 0] > -0.5) & (uv[:, 0] < W - 0.5) & (uv[:, 1] > -0.5) & (
                uv[:, 1] < H - 0.5)
        if np.any(inside):
            p = np.asarray(p_cam, dtype=np.float64)[inside]
            back = self._exact_rays(uv[inside])
            ok = np.max(np.abs(back[:, :2] - p[:, :2] / p[:, 2:3]), axis=1) < 1e-6
            inside[np.flatnonzero(inside)[~ok]] = False
        return uv, inside

    def _subpixel_rays(self, pix: NDArray, off: NDArray) -> NDArray:
        """Rays at ``pixel + offset`` (|offset| <= 0.5), second-order Taylor about the centre.

        The error is far below 1e-3 px even for k1 = -0.3.

        Parameters: ``pix`` (n,) flat pixel indices, ``off`` (n, m, 2) offsets; returns
        (n * m, 3) rays with z = 1.
        """
        c, du, dv, duu, dvv, duv = (a[pix][:, None, :] for a in self._taylor)
        a, b = off[..., :1], off[..., 1:]
        xy = c + du * a + dv * b + duu * a * a + dvv * b * b + duv * a * b
        return np.concatenate([xy, np.ones((*xy.shape[:2], 1))], axis=2).reshape(-1, 3)

    def _pixel_rects(self, prims: list[_Prim], fr: _Frame) -> list[tuple[int, ...] | None]:
        """Pixel rectangles ``(v0, v1, u0, u1)`` holding each primitive's image (None: all).

        The bounding box of the projected corners of a primitive's bounding box, in undistorted
        normalised coordinates, holds its image exactly (perspective keeps convex hulls); its
        outline is then distorted and tilted (one projection call for all primitives).
        """
        W, H = self.camera.width, self.camera.height
        x0, x1, y0, y1 = self._xy_lim
        rects: list[tuple[int, ...] | None] = []
        edges, owners = [], []
        s = np.linspace(0, 1, 17)
        for i, prim in enumerate(prims):
            b = prim.bounds()
            rects.append(None)
            if b is None:
                continue
            p = (b - fr.o) @ fr.R_S_cam
            if np.any(p[:, 2] <= 1e-3):
                continue
            xy = p[:, :2] / p[:, 2:3]
            lo = np.maximum(xy.min(axis=0), (x0, y0))
            hi = np.minimum(xy.max(axis=0), (x1, y1))
            if np.any(lo > hi):
                rects[i] = (0, 0, 0, 0)
                continue
            ex = lo[0] + s * (hi[0] - lo[0])
            ey = lo[1] + s * (hi[1] - lo[1])
            edges.append(np.concatenate([np.column_stack([ex, np.full(17, lo[1])]),
                                         np.column_stack([ex, np.full(17, hi[1])]),
                                         np.column_stack([np.full(17, lo[0]), ey]),
                                         np.column_stack([np.full(17, hi[0]), ey])]))
            owners.append(i)
        if not edges:
            return rects
        e = np.concatenate(edges)
        uv = self._warp(self.camera.project(np.column_stack([e, np.ones(len(e))])))
        uv = uv.reshape(len(owners), -1, 2)
        lo_uv = np.floor(uv.min(axis=1)).astype(int) - 3
        hi_uv = np.ceil(uv.max(axis=1)).astype(int) + 4
        for k, i in enumerate(owners):
            rects[i] = (max(lo_uv[k, 1], 0), min(hi_uv[k, 1], H), max(lo_uv[k, 0], 0),
                        min(hi_uv[k, 0], W))
        return rects

    # ---- frames ------------------------------------------------------------------------------

    def _frame(self, prims: list[_Prim], T_S_cam: NDArray, light_S: NDArray,
               laser: LaserSpec | None) -> _Frame:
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

    def board_view(self, laser: LaserSpec | None, board: Checkerboard, T_cam_board: NDArray, *,
                   rng: int | np.random.Generator | None = None) -> RenderedView:
        """Render a checkerboard at a pose; see :func:`render_board_view`."""
        T = _as_transform(T_cam_board, "T_cam_board")
        fr = self._frame([_Board(board, T)], np.eye(4), np.array(self.config.light_dir_cam),
                         laser)
        uv, inside = self.project(board.corners_board() @ T[:3, :3].T + T[:3, 3])
        return self._render(fr, np.random.default_rng(rng), corners=(uv, inside), T_cam_board=T)

    def world_view(self, laser: LaserSpec | None, world: World, T_world_cam: NDArray, *,
                   rng: int | np.random.Generator | None = None,
                   stripe_truth: bool = True) -> RenderedView:
        """Render a world from a camera pose; see :func:`render_world_view`.

        ``stripe_truth=False`` skips the true stripe centres (empty arrays), which cost a few
        milliseconds a frame, for a closed-loop simulation that does not need them.
        """
        T = _as_transform(T_world_cam, "T_world_cam")
        if self.config.mode == "fast" and abs(T[2, 2]) < 0.99:
            return self._world_view_fast(laser, world, T, np.random.default_rng(rng),
                                         stripe_truth)
        fr = self._frame(_world_prims(world), T, np.array(self.config.light_dir_world), laser)
        return self._render(fr, np.random.default_rng(rng), T_world_cam=T,
                            stripe_truth=stripe_truth)

    # ---- fast mode for worlds ----------------------------------------------------------------
    #
    # The scene is moved into a frame S' that turns with the camera's heading (z up, origin under
    # the camera), so the rays in S' stay the same while the robot drives: they are cached, as is
    # the floor. Only the obstacles' pixel rectangles are traced per frame.

    def _fast_rays(self, R_rest: NDArray, oz: float, floor_albedo: float, light_z: float
                   ) -> dict:
        key = (oz, floor_albedo, light_z)
        old = self._fast_cache
        if old.get("key") != key or not np.allclose(old["R"], R_rest, rtol=0, atol=1e-9):
            H, W = self.camera.height, self.camera.width
            d = _mul(self._rays, R_rest.T)
            dx, dy, dz = (np.ascontiguousarray(d[:, i].reshape(H, W)) for i in range(3))
            t = _Floor(floor_albedo).hit(np.array([0.0, 0.0, oz]), dx, dy, dz)
            pid = np.where(np.isfinite(t), 0, -1).astype(np.int16)
            cfg = self.config
            floor_val = floor_albedo * (cfg.ambient + cfg.light * max(light_z, 0.0))
            gray = np.where(pid == 0, floor_val, cfg.background).astype(np.float32)
            face = np.where(pid == 0, 0, -1).astype(np.int32)
            r = self._rays
            rnorm = np.sqrt(_rowdot(r, r)).reshape(H, W)
            self._fast_cache = {"key": key, "R": R_rest.copy(), "d": (dx, dy, dz), "t": t,
                                "pid": pid, "gray": gray, "face": face, "rnorm": rnorm}
        return self._fast_cache

    def _world_view_fast(self, laser: LaserSpec | None, world: World, T: NDArray,
                         rng: np.random.Generator, stripe_truth: bool) -> RenderedView:
        cfg, H, W = self.config, self.camera.height, self.camera.width
        R, o = T[:3, :3], T[:3, 3]
        psi = float(np.arctan2(R[1, 2], R[0, 2]))
        Rz = _rot_z(psi)
        T_S = np.eye(4)
        T_S[:3, :3] = Rz.T @ R
        T_S[2, 3] = o[2]
        light = np.array(cfg.light_dir_world, dtype=np.float64)
        light = Rz.T @ (light / np.linalg.norm(light))
        fr = self._frame(_world_prims(_moved_world(world, psi, o[0], o[1])), T_S, light, laser)
        c = self._fast_rays(T_S[:3, :3], float(o[2]), world.floor_albedo, float(light[2]))
        t, pid = c["t"].copy(), c["pid"].copy()
        rects = self._pixel_rects(fr.prims, fr)
        for i in range(1, len(fr.prims)):
            self._fast_trace_prim(fr, i, rects[i], c["d"], t, pid)
        gray, face = c["gray"].copy(), c["face"].copy()
        coloured = [self._fast_shade_prim(fr, i, rects[i], c["d"], t, pid, gray, face)
                    for i in range(1, len(fr.prims))]
        colour = [(f, rgb - gray.ravel()[f, None]) for f, rgb in
                  (item for item in coloured if item is not None)]
        rng_speckle, rng_noise = rng.spawn(2)
        lit = np.zeros(H * W, bool)
        shadow = np.zeros(H * W, bool)
        sdist = np.full(H * W, np.nan, dtype=np.float32)
        if fr.laser is not None:
            s_map, b_idx, las = self._fast_laser(fr, c, t, pid, shadow, stripe_truth)
            if s_map is not None:
                sdist = s_map
            lit[b_idx] = las[:, 0] >= cfg.lit_threshold
            if cfg.speckle_contrast > 0 and b_idx.size:
                vb, ub = np.divmod(b_idx, W)
                v0, u0 = vb.min(), ub.min()
                fac = _speckle_factor((vb.max() - v0 + 1, ub.max() - u0 + 1), cfg, rng_speckle)
                las = las * fac[vb - v0, ub - u0][:, None]
            keep = las[:, 0] > 0
            colour.append((b_idx[keep], las[keep].astype(np.float32)))
        sh = _Shading(None, None, sdist.ravel(), face.ravel(), None, lit, shadow)
        image = self._sensor_fast(gray, colour, rng_noise)
        if fr.laser is None or not stripe_truth:
            s_uv, s_p, orient = np.zeros((0, 2)), np.zeros((0, 3)), "horizontal"
        else:
            s_uv, s_p, orient = self._stripe_truth(fr, sh, pid)
        return RenderedView(
            image=image, depth_m=t, lit=lit.reshape(H, W),
            stripe_uv_true=s_uv, stripe_p_cam_true=s_p, stripe_orientation=orient,
            corners_uv_true=None, corners_in_image=None, shadow=shadow.reshape(H, W),
            surface_id=pid, surface_names=tuple(p.name for p in fr.prims), T_cam_board=None,
            T_world_cam=T, laser_on=fr.laser is not None)

    def _fast_trace_prim(self, fr: _Frame, i: int, rect: tuple | None, d: tuple,
                         t: NDArray, pid: NDArray) -> None:
        v0, v1, u0, u1 = rect or (0, t.shape[0], 0, t.shape[1])
        if v1 <= v0 or u1 <= u0:
            return
        sl = (slice(v0, v1), slice(u0, u1))
        ti = fr.prims[i].hit(fr.o, d[0][sl], d[1][sl], d[2][sl])
        better = ti < t[sl]
        t[sl][better] = ti[better]
        pid[sl][better] = i

    def _fast_shade_prim(self, fr: _Frame, i: int, rect: tuple | None, d: tuple, t: NDArray,
                         pid: NDArray, gray: NDArray, face: NDArray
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
        prim = fr.prims[i]
        t_sl = np.where(mine, t[sl], 0)
        val, fc = prim.shade_soa(fr.o, (d[0][sl], d[1][sl], d[2][sl]), t_sl, fr.light,
                                 self.config)
        gray[sl] = np.where(mine, val, gray[sl])
        face[sl] = np.where(mine, i * _MAX_FACES + fc, face[sl])
        if prim.name != "target":
            return None
        vv, uu = np.nonzero(mine)
        ratio = prim.albedo / prim.albedo.mean()
        return (vv + v0) * W + (uu + u0), (val[vv, uu][:, None] * ratio).astype(np.float32)

    def _fast_laser(self, fr: _Frame, c: dict, t: NDArray, pid: NDArray, shadow: NDArray,
                    want_sdist: bool) -> tuple[NDArray | None, NDArray, NDArray]:
        """Sheet distance of every pixel; laser radiance (before speckle) of the band pixels."""
        cfg, sp = self.config, fr.laser
        assert sp is not None
        key = (sp.plane.n.tobytes(), sp.plane.k, sp.thickness_m, sp.divergence_rad,
               cfg.band_sigmas)
        if c.get("laser_key") != key:
            nd = _mul(self._rays, sp.plane.n).reshape(t.shape)
            with np.errstate(divide="ignore", invalid="ignore"):
                t_sheet = np.where(nd * sp.plane.k > 0, sp.plane.k / nd, np.inf)
                w = sp.half_width(t_sheet * c["rnorm"] + np.linalg.norm(sp.origin_cam))
                tol = 1.05 * cfg.band_sigmas * w / np.abs(nd)  # |s| < band w <=> |t - t_s| < tol
            c.update(laser_key=key, nd=nd, t_sheet=t_sheet.astype(np.float32),
                     tol=np.where(np.isfinite(tol), tol, 0).astype(np.float32))
        with np.errstate(invalid="ignore"):
            band = np.abs(t - c["t_sheet"]) < c["tol"]
        s = None
        if want_sdist:
            with np.errstate(invalid="ignore", over="ignore"):
                s = t * c["nd"] - np.float32(sp.plane.k)
        b_idx = np.flatnonzero(band)
        pid_b = pid.ravel()[b_idx]
        d_b = np.column_stack([a.ravel()[b_idx] for a in c["d"]]).astype(np.float64)
        t_b = np.full(b_idx.size, np.inf)
        for i in np.unique(pid_b):
            m = pid_b == i
            t_b[m] = fr.prims[i].intersect(fr.o, d_b[m])
        pid_b = np.where(np.isfinite(t_b), pid_b, -1)  # a float32 hit at a silhouette's edge
        sh = _shade(fr, fr.o, d_b, t_b, pid_b, cfg)
        shadow[b_idx] = sh.shadow
        return s, b_idx, sh.laser

    def _sensor_fast(self, gray: NDArray[np.float32], colour: list, rng: np.random.Generator
                     ) -> NDArray[np.uint8]:
        """Blur, gamma and noise, mostly on the grey image: colour only where it is.

        ``colour`` lists ``(flat_index, rgb_minus_gray)`` pairs (laser light, the target). Blur
        is linear, so the grey image and the colour residual are blurred apart (the residual
        only over its bounding box). Sensor noise is added after gamma, in DN, drawn from a
        cached bank at a random offset, with the std the linear model gives at the frame's mean
        level: an approximation of the quality mode's per-pixel, level-dependent noise.
        Pixels clipped at full scale stay at 255.
        """
        cfg = self.config
        H, W = gray.shape
        if self._noise_bank is None:
            self._init_fast_sensor(H, W)
        sig = cfg.blur_sigma_px
        if sig > 0:
            gray = cv2.GaussianBlur(gray, (0, 0), sig, borderType=cv2.BORDER_REFLECT)
        np.minimum(gray, 1.0, out=gray)
        dn = np.take(self._lut_f, (gray * 65535.0).astype(np.uint16))
        img = cv2.merge([dn, dn, dn])
        flat = np.concatenate([c[0] for c in colour]) if colour else np.zeros(0, np.int64)
        if flat.size:
            self._add_colour(img, gray, flat, np.concatenate([c[1] for c in colour]), sig)
        dv, du = rng.integers(0, 32, size=2)
        sigma = float(self._dn_sigma[int(np.clip(dn.mean(), 0, 255))])
        # clipped at full scale (a stripe core): the signal is far beyond it, so noise cannot
        # pull it below, as in the quality mode; noise on the clipped value would read 250-254
        clipped = img > 254.5
        img = cv2.convertScaleAbs(cv2.scaleAdd(self._noise_bank[dv:dv + H, du:du + W], sigma, img))
        img[clipped] = 255
        return img

    def _init_fast_sensor(self, H: int, W: int) -> None:
        cfg = self.config
        bank_rng = np.random.default_rng(0x1A5E)
        self._noise_bank = bank_rng.standard_normal((H + 32, W + 32, 3), dtype=np.float32)
        lin = np.linspace(0, 1, 65536)
        self._lut_f = (255.0 * lin ** (1 / cfg.gamma)).astype(np.float32)
        dn = np.arange(256) + 0.5
        v = (dn / 255.0) ** cfg.gamma  # linear signal of each 8-bit level
        slope = 255.0 / cfg.gamma * np.maximum(v, 1e-6) ** (1 / cfg.gamma - 1)
        std = np.sqrt(v / cfg.full_well_e + cfg.read_noise**2)
        self._dn_sigma = np.minimum(slope * std, 255.0 * std ** (1 / cfg.gamma)).astype(np.float32)

    def _add_colour(self, img: NDArray, gray: NDArray, flat: NDArray, res: NDArray,
                    sig: float) -> None:
        """Add a sparse colour residual (linear) to the gamma-encoded image, blurred."""
        W = gray.shape[1]
        vv, uu = np.divmod(flat, W)
        m = int(np.ceil(3 * sig)) + 1
        v0, v1 = max(vv.min() - m, 0), min(vv.max() + m + 1, gray.shape[0])
        u0, u1 = max(uu.min() - m, 0), min(uu.max() + m + 1, W)
        box = np.zeros((v1 - v0, u1 - u0, 3), np.float32)
        np.add.at(box, (vv - v0, uu - u0), res.astype(np.float32))
        if sig > 0:
            box = cv2.GaussianBlur(box, (0, 0), sig, borderType=cv2.BORDER_REFLECT)
        lin = np.clip(gray[v0:v1, u0:u1, None] + box, 0.0, 1.0)
        img[v0:v1, u0:u1] = np.take(self._lut_f, (lin * 65535.0).astype(np.uint16))

    # ---- the pipeline ------------------------------------------------------------------------

    def _render(self, fr: _Frame, rng: np.random.Generator, *,
                corners: tuple[NDArray, NDArray] | None = None,
                T_cam_board: NDArray | None = None, T_world_cam: NDArray | None = None,
                stripe_truth: bool = True) -> RenderedView:
        cam, cfg = self.camera, self.config
        H, W = cam.height, cam.width
        rects = self._pixel_rects(fr.prims, fr)
        d = _mul(self._rays, fr.R_S_cam.T)
        o = fr.o.astype(self._dtype)
        t, pid = _trace(fr.prims, o, d, _grid_cull(rects, W, H))
        sh = _shade(fr, o, d, t, pid, cfg)
        amb, las = sh.ambient, sh.laser
        if cfg.mode == "quality" and cfg.supersample > 1:
            flag = _flag_pixels(sh, H, W)
            amb, las, mixed = self._supersample(fr, np.flatnonzero(flag), amb.copy(), las.copy(),
                                                rects, cfg.supersample)
            if cfg.edge_supersample > cfg.supersample and mixed.size:
                amb, las, _ = self._supersample(fr, mixed, amb, las, rects, cfg.edge_supersample)
        lit = (las[:, 0] >= cfg.lit_threshold).reshape(H, W)
        rng_speckle, rng_noise = rng.spawn(2)  # twins with one seed share their sensor noise
        image = _sensor(amb.reshape(H, W, 3), las.reshape(H, W, 3), cfg, rng_speckle, rng_noise)
        if fr.laser is None or not stripe_truth:
            s_uv, s_p, orient = np.zeros((0, 2)), np.zeros((0, 3)), "horizontal"
        else:
            s_uv, s_p, orient = self._stripe_truth(fr, sh, pid.reshape(H, W))
        return RenderedView(
            image=image,
            depth_m=t.reshape(H, W).astype(np.float32),
            lit=lit,
            stripe_uv_true=s_uv,
            stripe_p_cam_true=s_p,
            stripe_orientation=orient,
            corners_uv_true=None if corners is None else corners[0],
            corners_in_image=None if corners is None else corners[1],
            shadow=sh.shadow.reshape(H, W),
            surface_id=pid.reshape(H, W),
            surface_names=tuple(p.name for p in fr.prims),
            T_cam_board=T_cam_board,
            T_world_cam=T_world_cam,
            laser_on=fr.laser is not None,
        )

    def _supersample(self, fr: _Frame, idx: NDArray, amb: NDArray, las: NDArray,
                     rects: list, ss: int) -> tuple[NDArray, NDArray, NDArray]:
        """Replace pixels ``idx`` by the mean of ``ss``^2 sub-samples.

        Returns the new ambient and laser radiance and the pixels whose sub-samples saw more
        than one face or albedo (edge pixels, refined at a higher rate by the caller).
        """
        W = self.camera.width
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
            d = _mul(self._subpixel_rays(chunk, sub), fr.R_S_cam.T)
            parent = np.repeat(pix, ss * ss, axis=0)
            t, pid = _trace(fr.prims, fr.o, d, _parent_cull(rects, parent))
            sh = _shade(fr, fr.o, d, t, pid, self.config)
            amb[chunk] = sh.ambient.reshape(-1, ss * ss, 3).mean(axis=1)
            las[chunk] = sh.laser.reshape(-1, ss * ss, 3).mean(axis=1)
            face = sh.face_id.reshape(-1, ss * ss)
            alb = sh.albedo.reshape(-1, ss * ss)
            mixed.append(chunk[np.any(face != face[:, :1], axis=1)
                               | (np.ptp(alb, axis=1) > 1e-3)])
        return amb, las, np.concatenate(mixed) if mixed else np.zeros(0, np.int64)

    def _stripe_truth(self, fr: _Frame, sh: _Shading, pid: NDArray
                      ) -> tuple[NDArray, NDArray, str]:
        """True stripe centres: sign changes of the sheet distance along columns (or rows)."""
        H, W = self.camera.height, self.camera.width
        n_cam = fr.R_S_cam.T @ fr.n
        vertical = abs(n_cam[0]) > abs(n_cam[1])
        s = sh.sdist.reshape(H, W)
        face = sh.face_id.reshape(H, W)
        if vertical:
            s, face = s.T, face.T
        with np.errstate(invalid="ignore"):
            rows = np.flatnonzero(np.any(np.abs(s) < 0.05, axis=1))  # the sheet's neighbourhood
        r0, r1 = (rows[0], rows[-1] + 1) if rows.size else (0, 0)
        s_, face_ = s[r0:r1 + 1], face[r0:r1 + 1]
        same = (face_[:-1] >= 0) & (face_[:-1] == face_[1:])
        with np.errstate(invalid="ignore"):
            cross = same & ((s_[:-1] * s_[1:] < 0) | (s_[:-1] == 0))
        i_row, i_col = np.nonzero(cross)
        i_row = i_row + r0
        s_lo = s[i_row, i_col].astype(np.float64)
        s_hi = s[i_row + 1, i_col].astype(np.float64)
        pidT = pid.T if vertical else pid
        prim_of = pidT[i_row, i_col]
        uv_lo = np.column_stack([i_col, i_row]).astype(np.float64)
        if vertical:
            uv_lo = uv_lo[:, ::-1]
        step = np.array([1.0, 0.0]) if vertical else np.array([0.0, 1.0])
        uv, p_S, ok = self._refine_crossings(fr, uv_lo, step, prim_of, s_lo, s_hi)
        ok &= self._stripe_eligible(fr, p_S, prim_of)
        p_cam = _mul(p_S[ok] - fr.o, fr.R_S_cam)
        order = np.lexsort((uv[ok, 1], uv[ok, 0])) if not vertical else np.lexsort(
            (uv[ok, 0], uv[ok, 1]))
        return uv[ok][order], p_cam[order], "vertical" if vertical else "horizontal"

    def _rays_at(self, uv: NDArray) -> NDArray:
        """Rays at sub-pixel positions (Taylor expansion about the nearest pixel centre)."""
        W, H = self.camera.width, self.camera.height
        pix = np.clip(np.round(uv), 0, (W - 1, H - 1)).astype(np.int64)
        return self._subpixel_rays(pix[:, 1] * W + pix[:, 0], (uv - pix)[:, None, :])

    def _sdist_at(self, fr: _Frame, uv: NDArray, prim_of: NDArray) -> tuple[NDArray, NDArray]:
        d = _mul(self._rays_at(uv), fr.R_S_cam.T)
        t = np.full(len(uv), np.inf)
        for i in np.unique(prim_of):
            m = prim_of == i
            t[m] = fr.prims[i].intersect(fr.o, d[m])
        p = fr.o + np.where(np.isfinite(t), t, 0)[:, None] * d
        s = _mul(p - fr.e, fr.n)
        return np.where(np.isfinite(t), s, np.nan), p

    def _refine_crossings(self, fr: _Frame, uv_lo: NDArray, step: NDArray, prim_of: NDArray,
                          sa: NDArray, sb: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Regula falsi along the scan line, from the bracket ``sa``, ``sb`` at two centres."""
        a = np.zeros(len(uv_lo))
        b = np.ones(len(uv_lo))
        x, sx, p = a, sa, np.zeros((len(uv_lo), 3))
        for _ in range(8):
            with np.errstate(invalid="ignore", divide="ignore"):
                x = np.clip(a - sa * (b - a) / (sb - sa), 0.0, 1.0)
            # a bracket end where the ray missed the surface (NaN) or a flat bracket (0 / 0):
            # bisect instead; such a crossing ends with a NaN distance and is dropped below
            x = np.where(np.isfinite(x), x, 0.5 * (a + b))
            sx, p = self._sdist_at(fr, uv_lo + x[:, None] * step, prim_of)
            if not np.any(np.abs(np.nan_to_num(sx, nan=0.0)) > 1e-9):
                break
            left = np.sign(sx) == np.sign(sa)
            a, sa = np.where(left, x, a), np.where(left, sx, sa)
            b, sb = np.where(left, b, x), np.where(left, sb, sx)
        ok = np.isfinite(sx) & (np.abs(np.nan_to_num(sx, nan=1.0)) < 1e-7)
        return uv_lo + x[:, None] * step, p, ok

    def _stripe_eligible(self, fr: _Frame, p: NDArray, prim_of: NDArray) -> NDArray:
        """Inside the fan, facing the emitter, not in shadow."""
        if len(p) == 0:
            return np.zeros(0, bool)
        normal = np.zeros_like(p)
        d = p - fr.o
        for i in np.unique(prim_of):
            m = prim_of == i
            normal[m] = fr.prims[i].surface(p[m], d[m])[0]
        normal = _facing(normal, d)
        q = p - fr.e
        ok = _in_fan(fr, q) & (_rowdot(normal, -q) > 0)
        if self.config.shadows:
            ok &= ~_occluded(fr, q)
        return ok


# --------------------------------------------------------------------------------------------
# Tracing and shading (shared by the grid pass and the sub-sample pass)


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


def _grid_cull(rects: list, W: int, H: int):
    def cull(i: int) -> NDArray | None:
        r = rects[i]
        if r is None:
            return None
        v0, v1, u0, u1 = r
        if v1 <= v0 or u1 <= u0:
            return np.zeros(0, np.int64)
        if (v0, v1, u0, u1) == (0, H, 0, W):
            return None
        return (np.arange(v0, v1)[:, None] * W + np.arange(u0, u1)[None, :]).ravel()
    return cull


def _parent_cull(rects: list, parent: NDArray):
    def cull(i: int) -> NDArray | None:
        r = rects[i]
        if r is None:
            return None
        v0, v1, u0, u1 = r
        m = (parent[:, 1] >= v0) & (parent[:, 1] < v1) & (parent[:, 0] >= u0) & (
            parent[:, 0] < u1)
        return np.flatnonzero(m)
    return cull


def _trace(prims: list[_Prim], o: NDArray, d: NDArray, cull) -> tuple[NDArray, NDArray]:
    """Nearest hit of every ray: parameter ``t`` (inf: none) and primitive index (-1: none)."""
    t_best = np.full(len(d), np.inf, dtype=d.dtype)
    pid = np.full(len(d), -1, dtype=np.int16)
    for i, prim in enumerate(prims):
        idx = cull(i)
        if idx is None:
            t = prim.intersect(o, d)
            better = t < t_best
            t_best[better] = t[better]
            pid[better] = i
        elif idx.size:
            t = prim.intersect(o, d[idx])
            better = t < t_best[idx]
            sel = idx[better]
            t_best[sel] = t[better]
            pid[sel] = i
    return t_best, pid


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
        idx_b, p_b, n_b, a_b = (np.concatenate(x) for x in zip(*near, strict=True))
        e_las, shadow_b = _laser(fr, p_b, n_b, cfg)
        las[idx_b] = a_b * np.asarray(fr.laser.color_rgb) * e_las[:, None]
        shadow[idx_b] = shadow_b
    return _Shading(amb, las, sdist, face_id, albedo, band, shadow)


def _in_fan(fr: _Frame, q: NDArray) -> NDArray:
    ang = np.arctan2(_mul(q, fr.e2), _mul(q, fr.dirc))
    return np.abs(ang) <= np.deg2rad(fr.laser.fan_deg) / 2  # type: ignore[union-attr]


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


# --------------------------------------------------------------------------------------------
# Sensor


def _speckle_factor(shape: tuple[int, int], cfg: RenderConfig, rng: np.random.Generator
                    ) -> NDArray[np.float32]:
    """Multiplicative speckle of contrast ``speckle_contrast`` over a region of the image.

    A complex white Gaussian field low-passed by a Gaussian of ``speckle_grain_px`` gives fully
    developed speckle (exponential intensity of mean 1, contrast 1); ``1 + C (I - 1)`` has
    contrast C and stays positive for C <= 1.
    """
    m = int(np.ceil(3 * cfg.speckle_grain_px)) + 1
    field = rng.standard_normal((2, *shape), dtype=np.float32)
    sig = cfg.speckle_grain_px
    k = cv2.getGaussianKernel(2 * m + 1, sig).ravel()
    norm = 2.0 * float(np.sum(k**2)) ** 2
    re = cv2.GaussianBlur(field[0], (2 * m + 1, 2 * m + 1), sig, borderType=cv2.BORDER_REFLECT)
    im = cv2.GaussianBlur(field[1], (2 * m + 1, 2 * m + 1), sig, borderType=cv2.BORDER_REFLECT)
    return (1.0 + cfg.speckle_contrast * ((re * re + im * im) / norm - 1.0)).astype(np.float32)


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


def _as_transform(T: NDArray, name: str) -> NDArray[np.float64]:
    a = np.asarray(T, dtype=np.float64)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: expected a finite 4x4 transform, got shape {a.shape}")
    if not np.allclose(a[:3, :3] @ a[:3, :3].T, np.eye(3), atol=1e-6):
        raise ConfigError(f"{name}: the rotation part is not orthonormal")
    return a


# --------------------------------------------------------------------------------------------
# Functional API


def render_board_view(
    camera: Camera,
    laser_spec: LaserSpec | None,
    board: Checkerboard,
    T_cam_board: NDArray,
    *,
    config: RenderConfig = DEFAULT_RENDER,
    rng: int | np.random.Generator | None = None,
) -> RenderedView:
    """Render a checkerboard at a pose, laser on or off, with its truth.

    Builds a :class:`Renderer` (ray cache) for one call; reuse a ``Renderer`` for many views.

    Parameters
    ----------
    camera : Camera
    laser_spec : LaserSpec or None
        None (or ``on=False``) renders the laser-off image.
    board : Checkerboard
    T_cam_board : (4, 4) float array
        Board frame B to camera frame C.
    config : RenderConfig
    rng : int, Generator or None
        Seed of the speckle and the sensor noise.

    Returns
    -------
    RenderedView
        With ``corners_uv_true`` set.

    Raises
    ------
    ValueError
        If ``T_cam_board`` is not a rigid 4x4 transform.
    """
    return Renderer(camera, config=config).board_view(laser_spec, board, T_cam_board, rng=rng)


def render_world_view(
    camera: Camera,
    laser_spec: LaserSpec | None,
    world: World,
    T_world_cam: NDArray,
    *,
    config: RenderConfig = DEFAULT_RENDER,
    rng: int | np.random.Generator | None = None,
    stripe_truth: bool = True,
) -> RenderedView:
    """Render a world (floor, boxes, cylinders, walls, target) seen from a camera pose.

    For a robot at ``(x, y, theta)``: ``T_world_cam = T_world_robot(x, y, theta) @
    mount.T_robot_cam`` (``lasercal.frames``).

    Parameters
    ----------
    camera : Camera
    laser_spec : LaserSpec or None
    world : World
    T_world_cam : (4, 4) float array
        Camera frame C to world frame W.
    config : RenderConfig
    rng : int, Generator or None
    stripe_truth : bool
        False skips the true stripe centres (a few ms a frame in fast mode).

    Returns
    -------
    RenderedView

    Raises
    ------
    ValueError
        If ``T_world_cam`` is not a rigid 4x4 transform.
    """
    return Renderer(camera, config=config).world_view(laser_spec, world, T_world_cam, rng=rng,
                                                      stripe_truth=stripe_truth)
