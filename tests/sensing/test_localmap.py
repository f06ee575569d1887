import numpy as np
import pytest

from lasercal.camera import Camera
from lasercal.errors import LasercalError
from lasercal.frames import Mount
from lasercal.laser_plane import LaserPlane
from lasercal.rig import Rig
from lasercal.sensing.localmap import LocalMapConfig, LocalMapper, frame_map, free_range
from lasercal.sensing.triangulate import Triangulator

F, TILT, D, H = 600.0, np.deg2rad(5.0), 0.06, 0.25


def _rig(mount=None):
    return Rig(camera=Camera.ideal(640, 480, F), laser=LaserPlane.from_tilt_baseline(TILT, D),
               mount=Mount(height_m=H) if mount is None else mount)


def _stripe(boxes, *, drop_cols=()):
    """Stripe pixels of a level rig looking at the floor and box fronts (x0, y_right, y_left).

    For column u the sheet point at depth z is (x~ z, d + z tan a, z) in C, i.e. robot
    (z, -x~ z, h - d - z tan a): the stripe is on the nearest box front the column crosses, else
    on the floor at z_f = (h - d) / tan a.
    """
    u = np.arange(640.0)
    xt = (u - 319.5) / F
    z = np.full(640, (H - D) / np.tan(TILT))
    for x0, y_r, y_l in boxes:
        y = -xt * x0
        on = (y >= y_r) & (y <= y_l) & (x0 < z)
        z = np.where(on, x0, z)
    v = 239.5 + F * (D + z * np.tan(TILT)) / z
    keep = ~np.isin(np.arange(640), drop_cols)
    return np.column_stack([u, v])[keep]


def _map(boxes, rig=None, **kw):
    rig = _rig() if rig is None else rig
    uv = _stripe(boxes, **kw)
    tri = Triangulator(rig)(uv, sigma_px=0.1)
    return frame_map(tri, uv, rig), uv


def test_free_range_level_camera_formula():
    assert free_range(_rig()) == pytest.approx((H - D) / np.tan(TILT), rel=1e-12)


def test_free_range_pitched_camera_by_brute_force():
    mount = Mount(height_m=0.3, x_m=0.1, pitch_rad=np.deg2rad(8.0))
    rig = _rig(mount)
    # brute force: march along the optical axis's vertical plane at floor level, find the sheet
    T = mount.T_robot_cam
    c = T[:3, 3]
    axis = T[:3, 2] / np.linalg.norm(T[:2, 2])
    xs = np.linspace(0.0, 10.0, 200001)
    pts_r = np.column_stack([c[0] + xs * axis[0], c[1] + xs * axis[1], np.zeros_like(xs)])
    pts_c = (pts_r - c) @ T[:3, :3]
    i = np.argmin(np.abs(rig.laser.signed_distance(pts_c)))
    # grid step 5e-5 m
    assert free_range(rig) == pytest.approx(np.hypot(*pts_r[i, :2]), abs=1e-4)


def test_two_boxes_give_two_obstacles_with_extents():
    fm, _ = _map([(1.0, -0.30, -0.05), (0.7, 0.10, 0.25)])
    assert len(fm.obstacles) == 2
    left, right = fm.obstacles                        # sorted left to right
    # lateral quantisation: one column spans x0 / f = 1.7 mm at 1 m; range is exact (no noise)
    assert left.left_m == pytest.approx(0.25, abs=2e-3)
    assert left.right_m == pytest.approx(0.10, abs=2e-3)
    assert left.near_m == pytest.approx(0.7, abs=1e-6)
    assert right.left_m == pytest.approx(-0.05, abs=2e-3)
    assert right.right_m == pytest.approx(-0.30, abs=2e-3)
    assert right.near_m == pytest.approx(1.0, abs=1e-6)
    assert right.width_m == pytest.approx(right.left_m - right.right_m)
    assert not any(o.left_cut or o.right_cut for o in fm.obstacles)
    n_obst = int(fm.scan_obstacle.sum())
    assert n_obst == left.n_points + right.n_points
    assert fm.scan_hit.all() and fm.no_return.size == 0
    assert fm.scan_floor.sum() == 640 - n_obst
    xt = (fm.scan_index[fm.scan_floor] - 319.5) / F       # floor at x = z_f, y = -x~ z_f
    z_f = (H - D) / np.tan(TILT)
    np.testing.assert_allclose(fm.scan_range_m[fm.scan_floor], z_f * np.hypot(1, xt), rtol=1e-9)


