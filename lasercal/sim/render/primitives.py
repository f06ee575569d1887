"""Scene primitives and the nearest-hit ray tracer, in a scene frame S.

S is frame C for board views and frame W (or frame W turned with the camera's heading, in fast
mode) for world views. Every primitive intersects rays (``intersect``: ray parameter of the
nearest hit, inf for none) and describes its surface at hit points (``surface``: normal, RGB
albedo and face). The obstacles of a world (boxes, cylinders, walls, the target post) also
intersect and shade rays given as separate x, y, z arrays of any shape (``hit``,
``shade_soa``), which the fast mode uses on image-shaped ray tables. The simulator's exact
laser sensor casts rays with the same arithmetic, broadcast over obstacles
(:mod:`lasercal.sim.render.raycast`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np
from numpy.typing import DTypeLike, NDArray

from lasercal.errors import ConfigError
from lasercal.frames import rotation_z
from lasercal.scene import Checkerboard, World
from lasercal.sim.render.config import RenderConfig

__all__: list[str] = []

_MAX_FACES = 8  # face ids: primitive index * _MAX_FACES + face

# Which rays to test against primitive i: None (all of them) or their indices.
_Cull = Callable[[int], NDArray[np.int64] | None]


class _Prim(Protocol):
    name: str

    def bounds(self) -> NDArray[np.float64] | None: ...

    def intersect(self, o: NDArray, d: NDArray) -> NDArray: ...

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]: ...


class _Obstacle(_Prim, Protocol):
    """A world's primitive other than the floor: also traced and shaded on ray tables."""

    def hit(self, o: NDArray, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray: ...

    def shade_soa(self, o: NDArray, d: tuple[NDArray, NDArray, NDArray], t: NDArray,
                  light: NDArray, cfg: RenderConfig) -> tuple[NDArray, NDArray]: ...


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


def _gray(a: float, n: int, dtype: DTypeLike) -> NDArray:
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
        self.R = rotation_z(yaw)  # local -> S

    def bounds(self) -> NDArray:
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        return (signs * self.h) @ self.R.T + self.c

    def intersect(self, o: NDArray, d: NDArray) -> NDArray:
        return self.hit(o, d[:, 0], d[:, 1], d[:, 2])

    def hit(self, o: NDArray, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
        """Slab method in the box's frame; arrays of any shape (structure of arrays)."""
        one = np.ones(1)
        return _box_hit(_box_params(o, self.c[None], self.h[None], self.R[0, 0] * one,
                                    self.R[1, 0] * one, dx.dtype), dx, dy, dz)

    def shade_soa(self, o: NDArray, d: tuple[NDArray, NDArray, NDArray], t: NDArray,
                  light: NDArray, cfg: RenderConfig) -> tuple[NDArray, NDArray]:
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
        return _cylinder_hit(_cylinder_params(o, self.c[None], np.array([self.r**2]),
                                              np.array([self.height]), dx.dtype), dx, dy, dz)

    def shade_soa(self, o: NDArray, d: tuple[NDArray, NDArray, NDArray], t: NDArray,
                  light: NDArray, cfg: RenderConfig) -> tuple[NDArray, NDArray]:
        """Ambient radiance (mean over RGB) and face (0 side, 1 cap) of hits."""
        p = _cylinder_shading(o, self.c[None], np.array([self.r]), np.array([self.height]),
                              np.array([self.albedo.mean()]), t.dtype)
        return _cylinder_shade(p, d, t, light, cfg)

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        return _cylinder_surface(p, self.c, self.r, self.height, self.albedo)


def _cylinder_surface(p: NDArray, c: NDArray, r: float | NDArray, height: float | NDArray,
                      albedo: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Normals, RGB albedos and faces (0 side, 1 cap) of points ``p`` (N, 3) on cylinders.

    The cylinders' centres ``c``, radii, heights and albedos: one cylinder's, or one per point
    ((N, 2), (N,), (N,), (N, 3)).
    """
    rel = p[:, :2] - c
    rho = np.sqrt(_rowdot(rel, rel))
    cap = np.abs(p[:, 2] - height) < np.abs(rho - r)
    n = np.zeros_like(p)
    with np.errstate(invalid="ignore"):  # rows of rays that missed are NaN; masked later
        n[:, :2] = rel / np.maximum(rho, 1e-12)[:, None]
    n[cap] = (0.0, 0.0, 1.0)
    albedo = np.broadcast_to(albedo.astype(p.dtype), p.shape).copy()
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
        return _wall_hit(_wall_params(o, self.a[None, :2], self.u[None, :2],
                                      np.array([self.length]), np.array([self.height]),
                                      dx.dtype), dx, dy, dz)

    def shade_soa(self, o: NDArray, d: tuple[NDArray, NDArray, NDArray], t: NDArray,
                  light: NDArray, cfg: RenderConfig) -> tuple[NDArray, NDArray]:
        """Ambient radiance of hits: one value, the side facing the camera."""
        n = self.n if (o[:2] - self.a[:2]) @ self.n[:2] > 0 else -self.n
        val = self.albedo * (cfg.ambient + cfg.light * max(float(n @ light), 0.0))
        return np.full(t.shape, val, dtype=t.dtype), np.zeros(t.shape, np.int32)

    def surface(self, p: NDArray, d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        n = _facing(np.broadcast_to(self.n, p.shape).astype(p.dtype), d)
        return n, _gray(self.albedo, len(p), p.dtype), np.zeros(len(p), np.int16)


# --------------------------------------------------------------------------------------------
# Hit kernels: many obstacles of a kind at once
#
# Each kind's parameters, one row per obstacle, are computed in float64 from the ray origin and
# cast to the rays' dtype once; the kernels then broadcast them against ray directions: (N, 1)
# columns against (M,) rows intersect N rays with M obstacles, equal-length arrays intersect
# each ray with its own obstacle. The primitives' ``hit`` call the same kernels with one row,
# so every way of tracing a ray does the same arithmetic.

_Params = tuple[NDArray, ...]


def _take(p: _Params, idx: NDArray) -> _Params:
    """The rows ``idx`` of a kind's parameters (one obstacle per ray)."""
    return tuple(a.take(idx) for a in p)  # np.take: faster than fancy indexing


def _box_params(o: NDArray, c: NDArray, h: NDArray, co: NDArray, si: NDArray,
                dtype: DTypeLike) -> _Params:
    """Boxes' slab bounds in their frames: centres ``c`` (M, 3), half sizes ``h``, yaw cos/sin."""
    v = o - c
    R = ((co, -si, 0.0), (si, co, 0.0), (0.0, 0.0, 1.0))  # rotation_z: local -> S
    o_l = [v[:, 0] * R[0][j] + v[:, 1] * R[1][j] + v[:, 2] * R[2][j] for j in range(3)]
    f = np.dtype(dtype).type
    return tuple(np.asarray(a).astype(f) for a in (
        co, si, *(-h[:, j] - o_l[j] for j in range(3)), *(h[:, j] - o_l[j] for j in range(3))))


def _box_hit(p: _Params, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
    """Slab method (nearest entry, inf: none)."""
    co, si, lo0, lo1, lo2, hi0, hi1, hi2 = p
    f = dx.dtype.type
    near, far = [], []
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for d_l, lo, hi in ((dx * co + dy * si, lo0, hi0), (dy * co - dx * si, lo1, hi1),
                            (dz, lo2, hi2)):
            inv = 1 / d_l
            t1 = lo * inv
            t2 = hi * inv
            near.append(np.minimum(t1, t2))
            far.append(np.maximum(t1, t2))
        t_near = np.maximum(np.maximum(near[0], near[1]), near[2])
        t_far = np.minimum(np.minimum(far[0], far[1]), far[2])
        return np.where((t_far >= t_near) & (t_near > 0), t_near, f(np.inf))


def _cylinder_params(o: NDArray, c: NDArray, r2: NDArray, height: NDArray,
                     dtype: DTypeLike) -> _Params:
    """Vertical cylinders: centres ``c`` (M, 2), squared radii, heights."""
    f = np.dtype(dtype).type
    ox, oy = (o[0] - c[:, 0]).astype(f), (o[1] - c[:, 1]).astype(f)
    cc = ox * ox + oy * oy - r2.astype(f)
    oz = np.full(len(c), o[2], dtype=f)
    return ox, oy, oz, cc, height.astype(f), (height - o[2]).astype(f), r2.astype(f)


def _cylinder_hit(p: _Params, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
    """Side (nearer root of the quadratic) and top cap (inf: none)."""
    ox, oy, oz, cc, h, hz, r2 = p
    f = dx.dtype.type
    a = dx * dx + dy * dy
    b = dx * ox + dy * oy
    # in place where the arrays have their final shape: the same operations, fewer arrays
    disc = b * b
    disc -= a * cc
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_side = np.negative(b)
        t_side -= np.sqrt(np.maximum(disc, 0))
        t_side /= a
        z = t_side * dz
        z += oz
        ok = disc >= 0
        ok &= z >= 0
        ok &= z <= h
        ok &= t_side > 0
        np.copyto(t_side, f(np.inf), where=~ok)
        t_cap = hz / dz
        px = t_cap * dx
        px += ox
        py = t_cap * dy
        py += oy
        px *= px
        py *= py
        px += py
        cap = px <= r2
        cap &= t_cap > 0
        np.copyto(t_cap, f(np.inf), where=~cap)
    return np.minimum(t_side, t_cap, out=t_side)


def _cylinder_shading(o: NDArray, c: NDArray, r: NDArray, height: NDArray, albedo: NDArray,
                      dtype: DTypeLike) -> _Params:
    """Cylinders' shading parameters: centres (M, 2), radii, heights, mean albedos."""
    f = np.dtype(dtype).type
    return ((o[0] - c[:, 0]).astype(f), (o[1] - c[:, 1]).astype(f),
            np.full(len(c), o[2], dtype=f), height.astype(f), r.astype(f), albedo.astype(f))


def _cylinder_shade(p: _Params, d: tuple[NDArray, NDArray, NDArray], t: NDArray,
                    light: NDArray, cfg: RenderConfig) -> tuple[NDArray, NDArray]:
    """Ambient radiance and face (0 side, 1 cap) of hits at ray parameter ``t``."""
    ox, oy, oz, h, r, a = p
    f = t.dtype.type
    px, py = ox + t * d[0], oy + t * d[1]
    pz = oz + t * d[2]
    rho = np.sqrt(px * px + py * py)
    cap = np.abs(pz - h) < np.abs(rho - r)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_side = (px * f(light[0]) + py * f(light[1])) / rho
    cos_l = np.where(cap, f(light[2]), cos_side)
    return a * (f(cfg.ambient) + f(cfg.light) * np.maximum(cos_l, 0)), cap.astype(np.int32)


def _wall_params(o: NDArray, a: NDArray, u: NDArray, length: NDArray, height: NDArray,
                 dtype: DTypeLike) -> _Params:
    """Walls: starts ``a`` (M, 2), unit directions ``u`` (M, 2), lengths, heights."""
    f = np.dtype(dtype).type
    oz = np.full(len(a), o[2], dtype=f)
    return ((-u[:, 1]).astype(f), u[:, 0].astype(f), u[:, 0].astype(f), u[:, 1].astype(f),
            (o[0] - a[:, 0]).astype(f), (o[1] - a[:, 1]).astype(f), oz, length.astype(f),
            height.astype(f))


def _wall_hit(p: _Params, dx: NDArray, dy: NDArray, dz: NDArray) -> NDArray:
    """Vertical rectangles (inf: none)."""
    nx, ny, ux, uy, ox, oy, oz, length, height = p
    f = dx.dtype.type
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = -(ox * nx + oy * ny) / (dx * nx + dy * ny)
        s = (ox + t * dx) * ux + (oy + t * dy) * uy
        z = oz + t * dz
        ok = (t > 0) & (s >= 0) & (s <= length) & (z >= 0) & (z <= height)
    return np.where(ok, t, f(np.inf))


# --------------------------------------------------------------------------------------------
# Worlds


def _world_obstacles(world: World) -> list[_Obstacle]:
    """A world's boxes, cylinders, walls and target post, in the order of their surface ids."""
    obstacles: list[_Obstacle] = []
    for i, b in enumerate(world.boxes):
        obstacles.append(_Box(f"box{i}", b.center, b.size, b.yaw, b.albedo))
    for i, c in enumerate(world.cylinders):
        obstacles.append(_Cylinder(f"cylinder{i}", c.center, c.radius, c.height, (c.albedo,) * 3))
    for i, w in enumerate(world.walls):
        obstacles.append(_Wall(f"wall{i}", w.start, w.end, w.height, w.albedo))
    if world.target is not None:
        t = world.target
        obstacles.append(_Cylinder("target", t.position, t.radius, t.height, t.color))
    return obstacles


def _world_prims(world: World) -> list[_Prim]:
    """The floor (surface id 0), then the obstacles."""
    return [_Floor(world.floor_albedo), *_world_obstacles(world)]


# --------------------------------------------------------------------------------------------
# Tracing


def _no_cull(i: int) -> None:
    """Every ray against every primitive."""
    return None


def _grid_cull(rects: list[tuple[int, int, int, int] | None], W: int, H: int) -> _Cull:
    """Pixel-centre rays (H x W, row-major) inside each primitive's pixel rectangle."""
    def cull(i: int) -> NDArray[np.int64] | None:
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


def _parent_cull(rects: list[tuple[int, int, int, int] | None], parent: NDArray) -> _Cull:
    """Sub-sample rays whose pixel ``parent`` (N, 2), ``(u, v)``, is in the rectangle."""
    def cull(i: int) -> NDArray[np.int64] | None:
        r = rects[i]
        if r is None:
            return None
        v0, v1, u0, u1 = r
        m = (parent[:, 1] >= v0) & (parent[:, 1] < v1) & (parent[:, 0] >= u0) & (
            parent[:, 0] < u1)
        return np.flatnonzero(m)
    return cull


def _trace(prims: Sequence[_Prim], o: NDArray, d: NDArray, cull: _Cull
           ) -> tuple[NDArray, NDArray]:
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
