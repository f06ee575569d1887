import numpy as np
import pytest

from lasercal.camera import Camera
from lasercal.errors import InputImageError
from lasercal.frames import Mount, T_world_robot
from lasercal.nav.target import TargetConfig, detect_target
from lasercal.scene import Target, World

CAM = Camera.ideal(320, 240, 300.0)
MOUNT = Mount(height_m=0.25)


def rendered(world, pose=(0.0, 0.0, 0.0), power=60.0):
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser

    T = T_world_robot(*pose) @ MOUNT.T_robot_cam
    return Renderer(CAM, config=DEFAULT_RENDER.fast()).world_view(
        paper_laser(power=power), world, T, rng=3).image


@pytest.mark.parametrize("x, y", [(2.0, 0.3), (1.2, -0.2)])
def test_target_on_the_floor_from_a_rendered_view(x, y):
    # At 1.2 m the laser sheet (5 deg down from 0.19 m) crosses the post 0.09 m above its foot:
    # without the vertical closing the blob splits and the foot lands ~0.6 m too far.
    det = detect_target(rendered(World(target=Target((x, y)))), CAM, mount=MOUNT)
    assert det is not None and det.foot_visible
    # Range error from one pixel at the foot: z^2 / (f h) = 4 / 75 = 5 cm at 2 m; allow 2 px.
    tol = 2 * x * x / (300.0 * 0.25)
    assert np.hypot(det.position_robot[0] - x, det.position_robot[1] - y) < tol
    assert det.bearing_rad == pytest.approx(np.arctan2(y, x), abs=np.deg2rad(1.0))


def test_laser_alone_is_not_a_target_and_foot_out_of_view_gives_no_position():
    assert detect_target(rendered(World()), CAM, mount=MOUNT) is None
    red = np.zeros((240, 320, 3), np.uint8)
    red[100:140, 100:200] = (255, 40, 30)         # a saturated red laser blob
    assert detect_target(red, CAM, mount=MOUNT) is None
    # 0.5 m ahead the foot is below the image (visible floor starts at 0.25 / tan(21.8) = 0.62 m)
    det = detect_target(rendered(World(target=Target((0.5, 0.0)))), CAM, mount=MOUNT)
    assert det is not None and not det.foot_visible and det.position_robot is None


def test_colour_and_size_are_configurable():
    img = np.zeros((240, 320, 3), np.uint8)
    img[50:60, 50:56] = (30, 40, 200)              # a small blue marker, 60 px
    blue = TargetConfig(hue_range=(100, 130), min_area_px=50)
    assert detect_target(img, CAM, mount=MOUNT) is None
    assert detect_target(img, CAM, mount=MOUNT, config=blue).area_px == 60
    assert detect_target(img, CAM, mount=MOUNT, config=TargetConfig(
        hue_range=(100, 130), min_area_px=61)) is None


def test_refusals():
    with pytest.raises(InputImageError, match="does not match"):
        detect_target(np.zeros((10, 10, 3), np.uint8), CAM)
    with pytest.raises(InputImageError, match="uint8"):
        detect_target(np.zeros((240, 320)), CAM)
    with pytest.raises(ValueError, match="hue_range"):
        TargetConfig(hue_range=(0, 200))


@pytest.mark.parametrize("seed", range(3))
def test_components_of_the_mask_box_are_those_of_the_whole_mask(seed):
    # detect_target labels only the mask's bounding box: the same labels, stats and centroids
    import cv2

    from lasercal.nav.target import _centroid, _components

    rng = np.random.default_rng(seed)
    for _ in range(50):
        mask = np.zeros((int(rng.integers(20, 300)), int(rng.integers(20, 300))), np.uint8)
        for _ in range(int(rng.integers(1, 6))):
            v0, u0 = rng.integers(0, mask.shape[0]), rng.integers(0, mask.shape[1])
            mask[v0:v0 + rng.integers(1, 80), u0:u0 + rng.integers(1, 80)] = 255
        mask &= (rng.random(mask.shape) < 0.9).astype(np.uint8) * 255
        n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        n_b, labels_b, stats_b, centroids_b, u0, v0 = _components(mask)
        assert n_b == (n if n > 1 else 0)
        if n <= 1:
            continue
        h, w = labels_b.shape
        assert np.array_equal(labels[v0:v0 + h, u0:u0 + w], labels_b)
        assert np.array_equal(stats[1:, :2], stats_b[1:, :2] + (u0, v0))
        assert np.array_equal(stats[1:, 2:], stats_b[1:, 2:])
        for k in range(1, n):
            assert _centroid(centroids_b[k], int(stats_b[k, 4]), u0, v0) == tuple(centroids[k])
