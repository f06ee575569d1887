import numpy as np

from lasercal.scene import Box, Cylinder, Target, Wall, World
from lasercal.sim.collision import robot_collides


def test_footprint_collisions_against_every_shape():
    w = World(cylinders=(Cylinder((2.0, 0.0), 0.3),), boxes=(Box((0.0, 2.0), (1.0, 0.4, 0.5),
              yaw=np.pi / 2),), walls=(Wall((-3.0, -1.0), (3.0, -1.0)),), target=Target((5, 0)))
    assert robot_collides(w, (1.55, 0.0), 0.2) == "cylinder0"
    assert robot_collides(w, (1.45, 0.0), 0.2) is None
    # the box is 1 m long along y after the 90 deg yaw: its end at y = 1.5
    assert robot_collides(w, (0.0, 1.35), 0.2) == "box0"
    assert robot_collides(w, (0.35, 2.0), 0.2) == "box0"      # 0.2 m half-width + 0.2 m radius
    assert robot_collides(w, (0.42, 2.0), 0.2) is None
    assert robot_collides(w, (0.0, -0.85), 0.2) == "wall0"
    assert robot_collides(w, (4.75, 0.0), 0.2) == "target"
