"""The culled, broadcast ray cast against the renderer's primitives one by one, every ray each."""

from __future__ import annotations

import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.scene import Box, Cylinder, Target, Wall, World
from lasercal.sim.render import RayCaster, cast_rays
from lasercal.sim.render.primitives import _no_cull, _trace, _world_prims


def _reference(world: World, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Every ray against every primitive, one primitive at a time (no culling)."""
    return _trace(_world_prims(world), o, d, _no_cull)[0]


def _random_world(rng: np.random.Generator, n_cyl: int) -> World:
    return World(
        boxes=tuple(Box(tuple(rng.uniform(-4, 4, 2)), tuple(rng.uniform(0.05, 1.0, 3)),
                        rng.uniform(-3, 3)) for _ in range(rng.integers(0, 5))),
        cylinders=tuple(Cylinder(tuple(rng.uniform(-4, 4, 2)), rng.uniform(0.02, 0.5),
                                 rng.uniform(0.05, 1.2)) for _ in range(n_cyl)),
        walls=tuple(Wall(tuple(rng.uniform(-4, 4, 2)), tuple(rng.uniform(-4, 4, 2)),
                         rng.uniform(0.1, 1.0)) for _ in range(rng.integers(0, 3))),
        target=Target(tuple(rng.uniform(-4, 4, 2))) if rng.random() < 0.5 else None)


def _rays(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    d[:, 2] = 0.3 * d[:, 2] - rng.uniform(0, 0.3, n)  # mostly down, as the laser sheet
    d[::7, 2] = 0.0                                    # level: no floor hit, unbounded reach
    d[::11, 2] = np.abs(d[::11, 2])                    # up
    d[::13, :2] = 0.0                                  # vertical
    return d


@pytest.mark.parametrize("seed", range(6))
def test_culled_cast_equals_every_ray_against_every_primitive(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        world = _random_world(rng, int(rng.integers(0, 60)))
        cast = RayCaster(world)
        o = np.array([*rng.uniform(-4, 4, 2), rng.uniform(0.05, 1.2)])
        d = _rays(rng, 200)
        ref = _reference(world, o, d)
        # the same float64 arithmetic: equal to the last bit, not to a tolerance
        np.testing.assert_array_equal(cast(o, d), ref)
        max_t = rng.uniform(0, 6, len(d))
        np.testing.assert_array_equal(cast(o, d, max_t=max_t), np.where(ref > max_t, np.inf, ref))


def test_culled_cast_in_a_dense_forest_from_inside_and_beside_cylinders():
    # BARN-like: 300 thin cylinders; origins on a cylinder's axis, on its surface, just outside
    rng = np.random.default_rng(7)
    world = World(cylinders=tuple(Cylinder(tuple(rng.uniform(-2, 2, 2)), 0.075, 0.5)
                                  for _ in range(300)))
    cast = RayCaster(world)
    c = np.array(world.cylinders[0].center)
    for off in (0.0, 0.075, 0.0751, 0.2):
        o = np.array([c[0] + off, c[1], 0.2])
        d = _rays(rng, 400)
        np.testing.assert_array_equal(cast(o, d), _reference(world, o, d))


def test_reach_reports_only_hits_within_it():
    world = World(walls=(Wall((2.0, -1.0), (2.0, 1.0), 1.0),))
    o, d = np.array([0.0, 0.0, 0.5]), np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    # a line-of-sight test to a point 1.5 m away: the wall at 2 m is no occluder
    assert cast_rays(world, o, d, max_t=1.5).tolist() == [np.inf, 1.0]
    assert cast_rays(world, o, d, max_t=np.array([2.0, 1.0])).tolist() == [2.0, 1.0]
    assert cast_rays(world, o, np.zeros((0, 3))).shape == (0,)
    assert cast_rays(World(), o, d).tolist() == [np.inf, np.inf]


def test_a_wall_of_zero_length_is_refused():
    with pytest.raises(ConfigError, match="wall0: start and end coincide"):
        RayCaster(World(walls=(Wall((1.0, 1.0), (1.0, 1.0)),)))


def test_pairs_and_every_ray_against_each_obstacle_agree(monkeypatch):
    # the two ways of one cast (pairs culled by bearing and reach, or dense) to the last bit
    import lasercal.sim.render.raycast as raycast

    rng = np.random.default_rng(5)
    for _ in range(30):
        world = _random_world(rng, int(rng.integers(1, 80)))
        o = np.array([*rng.uniform(-4, 4, 2), rng.uniform(0.05, 1.2)])
        d = _rays(rng, 150)
        max_t = rng.uniform(0, 6, len(d))
        monkeypatch.setattr(raycast, "_DENSE_PAIRS", 0)
        pairs = RayCaster(world)(o, d), RayCaster(world)(o, d, max_t=max_t)
        monkeypatch.setattr(raycast, "_DENSE_PAIRS", 10**9)
        dense = RayCaster(world)(o, d), RayCaster(world)(o, d, max_t=max_t)
        for a, b in zip(pairs, dense, strict=True):
            np.testing.assert_array_equal(a, b)