def test_depth_jump_splits_touching_boxes():
    fm, _ = _map([(1.2, -0.2, 0.0), (0.8, 0.0, 0.2)])
    assert len(fm.obstacles) == 2
    assert [round(o.near_m, 6) for o in fm.obstacles] == [0.8, 1.2]


def test_edge_cut_flags():
    fm, _ = _map([(0.6, 0.0, 5.0), (0.9, -5.0, -0.3)])   # both run out of the image
    left, right = fm.obstacles
    assert left.left_cut and not left.right_cut
    assert right.right_cut and not right.left_cut


def test_columns_without_return_and_bearings():
    drop = np.arange(300, 340)
    fm, uv = _map([], drop_cols=drop)
    np.testing.assert_array_equal(fm.no_return, drop)
    assert np.isinf(fm.scan_range_m[drop]).all()
    assert not fm.obstacles
    # bearings: left positive; the floor point of column u is at robot y = -x~ z_f, x = z_f
    xt = (np.arange(640) - 319.5) / F
    # the floor line is sampled every 1 cm and interpolated: 1e-6 rad is 6e-4 px of bearing
    np.testing.assert_allclose(fm.scan_bearing_rad, np.arctan2(-xt, 1.0), atol=1e-6)


def test_far_points_dropped_and_floor_not_obstacle():
    rig = _rig()
    uv = _stripe([(1.0, -0.1, 0.1)])
    tri = Triangulator(rig)(uv, sigma_px=0.1)
    fm = LocalMapper(rig, config=LocalMapConfig(max_range_m=1.5))(tri)
    assert len(fm.obstacles) == 1
    assert fm.scan_hit.sum() == fm.obstacles[0].n_points      # floor at 2.17 m is beyond 1.5 m
    assert len(fm.points_robot) == fm.obstacles[0].n_points


def test_empty_frame_is_empty_map():
    rig = _rig()
    tri = Triangulator(rig)(np.zeros((0, 2)))
    fm = frame_map(tri, tri.uv, rig)
    assert fm.obstacles == () and not fm.scan_hit.any() and fm.points_robot.shape == (0, 3)
    assert fm.scan_range_m.shape == (640,)


def test_refusals():
    cam_only = Rig(camera=Camera.ideal(640, 480, F))
    rig = _rig()
    tri = Triangulator(rig)(np.zeros((0, 2)))
    with pytest.raises(LasercalError, match="no laser plane"):
        frame_map(tri, tri.uv, cam_only)
    with pytest.raises(ValueError, match="uv"):
        frame_map(tri, np.zeros((3, 2)), rig)
    with pytest.raises(ValueError, match="max_range_m"):
        LocalMapConfig(max_range_m=0.0)


def test_noisy_far_wall_stays_one_obstacle_and_spikes_dropped():
    rig = _rig()
    rng = np.random.default_rng(9)
    uv = _stripe([(1.9, -5.0, 5.0)])                      # a wall across the view at 1.9 m
    sigma_v = 0.2                                         # speckle-like centre noise, pixels
    uv[:, 1] += rng.normal(0, sigma_v, len(uv))
    uv[100, 1] += 3.0                                     # one wild outlier (a spike)
    tri = Triangulator(rig)(uv, sigma_px=sigma_v)
    fm = LocalMapper(rig)(tri)
    # depth noise z^2 0.2 / (f d) = 2 cm at 1.9 m: without the sigma allowance the profile
    # splits at 5 cm + 3 % jumps a few times; the spike (~0.5 m off) must not cut the wall
    assert len(fm.obstacles) == 1
    o = fm.obstacles[0]
    assert o.n_points == 639 and o.left_cut and o.right_cut
    assert o.near_m == pytest.approx(1.9, abs=0.1)        # the minimum of 639 noisy ranges


def test_gap_between_walls_splits_even_without_missing_columns():
    # two boxes at the same range 1 m, 20 cm apart: the floor shows between them
    fm, _ = _map([(1.0, -0.40, -0.10), (1.0, 0.10, 0.40)])
    assert len(fm.obstacles) == 2
    gap = fm.obstacles[1].left_m, fm.obstacles[0].right_m
    assert gap[1] - gap[0] == pytest.approx(0.20, abs=4e-3)
