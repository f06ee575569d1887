import numpy as np

from lasercal.frames import (
    Mount,
    T_world_robot,
    apply_transform,
    invert_transform,
    robot_to_world_xy,
    world_to_robot_xy,
)


def test_level_mount_matches_paper_notes_formula():
    # docs/paper-errata.md: a level camera at robot (t_x, 0, h) sees (x_c, y_c, z_c)
    # at (t_x + z_c, -x_c, h - y_c)
    rng = np.random.default_rng(1)
    p = rng.normal(size=(50, 3))
    m = Mount(height_m=0.25, x_m=0.12)
    expected = np.column_stack([0.12 + p[:, 2], -p[:, 0], 0.25 - p[:, 1]])
    assert np.allclose(m.cam_to_robot(p), expected)


def test_pitch_down_points_the_optical_axis_at_the_floor():
    m = Mount(height_m=0.3, pitch_rad=np.deg2rad(10.0))
    axis = m.cam_to_robot([[0, 0, 1.0]])[0] - m.cam_to_robot([[0, 0, 0.0]])[0]
    assert axis[2] < 0 and np.isclose(np.arctan2(-axis[2], axis[0]), np.deg2rad(10.0))


def test_floor_plane_in_camera_frame():
    m = Mount(height_m=0.25, pitch_rad=0.05)
    n, k = m.floor_plane_cam()
    rng = np.random.default_rng(2)
    floor_robot = np.column_stack([rng.uniform(0, 3, 20), rng.uniform(-1, 1, 20), np.zeros(20)])
    floor_cam = apply_transform(invert_transform(m.T_robot_cam), floor_robot)
    assert np.allclose(floor_cam @ n, k)
    assert np.isclose(k, -0.25)  # the camera centre is 0.25 m above the floor, n points up


def test_world_robot_transform_and_inverse():
    T = T_world_robot(1.0, 2.0, np.pi / 2)
    assert np.allclose(apply_transform(T, [[1.0, 0, 0]]), [[1.0, 3.0, 0]])  # forward is +y
    assert np.allclose(invert_transform(T) @ T, np.eye(4))


def test_one_point_maps_as_the_same_point_among_many():
    # one point takes a shortcut (numpy scalars): the numbers must be those of the array path
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.normal(size=(200, 2)) * 4, [[-0.0, 0.0], [1e-300, -1e300]]])
    for pose in rng.normal(size=(20, 3)) * [3.0, 3.0, 4.0]:
        for f in (world_to_robot_xy, robot_to_world_xy):
            many = f(pose, pts)
            one = np.vstack([f(pose, p) for p in pts])
            np.testing.assert_array_equal(one, many)
            assert np.array_equal(np.signbit(one), np.signbit(many))
