"""Fast mode's obstacles all at once: a world's obstacles as arrays, their trace and shading.

:class:`_Obstacles` holds a world's obstacles in the order of their surface ids, built once per
world; each view moves their anchor points, bounding spheres (the first cull,
:meth:`_RayField.sees`) and bounding-box corners (the pixel rectangles,
:meth:`_RayField.hull_rects`; a cylinder's is the prism on an octagon about it) into the
camera's turned frame S' in a few array operations.
:func:`_trace_obstacles` intersects the pixels of every obstacle's pixel rectangle with it in
one gathered call per kind of obstacle and pass (the hit kernels of
:mod:`lasercal.sim.render.primitives`, so each pixel's ray parameter is the one the obstacle's
own ``hit`` gives) and keeps each pixel's nearest hit, a tie going to the lower surface id,
as tracing the obstacles one by one in surface-id order does. Obstacles are taken nearest
first, and a pixel whose hit so far is nearer than an obstacle can be is not intersected with
it.
:func:`_shade_obstacles` shades the cylinders' pixels at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import overload

import numpy as np
from numpy.typing import NDArray

from lasercal.frames import rotation_z, world_to_robot_xy
from lasercal.scene import World
from lasercal.sim.render.config import RenderConfig
from lasercal.sim.render.primitives import (
    _MAX_FACES,
    _box_hit,
    _box_params,
    _Box,
    _Cylinder,
    _cylinder_hit,
    _cylinder_params,
    _cylinder_shade,
    _cylinder_shading,
    _Floor,
    _Obstacle,
    _Params,
    _Prim,
    _take,
    _Wall,
    _wall_hit,
    _wall_params,
)
from lasercal.sim.render.shading import _Frame

__all__: list[str] = []

_BOX, _CYLINDER, _WALL, _TARGET = 0, 1, 2, 3
_ID_BITS = 21  # surface ids in the low bits of a pixel's (ray parameter, id) key
_PASSES = (8, 24)  # gathered obstacles in the first passes, nearest first; the rest in the last
_BIG_RECT_PX = 8000  # a rectangle this large is shaded as a slice (gathering costs more)
_OCCLUSION_MARGIN = 0.99  # float32 hits err by far less than 1 %
# a bounding box's eight corners: signs of the half sizes (x, y, z); bottom, then top
_SX, _SY, _SZ = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1) * 1.0
_STEP_Z = np.repeat([0.0, 1.0], 4)
# an octagon about the unit circle (its inner radius grown by 1e-9), bottom then top
_OCT_ANGLES = np.pi / 8 + np.arange(8) * np.pi / 4
_OCT_X = np.tile(np.cos(_OCT_ANGLES), 2) * (1 + 1e-9) / np.cos(np.pi / 8)
_OCT_Y = np.tile(np.sin(_OCT_ANGLES), 2) * (1 + 1e-9) / np.cos(np.pi / 8)
_OCT_Z = np.repeat([0.0, 1.0], 8)


class _Obstacles:
    """A world's obstacles in the order of their surface ids, as arrays (built once per world).

    Anchors are the points that move with the camera: box and cylinder centres, wall starts
    and ends, the target's foot. ``kind`` and ``row`` give each obstacle's kind and its row in
    that kind's arrays (the target is the cylinders' last row).
    """

    def __init__(self, world: World) -> None:
        self.world = world
        nb, nc, nw = len(world.boxes), len(world.cylinders), len(world.walls)
        self.counts = (nb, nc, nw)
        self.n = nb + nc + nw + (world.target is not None)
        self.names = ("floor", *(f"box{i}" for i in range(nb)),
                      *(f"cylinder{i}" for i in range(nc)), *(f"wall{i}" for i in range(nw)),
                      *(("target",) if world.target is not None else ()))
        self.kind = np.array([_BOX] * nb + [_CYLINDER] * nc + [_WALL] * nw
                             + [_TARGET] * (self.n - nb - nc - nw), dtype=np.int8)
        self.row = np.concatenate([np.arange(nb), np.arange(nc), np.arange(nw),
                                   np.full(self.n - nb - nc - nw, nc)]).astype(np.int64)
        cyl = [(c.center, float(c.radius), float(c.height), (c.albedo,) * 3)
               for c in world.cylinders]
        if world.target is not None:
            t = world.target
            cyl.append((t.position, float(t.radius), float(t.height), t.color))
        anchors = [b.center for b in world.boxes] + [c[0] for c in cyl[:nc]] + [
            w.start for w in world.walls] + [w.end for w in world.walls] + [c[0] for c in cyl[nc:]]
        self.anchors = np.array(anchors, dtype=np.float64).reshape(-1, 2)
        self.cyl_anchor = np.r_[nb:nb + nc, nb + nc + 2 * nw:len(self.anchors)]
        self._i_cyl = np.r_[nb:nb + nc, nb + nc + nw:self.n]
        self.box_h = np.array([b.size for b in world.boxes], dtype=np.float64).reshape(nb, 3) / 2
        self.box_yaw = np.array([b.yaw for b in world.boxes], dtype=np.float64)
        self.cyl_r = np.array([c[1] for c in cyl], dtype=np.float64)
        self.cyl_r2 = np.array([c[1]**2 for c in cyl], dtype=np.float64)  # as _Cylinder does
        self.cyl_h = np.array([c[2] for c in cyl], dtype=np.float64)
        self.cyl_albedo = np.array([np.array(c[3], dtype=np.float64).mean() for c in cyl])
        self.wall_h = np.array([w.height for w in world.walls], dtype=np.float64)
        half_len = np.array([np.hypot(w.end[0] - w.start[0], w.end[1] - w.start[1]) / 2
                             for w in world.walls]).reshape(nw)
        # bounding spheres' radii, grown by a millimetre over any rounding of their centres
        self._radius = np.concatenate([
            np.linalg.norm(self.box_h, axis=1),
            np.hypot(self.cyl_r[:nc], self.cyl_h[:nc] / 2), np.hypot(half_len, self.wall_h / 2),
            np.hypot(self.cyl_r[nc:], self.cyl_h[nc:] / 2)]) + 1e-3

    def turned(self, psi: float, x0: float, y0: float) -> NDArray:
        """The anchors (m, 2) in the frame turned by ``psi`` about z, origin at ``(x0, y0)``."""
        return world_to_robot_xy((x0, y0, psi), self.anchors)  # elementwise: point by point

    def spheres(self, xy: NDArray) -> tuple[NDArray, NDArray]:
        """Bounding spheres of the obstacles: centres (n, 3) and radii (n,), turned ``xy``."""
        nb, nc, nw = self.counts
        c = np.empty((self.n, 3))
        c[:nb, :2], c[:nb, 2] = xy[:nb], self.box_h[:, 2]
        i_c = self._cylinders()
        c[i_c, :2], c[i_c, 2] = xy[self.cyl_anchor], self.cyl_h / 2
        ends = xy[nb + nc:nb + nc + nw], xy[nb + nc + nw:nb + nc + 2 * nw]
        c[nb + nc:nb + nc + nw, :2] = (ends[0] + ends[1]) / 2
        c[nb + nc:nb + nc + nw, 2] = self.wall_h / 2
        return c, self._radius

    def corners(self, xy: NDArray, psi: float, idx: NDArray) -> NDArray:
        """Corners (len(idx), 16, 3) of convex hulls of obstacles ``idx`` (0-based), turned ``xy``.

        Boxes and walls: their bounding box's eight corners, twice. Cylinders: the prism on the
        octagon drawn about their circle, whose image is barely wider than theirs.
        """
        nb, nc, nw = self.counts
        out = np.empty((len(idx), 16, 3))
        sx, sy, sz = _SX, _SY, _SZ
        kind, row = self.kind[idx], self.row[idx]
        m = kind == _BOX
        b = row[m]
        co, si = np.cos(self.box_yaw[b] - psi)[:, None], np.sin(self.box_yaw[b] - psi)[:, None]
        hx, hy, hz = (self.box_h[b, k:k + 1] for k in range(3))
        out[m, :8, 0] = sx * hx * co - sy * hy * si + xy[b, :1]
        out[m, :8, 1] = sx * hx * si + sy * hy * co + xy[b, 1:]
        out[m, :8, 2] = sz * hz + hz
        m = (kind == _CYLINDER) | (kind == _TARGET)
        cxy, r = xy[self.cyl_anchor[row[m]]], self.cyl_r[row[m], None]
        out[m, :, 0] = cxy[:, :1] + r * _OCT_X
        out[m, :, 1] = cxy[:, 1:] + r * _OCT_Y
        out[m, :, 2] = _OCT_Z * self.cyl_h[row[m], None]
        m = kind == _WALL
        w = row[m]
        ends = np.stack([xy[nb + nc + w], xy[nb + nc + nw + w]] * 2, axis=1)
        out[m, :4, :2], out[m, 4:8, :2] = ends, ends
        out[m, :8, 2] = _STEP_Z * self.wall_h[w, None]
        m = kind != _CYLINDER
        m &= kind != _TARGET
        out[m, 8:] = out[m, :8]
        return out

    def boxes(self, xy: NDArray, psi: float) -> tuple[NDArray, NDArray]:
        """Axis-aligned bounding boxes ``lo, hi`` (n, 3) of the obstacles, turned ``xy``."""
        nb, nc, nw = self.counts
        lo, hi = np.empty((self.n, 3)), np.empty((self.n, 3))
        co, si = np.abs(np.cos(self.box_yaw - psi)), np.abs(np.sin(self.box_yaw - psi))
        hx, hy, hz = self.box_h.T
        ext = np.column_stack([co * hx + si * hy, si * hx + co * hy, hz])
        centre = np.column_stack([xy[:nb], hz])
        lo[:nb], hi[:nb] = centre - ext, centre + ext
        i_c = self._cylinders()
        cxy, r = xy[self.cyl_anchor], self.cyl_r[:, None]
        lo[i_c, :2], hi[i_c, :2] = cxy - r, cxy + r
        lo[i_c, 2], hi[i_c, 2] = 0.0, self.cyl_h
        a, b = xy[nb + nc:nb + nc + nw], xy[nb + nc + nw:nb + nc + 2 * nw]
        walls = slice(nb + nc, nb + nc + nw)
        lo[walls, :2], hi[walls, :2] = np.minimum(a, b), np.maximum(a, b)
        lo[walls, 2], hi[walls, 2] = 0.0, self.wall_h
        return lo, hi

    def _cylinders(self) -> NDArray:
        """Obstacle indices (0-based) of the cylinders' rows: the cylinders, then the target."""
        return self._i_cyl


