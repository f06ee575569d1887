
import cv2
import numpy as np
import pytest

from lasercal.calib.board import BoardConfig, alternative_board_sizes, detect_board, to_gray
from lasercal.camera import Camera
from lasercal.scene import Checkerboard
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER
from tests._paths import SHARED_DATA

DATA = SHARED_DATA
BOARD = Checkerboard(9, 6, 0.025)
CAM = Camera.ideal(320, 240, 300.0, dist=[-0.1, 0.02, 0, 0, 0])


def board_pose(camera, board, *, tilt_deg=(0.0, 0.0), spin_deg=0.0, z=0.45, centre=(0.5, 0.5)):
    """T_cam_board with the board centre on the ray through ``centre`` (fraction of the image)."""
    R = (cv2.Rodrigues(np.radians([tilt_deg[0], tilt_deg[1], 0.0]))[0]
         @ cv2.Rodrigues(np.radians([0.0, 0.0, spin_deg]))[0])
    uv = np.array([centre[0] * camera.width, centre[1] * camera.height])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = camera.rays([uv])[0] * z - R @ board.corners_board().mean(axis=0)
    return T


#: (tilt about x, tilt about y, spin, z, centre) of the views the tests render
POSES = [((25, 0), 0, 0.45, (0.5, 0.5)), ((0, 30), 10, 0.5, (0.45, 0.5)),
         ((-20, 15), -15, 0.5, (0.55, 0.45)), ((15, -25), 180, 0.45, (0.5, 0.55)),
         ((20, 15), 5, 0.45, (0.5, 0.5)), ((-25, -20), -8, 0.5, (0.5, 0.5)),
         ((10, 35), 12, 0.5, (0.5, 0.5)), ((-35, 5), 175, 0.5, (0.5, 0.5))]


def render_views(n, *, camera=CAM, board=BOARD, rng=0):
    """Rendered views (renderer defaults) at the first ``n`` of POSES."""
    renderer = Renderer(camera, config=DEFAULT_RENDER)
    rng = np.random.default_rng(rng)
    return [renderer.board_view(None, board, board_pose(camera, board, tilt_deg=t, spin_deg=s,
                                                        z=z, centre=c), rng=rng)
            for t, s, z, c in POSES[:n]]


@pytest.fixture(scope="module")
def views():
    return render_views(4)


def _rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def test_corners_match_truth_in_board_order(views):
    # view 3 is spun by 180 degrees: OpenCV may list its corners from either end; ours follow
    # corners_board(). Renderer docs: OpenCV lands ~0.05 px RMS from the truth at 6x6 sampling;
    # 0.15 px leaves room for blur and noise, a reversed order would be ~100 px off.
    for v in views:
        det = detect_board(v.image, BOARD)
        assert det is not None and det.method == "classic"
        assert _rms(det.corners_uv, v.corners_uv_true) < 0.15


def test_sector_detector_gives_the_same_order(views):
    for v in views[:2]:
        det = detect_board(v.image, BOARD, config=BoardConfig(detector="sb"))
        assert det is not None and det.method == "sb"
        # the sector-based detector's own accuracy is a few tenths of a pixel; order errors are
        # tens of pixels
        assert _rms(det.corners_uv, v.corners_uv_true) < 1.0


def test_window_from_spacing_beats_opencv_11x11_on_a_small_board():
    # A far board: corners ~11 px apart. An 11 px half-window reaches the neighbouring corners
    # and drags them; a quarter of the spacing does not.
    cam = Camera.ideal(320, 240, 300.0)
    T = board_pose(cam, BOARD, tilt_deg=(20, 10), z=0.7)
    v = Renderer(cam).board_view(None, BOARD, T, rng=1)
    ours = detect_board(v.image, BOARD)
    fixed = detect_board(v.image, BOARD, config=BoardConfig(subpix_half_px=11))
    assert ours is not None and fixed is not None
    assert ours.half_window_px.max() <= 4
    err_ours = _rms(ours.corners_uv, v.corners_uv_true)
    assert err_ours < 0.15
    assert _rms(fixed.corners_uv, v.corners_uv_true) > 3 * err_ours


def test_no_board_gives_none_and_the_hint_finds_the_right_size(views):
    blank = np.full((240, 320), 128, np.uint8)
    assert detect_board(blank, BOARD) is None
    wrong = Checkerboard(10, 7, 0.025)  # squares counted instead of inner corners
    assert detect_board(views[0].image, wrong, config=BoardConfig(detector="classic")) is None
    assert (9, 6) in alternative_board_sizes(views[0].image, wrong)


def test_to_gray_accepts_gray_colour_and_refuses_non_images():
    rgb = np.zeros((20, 30, 3), np.uint8)
    rgb[..., 0] = 255
    assert to_gray(rgb).shape == (20, 30)
    assert to_gray(rgb)[0, 0] == 76  # ITU-R 601 red weight 0.299
    assert to_gray(np.full((20, 30), 1000, np.uint16))[0, 0] == 3
    with pytest.raises(ValueError, match="image"):
        to_gray(np.zeros(10))


def test_config_refuses_bad_values():
    with pytest.raises(ValueError, match="detector"):
        BoardConfig(detector="fast")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="subpix_fraction"):
        BoardConfig(subpix_fraction=0.9)


def test_real_views_all_detected_in_a_consistent_order():
    folder = DATA / "opencv_right"
    if not folder.is_dir():
        pytest.skip("../shared/data/opencv_right is absent")
    for path in sorted(folder.glob("*.jpg")):
        det = detect_board(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), BOARD)
        assert det is not None, path.name
        g = det.corners_uv.reshape(6, 9, 2)
        x_dir, y_dir = g[:, -1].mean(0) - g[:, 0].mean(0), g[-1].mean(0) - g[0].mean(0)
        # printed side towards the camera: x then y turn clockwise in the image (v down)
        assert x_dir[0] * y_dir[1] - x_dir[1] * y_dir[0] > 0, path.name
