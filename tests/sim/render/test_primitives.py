"""Scene primitives: exact ray distances through cast_rays (the simulator's laser sensor)."""

from __future__ import annotations

import numpy as np

from lasercal.scene import Box, Cylinder, Target, Wall, World
from lasercal.sim.render import cast_rays


def test_cast_rays_hits_each_primitive_at_its_analytic_distance():
    world = World(boxes=(Box((2.0, 0.0), (0.4, 0.6, 0.5), np.pi / 2),),
                  cylinders=(Cylinder((0.0, 3.0), 0.25, 0.6),),
                  walls=(Wall((-4.0, -1.0), (-4.0, 1.0), 1.0),))
    o = np.array([0.0, 0.0, 0.2])
    d = np.array([[1.0, 0.0, 0.0],     # the box, yawed 90 deg: its 0.6 m side faces x
                  [0.0, 1.0, 0.0],     # the cylinder's side
                  [-1.0, 0.0, 0.0],    # the wall
                  [0.0, 0.0, -1.0],    # the floor
                  [0.0, -1.0, 0.0],    # nothing
                  [0.0, 2.0, 0.0]])    # the cylinder again, in units of a longer direction
    t = cast_rays(world, o, d)
    # float64 slab, quadratic and plane solutions: exact to rounding
    np.testing.assert_allclose(t[:5], [2.0 - 0.3, 3.0 - 0.25, 4.0, 0.2, np.inf], rtol=1e-12)
    assert t[5] == t[1] / 2


def test_cast_rays_sees_the_cylinder_cap_and_passes_over_obstacles():
    world = World(cylinders=(Cylinder((1.0, 0.0), 0.3, 0.5),),
                  walls=(Wall((3.0, -1.0), (3.0, 1.0), 0.4),))
    o = np.array([1.0, 0.0, 2.0])
    t = cast_rays(world, o, np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]))
    # straight down onto the cap at z = 0.5; level at z = 2 over the 0.4 m wall: nothing
    np.testing.assert_allclose(t, [1.5, np.inf])


def test_cast_rays_sees_the_target_unless_it_is_removed():
    target = Target((2.0, 0.0), radius=0.1, height=1.0)
    o, d = np.array([0.0, 0.0, 0.5]), np.array([[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(cast_rays(World(target=target), o, d), [1.9], rtol=1e-12)
    assert cast_rays(World(), o, d)[0] == np.inf
