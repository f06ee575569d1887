import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.sim.collision import robot_collides
from lasercal.sim.metrics import passage_radius_m, reference_length_m
from lasercal.sim.random_worlds import barn_like_world, random_world
from lasercal.sim.worlds import bundled_worlds


def test_random_worlds_are_seeded_enclosed_and_start_clear():
    w1, w2 = random_world(5), random_world(5)
    assert w1 == w2 and len(w1.cylinders) > 3 and len(w1.walls) == 4
    assert robot_collides(w1, w1.robot.start[:2], w1.robot.footprint_radius_m) is None
    assert "paper_fig11" in bundled_worlds()


def test_barn_like_worlds_have_barns_layout_and_an_open_passage():
    w = barn_like_world(3)
    assert w == barn_like_world(3) and w != barn_like_world(4)
    xy = np.array([c.center for c in w.cylinders])
    # the walls: both sides over the corridor's length, and its closed end
    assert np.isclose(xy[:, 0].min(), -4.425) and np.isclose(xy[:, 0].max(), -0.075)
    assert np.isclose(xy[:, 1].min(), 0.075) and np.isclose(xy[:, 1].max(), 9.525)
    field = xy[(xy[:, 0] > -4.4) & (xy[:, 0] < -0.1) & (xy[:, 1] > 0.1)]
    assert len(field) > 0 and field[:, 1].min() >= 5.175 - 1e-9
    assert w.robot.start == (-2.25, 3.0, np.pi / 2) and w.robot.length_m == 0.508
    assert robot_collides(w, w.robot.start[:2], w.robot.footprint_radius_m) is None
    assert passage_radius_m(w) >= 0.35
    # the reference route keeps the robot's half-width off every post, to within the 5 cm
    # grid's cell (the posts are rasterised)
    route = np.array(w.reference_path)
    gap = np.hypot(*(route[:, None] - xy[None]).transpose(2, 0, 1)).min()
    assert gap >= 0.075 + 0.215 - 0.05 and 10.0 <= reference_length_m(w) < 12.0


def test_a_field_no_circle_gets_through_is_refused():
    with pytest.raises(ConfigError, match="lets a circle"):
        barn_like_world(0, fill=(0.9, 0.95), rounds=(0, 0), max_tries=3)