class _TurnedPrims(Sequence[_Prim]):
    """The floor and a world's obstacles in S', each built when first asked for.

    The same primitives, with the same arguments, as ``_world_obstacles`` of the world moved
    into S' (every anchor turned by ``psi`` about the camera's foot): a view builds only the
    obstacles it shades or that may shadow the sheet.
    """

    def __init__(self, obs: _Obstacles, xy: NDArray, psi: float) -> None:
        self.obs, self.xy, self.psi = obs, xy, psi
        self._built: dict[int, _Prim] = {0: _Floor(obs.world.floor_albedo)}

    def __len__(self) -> int:
        return 1 + self.obs.n

    @overload
    def __getitem__(self, i: int) -> _Prim: ...
    @overload
    def __getitem__(self, i: slice) -> Sequence[_Prim]: ...
    def __getitem__(self, i: int | slice) -> _Prim | Sequence[_Prim]:
        if isinstance(i, slice):
            return [self[k] for k in range(len(self))[i]]
        i = i + len(self) if i < 0 else i
        if not 0 <= i < len(self):
            raise IndexError(i)
        if i not in self._built:
            self._built[i] = self._build(i - 1)
        return self._built[i]

    def _build(self, j: int) -> _Obstacle:
        w, xy = self.obs.world, self.xy

        def pt(k: int) -> tuple[float, float]:
            return (float(xy[k, 0]), float(xy[k, 1]))

        nb, nc, nw = self.obs.counts
        if j < nb:
            b = w.boxes[j]
            return _Box(f"box{j}", pt(j), b.size, b.yaw - self.psi, b.albedo)
        if j < nb + nc:
            c = w.cylinders[j - nb]
            return _Cylinder(f"cylinder{j - nb}", pt(j), c.radius, c.height, (c.albedo,) * 3)
        if j < nb + nc + nw:
            wl = w.walls[j - nb - nc]
            return _Wall(f"wall{j - nb - nc}", pt(j), pt(j + nw), wl.height, wl.albedo)
        assert w.target is not None  # the last obstacle, when there is one
        t = w.target
        return _Cylinder("target", pt(j + nw), t.radius, t.height, t.color)


