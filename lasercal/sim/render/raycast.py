"""The exact ray cast of a world: every ray against every candidate obstacle in one broadcast.

:class:`RayCaster` holds a world's floor, boxes, cylinders, walls and target post as arrays (frame
W) and intersects N rays with M obstacles of a kind in one numpy broadcast, ``(M, N)`` (the
rays along contiguous rows: the obstacles are few, the rays many), with the hit kernels of
the renderer's primitives (:mod:`lasercal.sim.render.primitives`) in float64: the distances
are bit-identical to the renderer's. Before the broadcast, obstacles that no ray can reach
are culled: each ray's reach is its floor hit or the caller's ``max_t``, and an obstacle
whose bounding box misses the bounding box of all rays' reaches (grown by a micrometre)
cannot be hit within them; of the others, each ray meets only those whose circle in xy its
bearing points at (:func:`_pairs`, one broadcast of all rays against all candidates), and
the kernels run on those pairs. The culls are exact: a ray's nearest hit
within its reach is the same with or without them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError
from lasercal.frames import rotation_z
from lasercal.scene import World
from lasercal.sim.render.primitives import (
    _box_hit,
    _box_params,
    _cylinder_hit,
    _cylinder_params,
    _Params,
    _wall_hit,
    _wall_params,
)

__all__ = ["RayCaster", "cast_rays"]

_CULL_MARGIN_M = 1e-6  # growth of the rays' bounding box: far above float64 rounding of a hit
_DENSE_PAIRS = 2000  # up to this many (ray, obstacle) pairs, all are intersected
_UNBOUNDED = (np.full(3, -np.inf), np.full(3, np.inf))  # read only: the box of an unbounded reach
_UNBOUNDED[0].setflags(write=False)
_UNBOUNDED[1].setflags(write=False)


@dataclass(frozen=True, eq=False)
class _Kind:
    """One kind of obstacle: bounding boxes (frame W), its arrays and its hit kernel."""

    lo: NDArray  # (3, M) bounding-box corners, one row per axis (for the cull's broadcasts)
    hi: NDArray  # (3, M)
    centre: NDArray  # (M, 2) a circle in xy holding each obstacle
    radius: NDArray  # (M,)
    params: Callable[[NDArray, NDArray], _Params]  # (origin, rows kept) -> kernel parameters
    hit: Callable[[_Params, NDArray, NDArray, NDArray], NDArray]


def _kind(lo: NDArray, hi: NDArray, centre: NDArray, radius: NDArray,
          params: Callable[[NDArray, NDArray], _Params],
          hit: Callable[[_Params, NDArray, NDArray, NDArray], NDArray]) -> _Kind:
    """A :class:`_Kind` from (M, 3) bounding-box corners."""
    return _Kind(np.ascontiguousarray(lo.T), np.ascontiguousarray(hi.T), centre, radius,
                 params, hit)


def _boxes(world: World) -> _Kind:
    n = len(world.boxes)
    h = np.array([b.size for b in world.boxes], dtype=np.float64).reshape(n, 3) / 2
    c = np.column_stack([np.array([b.center for b in world.boxes]).reshape(n, 2), h[:, 2]])
    R = np.array([rotation_z(b.yaw) for b in world.boxes]).reshape(n, 3, 3)  # local -> W
    co, si = R[:, 0, 0], R[:, 1, 0]
    ext = np.column_stack([np.abs(co) * h[:, 0] + np.abs(si) * h[:, 1],
                           np.abs(si) * h[:, 0] + np.abs(co) * h[:, 1], h[:, 2]])
    return _kind(c - ext, c + ext, c[:, :2], np.hypot(h[:, 0], h[:, 1]),
                 lambda o, k: _box_params(o, c[k], h[k], co[k], si[k], np.float64), _box_hit)


def _cylinders(world: World) -> _Kind:
    cyl = [(c.center, float(c.radius), float(c.height)) for c in world.cylinders]
    if world.target is not None:
        t = world.target
        cyl.append((t.position, float(t.radius), float(t.height)))
    n = len(cyl)
    c = np.array([x[0] for x in cyl], dtype=np.float64).reshape(n, 2)
    r = np.array([x[1] for x in cyl], dtype=np.float64)
    r2 = np.array([x[1]**2 for x in cyl], dtype=np.float64)  # as _Cylinder squares it
    height = np.array([x[2] for x in cyl], dtype=np.float64)
    lo = np.column_stack([c - r[:, None], np.zeros(n)])
    hi = np.column_stack([c + r[:, None], height])
    return _kind(lo, hi, c, r,
                 lambda o, k: _cylinder_params(o, c[k], r2[k], height[k], np.float64),
                 _cylinder_hit)


def _walls(world: World) -> _Kind:
    n = len(world.walls)
    a = np.array([w.start for w in world.walls], dtype=np.float64).reshape(n, 2)
    b = np.array([w.end for w in world.walls], dtype=np.float64).reshape(n, 2)
    e = np.column_stack([b - a, np.zeros(n)])
    # the norm of each 3-vector as _Wall takes it (np.linalg.norm), so the hits are identical
    length = np.array([np.linalg.norm(row) for row in e], dtype=np.float64)
    if np.any(length <= 0):
        raise ConfigError(f"wall{int(np.flatnonzero(length <= 0)[0])}: start and end coincide")
    u = e[:, :2] / length[:, None]
    height = np.array([w.height for w in world.walls], dtype=np.float64)
    lo = np.column_stack([np.minimum(a, b), np.zeros(n)])
    hi = np.column_stack([np.maximum(a, b), height])
    return _kind(lo, hi, (a + b) / 2, length / 2,
                 lambda o, k: _wall_params(o, a[k], u[k], length[k], height[k], np.float64),
                 _wall_hit)


class RayCaster:
    """The exact ray cast of one world, its obstacles held as arrays (build once, cast often).

    The same surfaces the renderer draws (floor, boxes, cylinders, walls, the target post),
    without shading: the simulator's exact laser sensor and its line-of-sight tests. Each call
    broadcasts its rays against every obstacle its rays can reach (module docstring).

    Parameters
    ----------
    world : World

    Raises
    ------
    ConfigError
        If a wall's start and end coincide.

    Examples
    --------
    >>> from lasercal.scene import Cylinder
    >>> cast = RayCaster(World(cylinders=(Cylinder((2.0, 0.0), 0.5),)))
    >>> cast(np.array([0.0, 0.0, 0.3]), np.array([[1.0, 0, 0], [-1.0, 0, 0]]))
    array([1.5, inf])
    """

    def __init__(self, world: World) -> None:
        self._kinds = tuple(k for k in (_boxes(world), _cylinders(world), _walls(world))
                            if len(k.radius))

    def __call__(self, origin: ArrayLike, dirs: ArrayLike, *,
                 max_t: ArrayLike | None = None) -> NDArray[np.float64]:
        """Ray parameter of each ray's nearest hit; inf where it hits nothing (within ``max_t``).

        Parameters
        ----------
        origin : (3,) float array, metres, frame W
        dirs : (N, 3) float array, frame W
            Directions; the result is in units of their length.
        max_t : float or (N,) float array, optional
            Reach of each ray: a nearest hit beyond it is reported as inf (a line-of-sight test
            to a point at ``max_t`` asks no more), and obstacles beyond every ray's reach are
            not intersected at all.

        Returns
        -------
        (N,) float array
        """
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        # (3, N): the kernels broadcast obstacles down and rays along contiguous rows
        dx, dy, dz = d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3).T.copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[2] / dz
            t = np.where(np.isfinite(t) & (t > 0), t, np.inf)  # the floor z = 0
            reach = t if max_t is None else np.minimum(t, max_t)
            if t.size == 0:
                return t
            lo, hi = _reach_box(o, d, reach)
            for kind in self._kinds:
                inbox = (kind.hi >= lo[:, None]) & (kind.lo <= hi[:, None])
                keep = np.flatnonzero(inbox.all(axis=0))
                if keep.size == 0:
                    continue
                if keep.size * t.size <= _DENSE_PAIRS:  # few: every ray against each
                    p = tuple(a[:, None] for a in kind.params(o, keep))
                    t = np.minimum(t, kind.hit(p, dx, dy, dz).min(axis=0))
                    continue
                ray, obs = _pairs(o, d, kind.centre[keep], kind.radius[keep])
                if ray.size:
                    # the parameters are per obstacle, elementwise: those of each pair's
                    np.minimum.at(t, ray, kind.hit(kind.params(o, keep[obs]), dx[ray], dy[ray],
                                                   dz[ray]))
        return t if max_t is None else np.where(t > reach, np.inf, t)


def _pairs(o: NDArray, d: NDArray, centre: NDArray, radius: NDArray
           ) -> tuple[NDArray, NDArray]:
    """The (ray, obstacle) pairs whose xy paths may meet: all rays x all obstacles at once.

    A ray from ``o`` outside an obstacle's circle (centre, radius; grown by a micrometre)
    meets it only if its bearing is within ``asin(radius / distance)`` of the centre's; a
    vertical ray meets none it does not start in. ``d`` is (3, N), the broadcasts (M, N);
    the pairs come obstacle by obstacle. A pair beyond the ray's reach is kept: its hit, if
    any, lies beyond the reach and changes no ray's nearest one (the kernels are cheaper per
    pair than this test per ray and obstacle).
    """
    v = centre - o[:2]  # (M, 2)
    dist = np.hypot(v[:, 0], v[:, 1])
    r = radius + _CULL_MARGIN_M * (1 + dist)
    inside = dist <= r
    cos_a = np.sqrt(np.maximum(1 - (r / np.where(inside, 1.0, dist)) ** 2, 0.0))
    d_xy = np.hypot(d[0], d[1])
    ux, uy = d[0] / d_xy, d[1] / d_xy  # NaN for a vertical ray: ahead of no circle
    ahead = ux * v[:, :1] + uy * v[:, 1:2] >= (cos_a * dist)[:, None]
    if inside.any():
        ahead |= inside[:, None]
    # the flat indices split: several times faster than the 2-D nonzero, the same pairs
    obs, ray = np.divmod(ahead.ravel().nonzero()[0], d.shape[1])
    return ray, obs


def _reach_box(o: NDArray, d: NDArray, reach: NDArray) -> tuple[NDArray, NDArray]:
    """Bounding box of the segments from ``o`` along ``d`` (3, N) to ``reach`` (inf: unbounded)."""
    if not np.isfinite(reach).all():
        return _UNBOUNDED
    ends = o[:, None] + reach * d
    lo = np.minimum(ends.min(axis=1), o) - _CULL_MARGIN_M
    hi = np.maximum(ends.max(axis=1), o) + _CULL_MARGIN_M
    return lo, hi


def cast_rays(world: World, origin: ArrayLike, dirs: ArrayLike, *,
              max_t: ArrayLike | None = None) -> NDArray[np.float64]:
    """Distance along rays from one point to the first surface of a world (frame W).

    A :class:`RayCaster` built for one call; build one and reuse it for many casts of a world.

    Parameters
    ----------
    world : World
    origin : (3,) float array, metres, frame W
    dirs : (N, 3) float array, frame W
        Directions; the result is in units of their length.
    max_t : float or (N,) float array, optional
        A nearest hit beyond it is reported as inf.

    Returns
    -------
    (N,) float array
        Ray parameter of the nearest hit; inf where the ray hits nothing.

    Examples
    --------
    >>> from lasercal.scene import Wall
    >>> world = World(walls=(Wall((2.0, -1.0), (2.0, 1.0), 1.0),))
    >>> cast_rays(world, np.array([0.0, 0.0, 0.5]), np.array([[1.0, 0, 0], [0, 0, -1.0]]))
    array([2. , 0.5])
    """
    return RayCaster(world)(origin, dirs, max_t=max_t)
