from lasercal.sim.collision import robot_collides
from lasercal.sim.random_worlds import random_world
from lasercal.sim.worlds import bundled_worlds


def test_random_worlds_are_seeded_enclosed_and_start_clear():
    w1, w2 = random_world(5), random_world(5)
    assert w1 == w2 and len(w1.cylinders) > 3 and len(w1.walls) == 4
    assert robot_collides(w1, w1.robot.start[:2], w1.robot.footprint_radius_m) is None
    assert "paper_fig11" in bundled_worlds()