def _hit_params(prims: _TurnedPrims, o: NDArray, ids: NDArray
                ) -> dict[int, tuple[NDArray, _Params]]:
    """Per kind of obstacle among surface ids ``ids``: those ids and their kernel parameters.

    From the same numbers the primitives are built with (:class:`_TurnedPrims`).
    """
    obs, xy = prims.obs, prims.xy
    kind = obs.kind[ids - 1]
    out: dict[int, tuple[NDArray, _Params]] = {}
    cyl = ids[(kind == _CYLINDER) | (kind == _TARGET)]
    if cyl.size:
        rows = obs.row[cyl - 1]
        out[_CYLINDER] = (cyl, _cylinder_params(o, xy[obs.cyl_anchor[rows]], obs.cyl_r2[rows],
                                                obs.cyl_h[rows], np.float32))
    box = ids[kind == _BOX]
    if box.size:
        rows = obs.row[box - 1]
        R = np.array([rotation_z(obs.box_yaw[k] - prims.psi) for k in rows.tolist()])
        c = np.column_stack([xy[rows], obs.box_h[rows, 2]])
        out[_BOX] = (box, _box_params(o, c, obs.box_h[rows], R[:, 0, 0], R[:, 1, 0],
                                      np.float32))
    wall = ids[kind == _WALL]
    if wall.size:
        nw = obs.counts[2]
        a = xy[wall - 1]
        e = [np.array([q[0] - p[0], q[1] - p[1], 0.0]) for p, q in zip(a, xy[wall - 1 + nw],
                                                                         strict=True)]
        length = np.array([float(np.linalg.norm(v)) for v in e])  # as _Wall takes them
        u = np.array([v[:2] / n for v, n in zip(e, length, strict=True)])
        out[_WALL] = (wall, _wall_params(o, a, u, length, obs.wall_h[obs.row[wall - 1]],
                                         np.float32))
    return out


