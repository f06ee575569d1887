
import cv2
import numpy as np
import pytest

from lasercal.calib.board import (
    BoardConfig,
    alternative_board_sizes,
    board_extends,
    detect_board,
    to_gray,
)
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
    ours = detect_board(v.image, BOARD, config=BoardConfig(refine="subpix"))
    fixed = detect_board(v.image, BOARD, config=BoardConfig(subpix_half_px=11, refine="subpix"))
    assert ours is not None and fixed is not None
    assert ours.half_window_px.max() <= 4
    err_ours = _rms(ours.corners_uv, v.corners_uv_true)
    assert err_ours < 0.15
    assert _rms(fixed.corners_uv, v.corners_uv_true) > 3 * err_ours


def test_symmetry_refinement_beats_the_small_window(views):
    # Measured on these 4 renders (defaults: blur, shot noise, 8 bits; corners ~15 px apart):
    # 0.015 px RMS against 0.054 px for cornerSubPix alone in a 0.3-spacing half-window. The
    # margin: at most half of it, and below 0.03 px.
    ours = np.concatenate([detect_board(v.image, BOARD).corners_uv - v.corners_uv_true
                           for v in views])
    small = np.concatenate([detect_board(v.image, BOARD, config=BoardConfig(refine="subpix"))
                            .corners_uv - v.corners_uv_true for v in views])
    rms_ours, rms_small = (float(np.sqrt(np.mean(np.sum(e**2, axis=1)))) for e in (ours, small))
    assert rms_ours < 0.5 * rms_small
    assert rms_ours < 0.03


def _with_disk(image, centre, radius_px, value=255):
    out = image.copy()
    cv2.circle(out, tuple(int(round(c * 16)) for c in centre), int(radius_px * 16),
               (value, value, value), -1, lineType=cv2.LINE_AA, shift=4)
    return out


def test_a_disturbed_window_shrinks_or_falls_back_to_cornersubpix(views):
    v, i = views[0], 22  # an interior corner, ~15 px from its neighbours
    c = v.corners_uv_true[i]
    spacing = float(np.min(np.linalg.norm(v.corners_uv_true[[i - 1, i + 1, i - 9, i + 9]] - c,
                                          axis=1)))
    # a glint 0.55 spacings away: inside the full window (which it drags by ~0.2 px), outside
    # the half-size one, which then places the corner as well as on a clean board
    glint = _with_disk(v.image, c + 0.55 * spacing * np.array([0.9, 0.44]), 1.5)
    det = detect_board(glint, BOARD)
    assert det.symmetric[i] and det.half_window_px[i] < 0.55 * spacing - 1.5
    assert np.linalg.norm(det.corners_uv[i] - c) < 0.05
    assert np.delete(det.symmetric, i).all()
    # a blot on the corner itself: no window is symmetric, cornerSubPix's position is kept
    blot = _with_disk(v.image, c, 3.0)
    det = detect_board(blot, BOARD)
    small = detect_board(blot, BOARD, config=BoardConfig(refine="subpix"))
    assert not det.symmetric[i]
    assert np.array_equal(det.corners_uv[i], small.corners_uv[i])
    assert det.half_window_px[i] == small.half_window_px[i]


def test_no_board_gives_none_and_the_hint_finds_the_right_size(views):
    blank = np.full((240, 320), 128, np.uint8)
    assert detect_board(blank, BOARD) is None
    wrong = Checkerboard(10, 7, 0.025)  # squares counted instead of inner corners
    assert detect_board(views[0].image, wrong, config=BoardConfig(detector="classic")) is None
    # the board is found as 9x6 and as 6x9; the hint names it once, as wide as it was given
    assert alternative_board_sizes(views[0].image, wrong)[0] == (9, 6)
    assert (6, 9) not in alternative_board_sizes(views[0].image, wrong)
    assert alternative_board_sizes(views[0].image, Checkerboard(7, 10, 0.025))[0] == (6, 9)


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
    with pytest.raises(ValueError, match="refine"):
        BoardConfig(refine="saddle")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="symmetry_sigma_fraction"):
        BoardConfig(symmetry_sigma_fraction=0.8)
    assert BoardConfig().key() != BoardConfig(refine="subpix").key()  # caches told apart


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


def test_real_views_not_worse_with_the_symmetry_refinement():
    # OpenCV's sample views: corners 19-56 px apart, JPEG, the outer squares cut narrower on
    # two sides (their corners get the half-size window). Measured: RMS 0.157 px against 0.180
    # px with cornerSubPix alone, all 13 boards found either way.
    folder = DATA / "opencv_right"
    if not folder.is_dir():
        pytest.skip("../shared/data/opencv_right is absent")
    from lasercal.calib.intrinsics import IntrinsicsConfig, calibrate_intrinsics

    grays = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(folder.glob("*.jpg"))]
    rms = {}
    for refine in ("symmetry", "subpix"):
        dets = [detect_board(g, BOARD, config=BoardConfig(refine=refine)) for g in grays]
        assert all(d is not None for d in dets)
        res = calibrate_intrinsics([d.corners_uv for d in dets], BOARD, (640, 480),
                                   config=IntrinsicsConfig(cross_validate=False))
        assert len(res.view_names) == 13
        rms[refine] = res.rms_px
    assert rms["symmetry"] < rms["subpix"]


def _parts(corners):
    """A 9x6 detection and parts of it, as a board given short would be found."""
    g = corners.reshape(6, 9, 2)
    return [((9, 6), g), ((8, 6), g[:, :8]), ((8, 6), g[:, 1:]), ((7, 6), g[:, 1:8]),
            ((9, 5), g[:5]), ((7, 4), g[1:5, 1:8])]


def test_a_board_given_short_is_seen_to_go_on(views):
    for v in views:
        det = detect_board(v.image, BOARD)
        for (c, r), part in _parts(det.corners_uv):
            found = board_extends(v.image, part.reshape(-1, 2), Checkerboard(c, r, 0.025))
            assert found == (None if (c, r) == (9, 6) else (9, 6)), (c, r)


@pytest.mark.skipif(not (SHARED_DATA / "opencv_right").is_dir(), reason="needs ../shared")
def test_real_boards_are_not_seen_to_go_on_and_some_parts_are():
    # OpenCV's 13 photos of a 9x6 board: the whole board never (the background is no checker
    # pattern); its parts mostly, never as more than the board: measured 52 of the 65 parts
    # (past the board's last corner column, its squares are dim and curved: missed there)
    hits = 0
    for path in sorted((SHARED_DATA / "opencv_right").glob("*.jpg")):
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        det = detect_board(gray, BOARD)
        for (c, r), part in _parts(det.corners_uv):
            found = board_extends(gray, part.reshape(-1, 2), Checkerboard(c, r, 0.025))
            if (c, r) == (9, 6):
                assert found is None, path.name
            else:
                assert found is None or (found[0] <= 9 and found[1] <= 6), path.name
                hits += found is not None
    assert hits >= 45
