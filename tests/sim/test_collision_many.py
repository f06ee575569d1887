"""Footprint collisions in worlds of many obstacles: the first one hit, as checked one by one."""

from __future__ import annotations

import numpy as np

from lasercal.frames import world_to_robot_xy
from lasercal.scene import Box, Cylinder, Target, Wall, World
from lasercal.sim.collision import robot_collides


def _one_by_one(world: World, xy: tuple[float, float], radius: float) -> str | None:
    """The footprint test obstacle by obstacle, cylinders, boxes, walls, target."""
    p = np.asarray(xy, dtype=np.float64)
    for i, cyl in enumerate(world.cylinders):
        if np.hypot(*(p - cyl.center)) < radius + cyl.radius:
            return f"cylinder{i}"
    for i, box in enumerate(world.boxes):
        local = world_to_robot_xy((*box.center, box.yaw), p)[0]
        if np.hypot(*np.maximum(np.abs(local) - np.array(box.size[:2]) / 2, 0.0)) < radius:
            return f"box{i}"
    for i, wall in enumerate(world.walls):
        a, b = np.asarray(wall.start, float), np.asarray(wall.end, float)
        e = b - a
        u = np.clip((p - a) @ e / max(e @ e, 1e-12), 0.0, 1.0)
        if np.hypot(*(p - a - u * e)) < radius:
            return f"wall{i}"
    if world.target is not None and np.hypot(*(p - world.target.position)) < (
            radius + world.target.radius):
        return "target"
    return None


def cluttered_world(rng: np.random.Generator, *, max_cylinders: int, max_walls: int) -> World:
    """A random 6 x 6 m field: up to ``max_cylinders`` cylinders, two boxes, some walls, a target.

    The other collision tests draw their worlds here too.
    """
    return World(
        cylinders=tuple(Cylinder(tuple(rng.uniform(-3, 3, 2)), rng.uniform(0.02, 0.4))
                        for _ in range(rng.integers(0, max_cylinders))),
        boxes=tuple(Box(tuple(rng.uniform(-3, 3, 2)), tuple(rng.uniform(0.1, 1, 3)),
                        rng.uniform(-3, 3)) for _ in range(rng.integers(0, 3))),
        walls=tuple(Wall(tuple(rng.uniform(-3, 3, 2)), tuple(rng.uniform(-3, 3, 2)))
                    for _ in range(rng.integers(0, max_walls))),
        target=Target(tuple(rng.uniform(-3, 3, 2))))


def test_collisions_in_cluttered_worlds_are_those_checked_one_by_one():
    rng = np.random.default_rng(2)
    hits = set()
    for _ in range(200):
        world = cluttered_world(rng, max_cylinders=250, max_walls=2)
        for _ in range(10):
            xy, r = tuple(rng.uniform(-3, 3, 2)), rng.uniform(0.05, 0.35)
            got = robot_collides(world, xy, r)
            assert got == _one_by_one(world, xy, r)
            hits.add(None if got is None else got.rstrip("0123456789"))
    assert hits == {None, "cylinder", "box", "wall", "target"}  # every kind came up