def _exact_hits(prims: _TurnedPrims, fr: _Frame, pid: NDArray, d: NDArray) -> NDArray:
    """Float64 ray parameters of rays ``d`` (N, 3) on the primitives ``pid`` (N,) they hit.

    The cylinders' rays at once (gathered float64 kernel parameters), each other primitive's
    by its own ``intersect``: the same numbers either way.
    """
    t = np.full(len(d), np.inf)
    obs = prims.obs
    is_cyl = np.zeros(len(pid), bool)
    hit = pid >= 1
    kind = obs.kind[pid[hit] - 1]
    is_cyl[hit] = (kind == _CYLINDER) | (kind == _TARGET)
    if np.any(is_cyl):  # every cylinder's parameters (a few hundred), then each ray's row
        p = _cylinder_params(fr.o, prims.xy[obs.cyl_anchor], obs.cyl_r2, obs.cyl_h, np.float64)
        m = np.flatnonzero(is_cyl)
        t[m] = _cylinder_hit(_take(p, obs.row[pid[m] - 1]), d[m, 0], d[m, 1], d[m, 2])
    for i in np.unique(pid[~is_cyl]).tolist():
        m = np.flatnonzero(pid == i)
        t[m] = fr.prims[i].intersect(fr.o, d[m])
    return t


_KERNELS = {_BOX: _box_hit, _CYLINDER: _cylinder_hit, _WALL: _wall_hit}


def _pixels(rects: NDArray, W: int) -> tuple[NDArray, NDArray]:
    """Flat indices of the pixels of rectangles ``(v0, v1, u0, u1)`` (m, 4); their areas (m,).

    Rectangle by rectangle, row by row: each rectangle's row is a run of consecutive flat
    indices.
    """
    h = rects[:, 1] - rects[:, 0]
    w = rects[:, 3] - rects[:, 2]
    rect_of_row = np.repeat(np.arange(len(rects)), h)
    v = rects[rect_of_row, 0] + np.arange(len(rect_of_row)) - np.repeat(np.cumsum(h) - h, h)
    run = w[rect_of_row]
    start = v * W + rects[rect_of_row, 2]
    flat = np.arange(int(run.sum())) + np.repeat(start - (np.cumsum(run) - run), run)
    return flat, h * w


def _keys(t: NDArray, ids: NDArray) -> NDArray:
    """Keys ordering hits by ray parameter (float32, >= 0), then by surface id (-1: none)."""
    return (t.view(np.int32).astype(np.int64) << _ID_BITS) | (ids.astype(np.int64) + 1)


def _trace_obstacles(prims: _TurnedPrims, o: NDArray, ids: NDArray, rects: NDArray,
                     z_near: NDArray, d: tuple[NDArray, NDArray, NDArray], t: NDArray,
                     pid: NDArray, key: NDArray | None = None) -> None:
    """Nearer hits of obstacles ``ids`` (surface ids) within their pixel rectangles, in place.

    ``o`` is the camera centre in S', ``d`` the pixel rays (H, W) x 3; ``rects`` (m, 4) and
    ``z_near`` (m,), the least depth of each obstacle, follow ``ids``. The obstacles' pixels
    are gathered (:func:`_trace_gathered`), nearest first, so that the near ones hide the far
    ones. ``key``: :func:`_keys` of ``t`` and ``pid`` when known (a cached floor's).
    """
    order = np.argsort(z_near, kind="stable")
    key = _keys(t.ravel(), pid.ravel()) if key is None else key.copy()
    _trace_gathered(prims, o, ids[order], rects[order], z_near[order], d, t, pid, key)


