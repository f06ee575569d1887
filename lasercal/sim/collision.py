"""Footprint collisions: what a robot's body overlaps in a world, frame W.

The body is the robot's rectangle (``RobotSpec.length_m`` given) or its footprint circle. For
many poses in one world, :class:`FootprintChecker` holds the obstacles as arrays and tests
only those near the pose.
Ray casting against the same obstacles is :func:`lasercal.sim.render.cast_rays`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.frames import robot_to_world_xy, world_to_robot_xy
from lasercal.scene import RobotSpec, World

__all__ = ["FootprintChecker", "footprint_collides", "robot_collides"]

_CULL_MARGIN_M = 1e-6  # growth of the cull's circles: far above float64 rounding


def robot_collides(world: World, xy: ArrayLike, radius: float) -> str | None:
    """What a robot footprint (a circle) at ``xy`` overlaps, or None.

    Parameters
    ----------
    world : World
    xy : (2,) tuple
        Footprint centre, frame W, metres.
    radius : float
        Footprint radius, metres.

    Returns
    -------
    str or None
        ``"cylinder0"``, ``"box1"``, ``"wall2"``, ``"target"`` or None.

    Examples
    --------
    >>> from lasercal.scene import Cylinder
    >>> robot_collides(World(cylinders=(Cylinder((1.0, 0.0), 0.25),)), (0.6, 0.0), 0.2)
    'cylinder0'
    """
    p = np.asarray(xy, dtype=np.float64)
    return FootprintChecker(world, RobotSpec(footprint_radius_m=radius), cull=False)(
        (p[0], p[1], 0.0))


def footprint_collides(world: World, pose: ArrayLike, robot: RobotSpec) -> str | None:
    """What the robot's body at ``pose`` overlaps, or None.

    For many poses in one world build a :class:`FootprintChecker` once.

    Parameters
    ----------
    world : World
    pose : (3,) tuple
        ``(x, y, theta)``, frame W: the body's centre and heading.
    robot : RobotSpec
        With ``length_m``: the ``width_m x length_m`` rectangle, long side along the heading;
        without: the circle of ``footprint_radius_m`` (:func:`robot_collides`).

    Returns
    -------
    str or None
        As :func:`robot_collides`.

    Examples
    --------
    >>> from lasercal.scene import Cylinder
    >>> w = World(cylinders=(Cylinder((0.0, 0.3), 0.075),))
    >>> jackal = RobotSpec(footprint_radius_m=0.333, width_m=0.43, length_m=0.508)
    >>> footprint_collides(w, (0, 0, 0), jackal), footprint_collides(w, (0, 0, np.pi / 2), jackal)
    (None, 'cylinder0')
    """
    return FootprintChecker(world, robot, cull=False)(pose)


class FootprintChecker:
    """:func:`footprint_collides` for one world and robot, the obstacles held as arrays.

    Build once, check many poses (the closed loop checks every step). Only the obstacles near
    the pose are tested: the cylinders in the grid cells around it (cells as large as the
    body's reach plus the largest radius) and the boxes, walls and target whose bounding
    circle the body's circle can touch (grown by a micrometre). The cull is exact: those
    left out are clear of the body, and the others are tested as :func:`footprint_collides`
    does, in the same order, so the answer is the same.

    Parameters
    ----------
    world : World
    robot : RobotSpec
    cull : bool
        Test only the obstacles near the pose (False: every one, for a single check).

    Examples
    --------
    >>> from lasercal.scene import Cylinder
    >>> check = FootprintChecker(World(cylinders=(Cylinder((1.0, 0.0), 0.25),)), RobotSpec())
    >>> check((0.0, 0.0, 0.0)), check((0.6, 0.0, 0.0))
    (None, 'cylinder0')
    """

    def __init__(self, world: World, robot: RobotSpec, *, cull: bool = True) -> None:
        self.world, self.robot, self._cull = world, robot, cull
        self._radius = robot.footprint_radius_m
        self._half = (None if robot.length_m is None
                      else np.array([robot.length_m, robot.width_m]) / 2)
        # how far the body reaches from its centre
        self._reach = self._radius if self._half is None else float(np.hypot(*self._half))
        n = len(world.cylinders)
        self._c = np.array([cyl.center for cyl in world.cylinders], dtype=np.float64).reshape(n, 2)
        self._r = np.array([cyl.radius for cyl in world.cylinders], dtype=np.float64)
        self._all = np.arange(n)
        self._cell = 1.01 * (self._reach + float(self._r.max(initial=0.0))) + _CULL_MARGIN_M
        self._grid = _grid(self._c, self._cell) if cull and n else {}

    def __call__(self, pose: ArrayLike) -> str | None:
        """What the body at ``pose`` ``(x, y, theta)``, frame W, overlaps, or None."""
        p = np.asarray(pose, dtype=np.float64).ravel()
        k = self._near_cylinders(p)
        if k.size:
            c, r = self._c[k], self._r[k]
            if self._half is None:
                hit = np.flatnonzero(np.hypot(p[0] - c[:, 0], p[1] - c[:, 1]) < self._radius + r)
            else:
                hit = np.flatnonzero(_outside_m(world_to_robot_xy(p, c), self._half) < r)
            if hit.size:
                return f"cylinder{k[hit[0]]}"
        if self._half is None:
            return self._circle_others(p[:2])
        return self._rectangle_others(p)

    def _near(self, p: NDArray[np.float64], centre: tuple[float, float] | NDArray[np.float64],
              bound: float) -> bool:
        """Whether the body's circle at ``p`` may touch the circle (``centre``, ``bound``)."""
        if not self._cull:
            return True
        gap = float(np.hypot(p[0] - centre[0], p[1] - centre[1])) - bound - self._reach
        return not gap > _CULL_MARGIN_M  # NaN: test it

    def _near_cylinders(self, p: NDArray[np.float64]) -> NDArray[np.intp]:
        """Indices (increasing) of the cylinders in the grid cells around ``p``."""
        if not self._cull or not np.all(np.isfinite(p[:2])):
            return self._all
        i, j = int(np.floor(p[0] / self._cell)), int(np.floor(p[1] / self._cell))
        parts = [self._grid[key] for key in ((i + di, j + dj) for di in (-1, 0, 1)
                                             for dj in (-1, 0, 1)) if key in self._grid]
        if not parts:
            return self._all[:0]
        return np.sort(np.concatenate(parts)) if len(parts) > 1 else parts[0]

    def _circle_others(self, p: NDArray[np.float64]) -> str | None:
        """Boxes, walls and the target against the footprint circle at ``p`` (2,)."""
        radius, world = self._radius, self.world
        for i, box in enumerate(world.boxes):
            if not self._near(p, box.center, float(np.hypot(*box.size[:2])) / 2):
                continue
            local = world_to_robot_xy((*box.center, box.yaw), p)[0]  # the box's own frame
            out = np.maximum(np.abs(local) - np.array(box.size[:2]) / 2, 0.0)
            if np.hypot(*out) < radius:
                return f"box{i}"
        for i, wall in enumerate(world.walls):
            a, b = np.asarray(wall.start, float), np.asarray(wall.end, float)
            if not self._near(p, (a + b) / 2, float(np.hypot(*(b - a))) / 2):
                continue
            e = b - a
            u = np.clip((p - a) @ e / max(e @ e, 1e-12), 0.0, 1.0)
            if np.hypot(*(p - a - u * e)) < radius:
                return f"wall{i}"
        tg = world.target
        if tg is not None and self._near(p, tg.position, tg.radius):
            if np.hypot(*(p - tg.position)) < radius + tg.radius:
                return "target"
        return None

    def _rectangle_others(self, p: NDArray[np.float64]) -> str | None:
        """Boxes, walls and the target against the body's rectangle at pose ``p`` (3,)."""
        assert self._half is not None, "a rectangle robot"
        half, world = self._half, self.world
        body: NDArray[np.float64] | None = None
        for i, box in enumerate(world.boxes):
            if self._near(p, box.center, float(np.hypot(*box.size[:2])) / 2):
                body = _rectangle(p, half) if body is None else body
                if _convex_overlap(body, _rectangle((*box.center, box.yaw),
                                                    np.array(box.size[:2]) / 2)):
                    return f"box{i}"
        for i, wall in enumerate(world.walls):
            ends = np.array([wall.start, wall.end], dtype=np.float64)
            if self._near(p, ends.mean(axis=0), float(np.hypot(*(ends[1] - ends[0]))) / 2):
                body = _rectangle(p, half) if body is None else body
                if _convex_overlap(body, ends):
                    return f"wall{i}"
        tg = world.target
        if tg is not None and self._near(p, tg.position, tg.radius):
            gap = _outside_m(world_to_robot_xy(p, [tg.position]), half)[0]
            if gap < tg.radius:
                return "target"
        return None


def _grid(centre: NDArray[np.float64], cell: float) -> dict[tuple[int, int], NDArray[np.intp]]:
    """The indices (increasing) of the points ``centre`` (M, 2) in each square grid cell."""
    ij = np.floor(centre / cell).astype(np.int64)
    order = np.lexsort((ij[:, 1], ij[:, 0]))
    key = ij[order]
    starts = np.flatnonzero(np.r_[True, np.any(key[1:] != key[:-1], axis=1)])
    return {(int(key[s, 0]), int(key[s, 1])): np.sort(part)
            for s, part in zip(starts, np.split(order, starts[1:]), strict=True)}


def _outside_m(local_xy: NDArray[np.float64], half: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of points (the rectangle's frame) outside the centred rectangle (0 inside)."""
    return np.hypot(*np.maximum(np.abs(local_xy) - half, 0.0).T)


def _rectangle(pose: ArrayLike, half: NDArray[np.float64]) -> NDArray[np.float64]:
    """Corners (4, 2) of the rectangle of half sizes ``half`` centred on ``pose``, frame W."""
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64) * half
    return robot_to_world_xy(np.asarray(pose, dtype=np.float64), corners)


def _convex_overlap(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    """Whether two convex polygons (corners in order; a segment is two corners) overlap.

    Separating axes: they are apart exactly when their projections are apart on the normal of
    some edge of one of them.
    """
    axes = []
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        axes.append(np.column_stack([-edges[:, 1], edges[:, 0]]))
    normals = np.concatenate(axes)
    pa, pb = a @ normals.T, b @ normals.T
    apart = (pa.max(0) < pb.min(0)) | (pb.max(0) < pa.min(0))
    return not bool(np.any(apart))
