"""Footprint collisions: what a robot's body overlaps in a world, frame W.

The body is the robot's rectangle (``RobotSpec.length_m`` given) or its footprint circle.
Ray casting against the same obstacles is :func:`lasercal.sim.render.cast_rays`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.frames import robot_to_world_xy, world_to_robot_xy
from lasercal.scene import RobotSpec, World

__all__ = ["footprint_collides", "robot_collides"]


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
    if world.cylinders:  # all at once: a BARN world has hundreds
        c = np.array([cyl.center for cyl in world.cylinders], dtype=np.float64)
        r = np.array([cyl.radius for cyl in world.cylinders], dtype=np.float64)
        hit = np.flatnonzero(np.hypot(p[0] - c[:, 0], p[1] - c[:, 1]) < radius + r)
        if hit.size:
            return f"cylinder{hit[0]}"
    for i, box in enumerate(world.boxes):
        local = world_to_robot_xy((*box.center, box.yaw), p)[0]  # the box's own frame
        out = np.maximum(np.abs(local) - np.array(box.size[:2]) / 2, 0.0)
        if np.hypot(*out) < radius:
            return f"box{i}"
    for i, wall in enumerate(world.walls):
        a, b = np.asarray(wall.start, float), np.asarray(wall.end, float)
        e = b - a
        u = np.clip((p - a) @ e / max(e @ e, 1e-12), 0.0, 1.0)
        if np.hypot(*(p - a - u * e)) < radius:
            return f"wall{i}"
    if world.target is not None:
        if np.hypot(*(p - world.target.position)) < radius + world.target.radius:
            return "target"
    return None


def footprint_collides(world: World, pose: ArrayLike, robot: RobotSpec) -> str | None:
    """What the robot's body at ``pose`` overlaps, or None.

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
    p = np.asarray(pose, dtype=np.float64).ravel()
    if robot.length_m is None:
        return robot_collides(world, p[:2], robot.footprint_radius_m)
    half = np.array([robot.length_m, robot.width_m]) / 2
    if world.cylinders:
        c = np.array([cyl.center for cyl in world.cylinders], dtype=np.float64)
        r = np.array([cyl.radius for cyl in world.cylinders], dtype=np.float64)
        hit = np.flatnonzero(_outside_m(world_to_robot_xy(p, c), half) < r)
        if hit.size:
            return f"cylinder{hit[0]}"
    body = _rectangle(p, half)
    for i, box in enumerate(world.boxes):
        if _convex_overlap(body, _rectangle((*box.center, box.yaw), np.array(box.size[:2]) / 2)):
            return f"box{i}"
    for i, wall in enumerate(world.walls):
        if _convex_overlap(body, np.array([wall.start, wall.end], dtype=np.float64)):
            return f"wall{i}"
    if world.target is not None:
        gap = _outside_m(world_to_robot_xy(p, [world.target.position]), half)[0]
        if gap < world.target.radius:
            return "target"
    return None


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