def _trace_gathered(prims: _TurnedPrims, o: NDArray, ids: NDArray, rects: NDArray,
                    z_near: NDArray, d: tuple[NDArray, NDArray, NDArray], t: NDArray,
                    pid: NDArray, key: NDArray) -> None:
    """:func:`_trace_obstacles` of obstacles ``ids`` (nearest first) with their pixels gathered.

    In a few passes, each one gathered call of a kind's hit kernel; a pixel whose hit so far
    is nearer than an obstacle's ``z_near`` by the margin is not intersected with it. Each
    pixel keeps the least (ray parameter, surface id) key; ``key`` holds those of ``t`` and
    ``pid`` (flat; updated in place).
    """
    W = t.shape[1]
    params = _hit_params(prims, o, ids)
    slot = np.zeros(int(ids.max()) + 1, np.int64)
    for kind_ids, _ in params.values():
        slot[kind_ids] = np.arange(len(kind_ids))
    row_of = slot[ids]  # each obstacle's row in its kind's parameters
    kind_of = prims.obs.kind[ids - 1]
    kind_of = np.where(kind_of == _TARGET, _CYLINDER, kind_of)
    id_key = ids.astype(np.int64) + 1
    # the margin depth's key (float32 bits, shifted): a pixel's key below it holds a hit
    # nearer than any of the obstacle's
    margin = np.float32(_OCCLUSION_MARGIN) * z_near.astype(np.float32)
    far_key = margin.view(np.int32).astype(np.int64) << _ID_BITS
    bounds = [0, *(b for b in np.cumsum(_PASSES) if b < len(ids)), len(ids)]
    rays = (d[0].ravel(), d[1].ravel(), d[2].ravel())
    for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
        # pixels come rectangle by rectangle: an obstacle's values are repeated, not gathered
        flat, area = _pixels(rects[lo:hi], W)
        keep = key.take(flat) >= np.repeat(far_key[lo:hi], area)
        n_kept = np.add.reduceat(keep, np.cumsum(area) - area, dtype=np.int64)  # areas > 0
        flat = flat[keep]
        ti = _pass_hits(params, kind_of[lo:hi], row_of[lo:hi], n_kept, flat, rays)
        keys = (ti.view(np.int32).astype(np.int64) << _ID_BITS) | np.repeat(id_key[lo:hi], n_kept)
        np.minimum.at(key, flat, keys)
    rows = slice(int(rects[:, 0].min()) * W, int(rects[:, 1].max()) * W)  # the rest as it was
    t.ravel()[rows] = (key[rows] >> _ID_BITS).astype(np.int32).view(np.float32)
    pid.ravel()[rows] = ((key[rows] & ((1 << _ID_BITS) - 1)) - 1).astype(pid.dtype)


def _pass_hits(params: dict[int, tuple[NDArray, _Params]], kind_of: NDArray, row_of: NDArray,
               n_kept: NDArray, flat: NDArray, rays: tuple[NDArray, NDArray, NDArray]
               ) -> NDArray:
    """Float32 ray parameters of one pass's pixels ``flat`` on their obstacles.

    The pass's obstacles have kinds ``kind_of``, rows ``row_of`` in their kind's ``params``
    and ``n_kept`` pixels each, in order; ``rays`` are the flat pixel rays.
    """
    dx, dy, dz = rays
    if len(params) == 1:  # one kind: each obstacle's parameters repeated over its pixels
        kind, (_, p) = next(iter(params.items()))
        return _KERNELS[kind](tuple(np.repeat(a[row_of], n_kept) for a in p), dx.take(flat),
                              dy.take(flat), dz.take(flat))
    ti = np.empty(len(flat), np.float32)
    who = np.repeat(np.arange(len(n_kept)), n_kept)
    for kind, (_, p) in params.items():
        m = np.flatnonzero(kind_of[who] == kind)
        if m.size:
            f = flat[m]
            ti[m] = _KERNELS[kind](_take(p, row_of[who[m]]), dx.take(f), dy.take(f), dz.take(f))
    return ti


