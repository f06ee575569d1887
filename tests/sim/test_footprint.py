"""Collisions on the robot's rectangle (``RobotSpec.length_m``) against every kind of obstacle."""

import numpy as np

from lasercal.io.worldfile import dump_world, loads_world
from lasercal.scene import Box, Cylinder, RobotSpec, Target, Wall, World
from lasercal.sim.collision import footprint_collides, robot_collides

JACKAL = RobotSpec(footprint_radius_m=0.333, width_m=0.43, length_m=0.508)


def test_a_post_beside_the_body_is_inside_the_circle_but_clear_of_the_rectangle():
    w = World(cylinders=(Cylinder((0.0, 0.3), 0.075),))
    assert robot_collides(w, (0.0, 0.0), JACKAL.footprint_radius_m) == "cylinder0"
    assert footprint_collides(w, (0.0, 0.0, 0.0), JACKAL) is None      # 0.3 - 0.215 > 0.075
    assert footprint_collides(w, (0.0, 0.02, 0.0), JACKAL) == "cylinder0"
    # ahead: the half length is 0.254
    ahead = World(cylinders=(Cylinder((0.33, 0.0), 0.075),))
    assert footprint_collides(ahead, (0.0, 0.0, 0.0), JACKAL) is None
    assert footprint_collides(ahead, (0.01, 0.0, 0.0), JACKAL) == "cylinder0"
    # a corner reaches 0.333 m, diagonally
    corner = np.array([0.254, 0.215]) * (1 + (0.075 + 0.001) / 0.333)
    diag = World(cylinders=(Cylinder(tuple(corner), 0.075),))
    assert footprint_collides(diag, (0.0, 0.0, 0.0), JACKAL) is None
    assert footprint_collides(diag, (0.005, 0.005, 0.0), JACKAL) == "cylinder0"


def test_without_a_length_the_circle_decides():
    round_robot = RobotSpec(footprint_radius_m=0.2)
    w = World(cylinders=(Cylinder((0.3, 0.0), 0.075),), walls=(Wall((-1, 0.25), (1, 0.25)),))
    for xy in [(0.0, 0.0), (-0.05, 0.0), (0.0, -0.1), (-0.2, -0.1)]:
        assert footprint_collides(w, (*xy, 1.0), round_robot) == robot_collides(w, xy, 0.2)


def _depth_in_body(pose, pts):
    """How deep points (frame W) lie inside the Jackal's rectangle at pose (< 0: outside)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = np.asarray(pts) - pose[:2]
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return np.min(np.array([0.254, 0.215]) - np.abs(local), axis=1)


def _body_gap(pose, pts):
    """Distance of points (frame W) outside the Jackal's rectangle at pose (0 inside)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = np.asarray(pts) - pose[:2]
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return np.hypot(*np.maximum(np.abs(local) - [0.254, 0.215], 0.0).T)


def test_boxes_and_walls_agree_with_sampled_shapes():
    # the obstacle's outline and inside sampled finely: overlap is clear when a sample lies
    # 1 cm deep in the body, absence when every sample is 1 cm away from it
    rng = np.random.default_rng(3)
    box = Box((0.0, 0.0), (0.6, 0.3, 0.5), yaw=0.4)
    u, v = np.meshgrid(np.linspace(-0.3, 0.3, 121), np.linspace(-0.15, 0.15, 61))
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    box_pts = np.column_stack([c * u.ravel() - s * v.ravel(), s * u.ravel() + c * v.ravel()])
    wall = Wall((-0.5, -0.4), (0.6, 0.5))
    wall_pts = np.linspace(wall.start, wall.end, 400)
    decided = 0
    for _ in range(400):
        pose = np.array([*rng.uniform(-0.9, 0.9, 2), rng.uniform(-np.pi, np.pi)])
        for world, pts, name in ((World(boxes=(box,)), box_pts, "box0"),
                                 (World(walls=(wall,)), wall_pts, "wall0")):
            deep, gap = _depth_in_body(pose, pts).max() > 0.01, _body_gap(pose, pts).min() > 0.01
            if deep or gap:
                assert (footprint_collides(world, pose, JACKAL) == name) == deep, (pose, name)
                decided += 1
    assert decided > 700


def test_the_target_post_counts():
    w = World(target=Target((0.0, 0.3), radius=0.08))
    assert footprint_collides(w, (0.0, 0.0, 0.0), JACKAL) is None
    assert footprint_collides(w, (0.0, 0.0, np.pi / 2), JACKAL) == "target"


def test_the_world_file_keeps_the_length_and_reads_files_without_one():
    w = World(robot=JACKAL)
    assert loads_world(dump_world(w)).robot == JACKAL
    assert "length_m" not in dump_world(World())
    assert loads_world(dump_world(World())).robot.length_m is None


def test_the_culled_checker_answers_as_every_obstacle_checked():
    from lasercal.sim.collision import FootprintChecker
    from tests.sim.test_collision_many import cluttered_world

    rng = np.random.default_rng(11)
    kinds = set()
    for _ in range(60):
        world = cluttered_world(rng, max_cylinders=200, max_walls=3)
        for robot in (JACKAL, RobotSpec(footprint_radius_m=float(rng.uniform(0.05, 0.4)))):
            check = FootprintChecker(world, robot)
            for _ in range(40):
                pose = (*rng.uniform(-3.5, 3.5, 2), rng.uniform(-4, 4))
                got = check(pose)
                assert got == footprint_collides(world, pose, robot), pose
                kinds.add(None if got is None else got.rstrip("0123456789"))
    assert kinds == {None, "cylinder", "box", "wall", "target"}