def _shade_obstacles(prims: _TurnedPrims, fr: _Frame, ids: NDArray, rects: NDArray,
                     d: tuple[NDArray, NDArray, NDArray], t: NDArray, pid: NDArray,
                     gray: NDArray, face: NDArray, cfg: RenderConfig
                     ) -> tuple[NDArray, NDArray] | None:
    """Ambient shading of the obstacles' pixels into ``gray`` and ``face``, in place.

    Obstacles ``ids`` with a large rectangle ``rects`` and the target by their own
    ``shade_soa`` on it; the other cylinders' pixels at once (:func:`_cylinder_shade`), each
    other box and wall on its gathered pixels. Returns the target's pixels and RGB values (the
    one coloured obstacle), None when it is not seen. ``prims`` are ``fr``'s.
    """
    obs = prims.obs
    area = (rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2])
    own = (area > _BIG_RECT_PX) | (obs.kind[ids - 1] == _TARGET)
    coloured = None
    for k in np.flatnonzero(own).tolist():
        out = _shade_one(prims[int(ids[k])], int(ids[k]), rects[k], fr, d, t, pid, gray, face,
                         cfg)
        coloured = out if out is not None else coloured
    if np.all(own):
        return coloured
    shaded = np.zeros(obs.n + 1, bool)
    shaded[ids[own]] = True
    W = t.shape[1]
    lo = int(rects[:, 0].min()) * W  # obstacles' hits lie in their rectangles' rows
    flat = lo + np.flatnonzero(pid.ravel()[lo:int(rects[:, 1].max()) * W] >= 1)
    i_of = pid.ravel().take(flat).astype(np.int64)  # np.take: faster than fancy indexing
    mine = ~shaded.take(i_of)
    flat, i_of = flat[mine], i_of[mine]
    kind = obs.kind.take(i_of - 1)
    g, fc = gray.ravel(), face.ravel()
    dd = tuple(a.ravel() for a in d)
    m = kind == _CYLINDER
    if np.any(m):
        f, rows = flat[m], obs.row.take(i_of[m] - 1)
        # every cylinder's parameters, then each pixel's row: the same numbers, fewer of them
        p = _take(_cylinder_shading(fr.o, prims.xy[obs.cyl_anchor], obs.cyl_r, obs.cyl_h,
                                    obs.cyl_albedo, np.float32), rows)
        val, cap = _cylinder_shade(p, (dd[0].take(f), dd[1].take(f), dd[2].take(f)),
                                   t.ravel().take(f), fr.light, cfg)
        g[f], fc[f] = val, i_of[m].astype(np.int32) * _MAX_FACES + cap
    for i in np.unique(i_of[~m]).tolist():
        f = flat[i_of == i]
        prim = prims[i]
        assert isinstance(prim, _Box | _Wall)  # the other kinds
        val, cap = prim.shade_soa(fr.o, (dd[0][f], dd[1][f], dd[2][f]), t.ravel()[f],
                                  fr.light, cfg)
        g[f], fc[f] = val, i * _MAX_FACES + cap
    return coloured


def _shade_one(prim: _Prim, i: int, rect: NDArray, fr: _Frame,
               d: tuple[NDArray, NDArray, NDArray], t: NDArray, pid: NDArray, gray: NDArray,
               face: NDArray, cfg: RenderConfig) -> tuple[NDArray, NDArray] | None:
    """Ambient shading of obstacle ``i``'s pixels on its rectangle; the target's RGB values."""
    assert isinstance(prim, _Box | _Cylinder | _Wall)  # the obstacles (not the floor)
    W = t.shape[1]
    v0, v1, u0, u1 = (int(v) for v in rect)
    sl = (slice(v0, v1), slice(u0, u1))
    mine = pid[sl] == i
    if not mine.any():
        return None
    t_sl = np.where(mine, t[sl], 0)
    val, fc = prim.shade_soa(fr.o, (d[0][sl], d[1][sl], d[2][sl]), t_sl, fr.light, cfg)
    np.copyto(gray[sl], val, where=mine)
    np.copyto(face[sl], i * _MAX_FACES + fc, where=mine)
    if not isinstance(prim, _Cylinder) or prim.name != "target":  # the one RGB obstacle
        return None
    vv, uu = np.nonzero(mine)
    ratio = prim.albedo / prim.albedo.mean()
    return (vv + v0) * W + (uu + u0), (val[vv, uu][:, None] * ratio).astype(np.float32)
