"""Tests of lasercal.calib.laser: plane fit, refusals, leave-one-out, images end to end."""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import cv2
import numpy as np
import pytest

from lasercal.calib.board import detect_board
from lasercal.calib.laser import (
    LaserCalibConfig,
    StripeImage,
    StripeObservation,
    calibrate_laser,
    calibrate_laser_observations,
    check_plane_geometry,
    corners_clear_of_stripe,
    fit_laser_plane,
    stripe_board_poses,
    stripe_points_on_board,
)
from lasercal.camera import Camera
from lasercal.errors import DegenerateGeometryError, InputImageError, LasercalWarning
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard
from lasercal.sensing.stripe import detect_stripe
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser

BOARD = Checkerboard()
CAM = Camera(K=np.array([[600.0, 0, 322.0], [0, 600.0, 238.0], [0, 0, 1]]),
             dist=[-0.2, 0.05, 0, 0, 0], width=640, height=480)


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(a @ b))))))


def stripe_line_uv(camera: Camera, plane: LaserPlane, T: np.ndarray, board: Checkerboard,
                   rng: np.random.Generator, noise_px: float) -> np.ndarray:
    """Centres of the board/sheet line at integer columns (analytic projection), with row noise."""
    b, c = T[:3, 2], T[:3, 2] @ T[:3, 3]
    d = np.cross(plane.n, b)
    d /= np.linalg.norm(d)
    p0 = np.linalg.solve(np.stack([plane.n, b, d]), [plane.k, c, 0.0])
    p = p0 + np.linspace(-1.5, 1.5, 15000)[:, None] * d
    q = (p - T[:3, 3]) @ T[:3, :3]
    x0, x1, y0, y1 = board.extent_board()
    p = p[(q[:, 0] > x0) & (q[:, 0] < x1) & (q[:, 1] > y0) & (q[:, 1] < y1)]
    uv = camera.project(p)
    uv = uv[np.argsort(uv[:, 0])]
    cols = np.arange(np.ceil(uv[0, 0]), np.floor(uv[-1, 0]) + 1)
    rows = np.interp(cols, uv[:, 0], uv[:, 1])
    return np.column_stack([cols, rows + rng.normal(0, noise_px, len(cols))])


def synthetic_observations(plane: LaserPlane, seed: int, *, n_poses: int = 8,
                           noise_px: float = 0.1, camera: Camera = CAM,
                           depth_range_m: tuple[float, float] = (0.35, 0.75)):
    rng = np.random.default_rng(seed)
    Ts = stripe_board_poses(camera, plane, BOARD, n_poses=n_poses, depth_range_m=depth_range_m,
                            rng=rng)
    obs = []
    for i, T in enumerate(Ts):
        X = BOARD.corners_board() @ T[:3, :3].T + T[:3, 3]
        corners = camera.project(X) + rng.normal(0, noise_px, (len(X), 2))
        obs.append(StripeObservation(f"pose{i}", corners,
                                     stripe_line_uv(camera, plane, T, BOARD, rng, noise_px)))
    return obs, Ts


# ---- building blocks ------------------------------------------------------------------------


def test_stripe_points_lie_on_board_and_plane():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, Ts = synthetic_observations(truth, seed=1, noise_px=0.0)
    pts = stripe_points_on_board(obs[2].stripe_uv, CAM, BOARD, Ts[2])
    # noiseless centres (rows interpolated between 0.2 mm samples of the slightly curved image
    # of the line: ~1e-9 m) back-project onto the sheet, and exactly onto the board plane
    assert len(pts.p_cam) > 50
    assert np.max(np.abs(truth.signed_distance(pts.p_cam))) < 1e-7
    assert np.max(np.abs((pts.p_cam - Ts[2][:3, 3]) @ Ts[2][:3, 2])) < 1e-9
    # kept centres are on white squares only (default white_only)
    q = (pts.p_cam - Ts[2][:3, 3]) @ Ts[2][:3, :3]
    albedo = BOARD.albedo_at(q[:, :2])
    assert np.all(albedo == BOARD.white)


def test_fit_laser_plane_rejects_outliers_and_recovers_rolled_plane():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(7.0), 0.05, roll=np.deg2rad(4.0))
    rng = np.random.default_rng(3)
    z = np.repeat([0.35, 0.5, 0.65, 0.8], 200)
    x = rng.uniform(-0.12, 0.12, z.size)
    y = (truth.k - truth.n[0] * x - truth.n[2] * z) / truth.n[1]
    p = np.column_stack([x, y, z]) + rng.normal(0, 1e-4, (z.size, 3))
    bad = rng.random(z.size) < 0.15
    p[bad, 1] += rng.uniform(0.005, 0.05, bad.sum())  # reflections off the board's edge
    fit = fit_laser_plane(p, np.repeat(np.arange(4), 200), rng=0)
    assert not np.any(fit.inlier & bad)
    # 680 inliers with 0.1 mm noise over a 0.45 m x 0.24 m patch: normal ~1e-3 deg (3 sigma bound)
    assert angle_deg(fit.plane.n, truth.n) < 0.005
    assert abs(fit.plane.baseline - 0.05) < 2e-5
    assert abs(np.rad2deg(fit.plane.roll) - 4.0) < 0.005


def test_degenerate_points_on_one_line_are_refused():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.1, 0.1, 300)
    p = np.column_stack([x, np.full(300, 0.1), np.full(300, 0.5)]) + rng.normal(0, 1e-4, (300, 3))
    with pytest.raises(DegenerateGeometryError, match="one 3-D line.*different distances"):
        fit_laser_plane(p, np.repeat([0, 1, 2], 100), rng=0)


def test_parallel_boards_at_different_depths_are_fine_but_narrow_depth_warns():
    rng = np.random.default_rng(1)
    z = np.repeat([0.5, 0.52, 0.54], 100)
    x = rng.uniform(-0.1, 0.1, 300)
    p = np.column_stack([x, 0.06 + z * np.tan(np.deg2rad(5.0)), z])
    with pytest.warns(LasercalWarning, match="only 40 mm of depth"):
        spread = check_plane_geometry(p, np.repeat([0, 1, 2], 100))
    assert spread[1] > 5e-3


# ---- the whole calibration on analytic data -------------------------------------------------


@pytest.mark.parametrize(("tilt_deg", "roll_deg"), [(5.0, 0.0), (0.0, 0.0), (6.0, 3.0)])
def test_calibrate_observations_recovers_plane(tilt_deg, roll_deg):
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(tilt_deg), 0.06, np.deg2rad(roll_deg))
    obs, _ = synthetic_observations(truth, seed=4)
    cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0)
    q = cal.quality
    # 0.1 px noise, 8 poses: a Monte Carlo of this geometry gives ~0.004 deg and ~0.02 mm (1 sigma)
    assert angle_deg(cal.plane.n, truth.n) < 0.02
    assert abs(cal.plane.baseline - 0.06) < 1e-4
    assert abs(q["roll_deg"] - roll_deg) < 0.02
    assert q["n_poses"] == 8 and len(q["per_pose"]) == 8
    # every residual is pixel noise: RMS near 0.1 px, leave-one-out miss barely larger
    assert 0.07 < q["rms_px"] < 0.13
    assert q["loo_miss_px"] < 0.15
    assert q["orientation"] == "horizontal"
    assert q["std"]["normal_deg"] > 0 and np.all(np.isfinite(cal.cov))
    assert json.loads(json.dumps(q))["n_poses"] == 8  # the rig file and the CLI take it as is


@pytest.mark.slow
def test_reported_sigmas_are_honest_over_seeds():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    z = []
    for seed in range(8):
        obs, _ = synthetic_observations(truth, seed=100 + seed, n_poses=6)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LasercalWarning)
            cal = calibrate_laser_observations(obs, CAM, BOARD, rng=seed)
        s = np.sqrt(np.diag(cal.cov))
        z.append([(cal.plane.tilt - truth.tilt) / s[0], (cal.plane.baseline - 0.06) / s[1],
                  angle_deg(cal.plane.n, truth.n) / cal.quality["std"]["normal_deg"]])
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    # 8 seeds: the RMS of 8 unit normals lies in 0.5..1.6 with 99% probability
    assert np.all(rms > 0.5) and np.all(rms < 1.6), rms


def test_intrinsics_covariance_is_propagated():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, _ = synthetic_observations(truth, seed=9, n_poses=6)
    cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0, intrinsics_cov=[[1.0]],
                                       intrinsics_names=["cy"])
    q = cal.quality
    # a principal-point row error moves alpha almost one for one: 1 px / 600 px = 0.095 deg
    assert 0.07 < q["std"]["tilt_deg"] < 0.12
    assert q["std_given_camera"]["tilt_deg"] < 0.01 and q["std"]["includes_intrinsics"]
    with pytest.raises(ValueError, match="unknown parameter 'q1'"):
        calibrate_laser_observations(obs, CAM, BOARD, rng=0, intrinsics_cov=[[1.0]],
                                     intrinsics_names=["q1"])


def test_bent_board_shows_in_leave_one_out_and_warns():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, _ = synthetic_observations(truth, seed=5)
    # pose 3's stripe 1 px off (about 1 mm at 0.5 m: a bent board): within a 3 mm RANSAC
    # tolerance it stays in, and leave-one-out predicts its stripe from the others 1 px off
    obs[3] = replace(obs[3], stripe_uv=obs[3].stripe_uv + np.array([0.0, 1.0]))
    with pytest.warns(LasercalWarning, match="pose3: leave-one-out miss"):
        cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0,
                                           config=LaserCalibConfig(inlier_tol_m=3e-3))
    miss = [p["loo_miss_px"] for p in cal.quality["per_pose"]]
    assert int(np.argmax(miss)) == 3 and miss[3] > 0.8
    assert any("pose3: leave-one-out miss" in w for w in cal.quality["warnings"])
    # with the default 0.5 mm tolerance the pose is dropped as off the others' plane
    obs[3] = replace(obs[3], stripe_uv=obs[3].stripe_uv + np.array([0.0, 2.0]))
    with pytest.warns(LasercalWarning, match=r"pose3: stripe \d\.\d mm off the plane"):
        cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0)
    assert cal.n_poses_used == 7 and cal.skipped[0][0] == "pose3"


def test_narrow_depth_range_warning_reaches_quality():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, _ = synthetic_observations(truth, seed=12, n_poses=5, depth_range_m=(0.50, 0.55))
    with pytest.warns(LasercalWarning, match="cover only"):
        cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0)
    assert any("cover only" in w for w in cal.quality["warnings"])


def test_bad_poses_are_skipped_and_too_few_is_an_error():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, _ = synthetic_observations(truth, seed=6, n_poses=5)
    obs[0] = replace(obs[0], corners_uv=None)
    obs[1] = replace(obs[1], stripe_uv=np.array([[5.0, 5.0], [6.0, 5.0]]))
    obs[2] = replace(obs[2], corners_uv=obs[2].corners_uv + np.random.default_rng(0).normal(
        0, 3.0, obs[2].corners_uv.shape))
    with pytest.warns(LasercalWarning) as rec:
        with pytest.raises(InputImageError, match="only 2 usable stripe poses of 5"):
            calibrate_laser_observations(obs, CAM, BOARD, rng=0)
    text = " ".join(str(w.message) for w in rec)
    assert "pose0: board not found" in text
    assert "pose1: stripe misses the board" in text
    assert "pose2: board pose rejected" in text


# ---- rendered images ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rendered():
    """Six rendered on/off pairs (fast mode: the tests' time budget), the paper's laser."""
    cam = Camera.ideal(640, 480, f=600.0)
    spec = paper_laser()
    renderer = Renderer(cam, config=DEFAULT_RENDER.fast())
    Ts = stripe_board_poses(cam, spec.plane, BOARD, n_poses=6, rng=11)
    on = [renderer.board_view(spec, BOARD, T, rng=i).image for i, T in enumerate(Ts)]
    off = [renderer.board_view(spec.off(), BOARD, T, rng=50 + i).image for i, T in enumerate(Ts)]
    return cam, spec, on, off


def test_calibrate_laser_from_rendered_twins_and_files(rendered, tmp_path):
    cam, spec, on, off = rendered
    for i in range(len(on)):
        cv2.imwrite(str(tmp_path / f"p{i}_on.png"), on[i][:, :, ::-1])
        cv2.imwrite(str(tmp_path / f"p{i}_off.png"), off[i][:, :, ::-1])
    cv2.imwrite(str(tmp_path / "lonely_on.png"), on[0][:, :, ::-1])
    cv2.imwrite(str(tmp_path / "blank_on.png"), np.full((480, 640, 3), 90, np.uint8))
    cv2.imwrite(str(tmp_path / "blank_off.png"), np.full((480, 640, 3), 80, np.uint8))
    with pytest.warns(LasercalWarning) as rec:
        cal = calibrate_laser(tmp_path, cam, BOARD, rng=0)
    text = " ".join(str(w.message) for w in rec)
    assert "lonely_on.png: missing twin" in text
    assert "blank_on.png: board not found" in text
    assert cal.n_poses_used == 6 and len(cal.skipped) == 2
    # fast-mode renders (no super-sampling), 6 poses: well inside 0.05 deg and 0.3 mm
    assert angle_deg(cal.plane.n, spec.plane.n) < 0.05
    assert abs(cal.plane.baseline - 0.06) < 3e-4
    assert cal.quality["loo_miss_px"] < 0.5


def test_single_images_corners_unmoved_by_stripe_and_plane_recovered(rendered):
    cam, spec, on, off = rendered
    # noiseless twins: any corner difference is the stripe's doing
    renderer = Renderer(cam, config=DEFAULT_RENDER.fast().noiseless())
    T = stripe_board_poses(cam, spec.plane, BOARD, n_poses=1, depth_range_m=(0.5, 0.5),
                           rng=2)[0]
    img_on = renderer.board_view(spec, BOARD, T, rng=0).image
    img_off = renderer.board_view(spec.off(), BOARD, T, rng=0).image
    det = detect_stripe(img_on)
    off_det, on_det = detect_board(img_off, BOARD), detect_board(img_on, BOARD)
    clear = corners_clear_of_stripe(on_det.corners_uv, on_det.half_window_px, det.uv)
    moved = np.linalg.norm(on_det.corners_uv - off_det.corners_uv, axis=1)
    # the corners kept for the pose are where they are without the stripe; the dropped ones
    # include some the stripe really moves (so the mask is needed, not just cautious)
    assert 20 <= clear.sum() < len(clear)
    assert np.max(moved[clear]) < 0.05
    assert np.max(moved[~clear]) > 0.3
    cal = calibrate_laser([StripeImage(f"s{i}", im) for i, im in enumerate(on)], cam, BOARD,
                          rng=0)
    assert cal.n_poses_used == 6
    assert angle_deg(cal.plane.n, spec.plane.n) < 0.05


def test_green_vertical_stripe_is_detected_and_reported():
    cam = Camera.ideal(640, 480, f=600.0)
    # a vertical sheet 6 cm to the right of the camera, turned 8 deg toward the optical axis
    plane = LaserPlane(n=[np.cos(np.deg2rad(8.0)), 0.0, np.sin(np.deg2rad(8.0))],
                       k=0.06 * np.cos(np.deg2rad(8.0)))
    spec = replace(paper_laser(), plane=plane, origin_cam=np.array([0.06, 0.0, 0.0]),
                   direction_cam=np.array([0.0, 0.0, 1.0]), color_rgb=(0.05, 1.0, 0.1))
    board = Checkerboard(6, 9)  # portrait, so the vertical stripe crosses its rows
    renderer = Renderer(cam, config=DEFAULT_RENDER.fast())
    rng = np.random.default_rng(7)
    views = []
    for i, z in enumerate(np.linspace(0.5, 0.8, 5)):
        R = cv2.Rodrigues(np.deg2rad([rng.uniform(-20, 20), rng.uniform(-20, 20), 0.0]))[0]
        centre = np.array([0.06 - z * np.tan(np.deg2rad(8.0)), 0.0, z])  # on the sheet
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = centre - R @ np.array([2.5, 4.0, 0]) * board.square_m
        views.append(StripeImage(f"v{i}", renderer.board_view(spec, board, T, rng=i).image,
                                 renderer.board_view(spec.off(), board, T, rng=9 + i).image))
    cal = calibrate_laser(views, cam, board, rng=0)
    assert cal.quality["orientation"] == "vertical"
    assert angle_deg(cal.plane.n, plane.n) < 0.1
    assert abs(cal.plane.signed_distance([[0.06, 0.0, 0.0]])[0]) < 1e-3



def test_plots_draw_residuals_and_loo():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from lasercal.calib.known_distance import KnownDistanceData, fit_known_distances
    from lasercal.plots.laser import (
        plot_known_distance_residuals,
        plot_loo_miss,
        plot_stripe_residuals,
    )

    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, _ = synthetic_observations(truth, seed=8, n_poses=5)
    cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0)
    fig = Figure()
    ax1, ax2, ax3 = fig.subplots(1, 3)
    assert plot_stripe_residuals(ax1, cal) is ax1 and len(ax1.collections) == 5
    assert plot_loo_miss(ax2, cal) is ax2 and len(ax2.patches) == 5
    z = np.array([0.3, 0.5, 0.9, 1.4])
    fit = fit_known_distances(KnownDistanceData(uv=np.column_stack([z * 0 + 100, 120 + 20 / z]),
                                                z_m=z))
    assert plot_known_distance_residuals(ax3, fit) is ax3
    assert "known distances" in ax3.get_title()


@pytest.mark.slow
def test_accuracy_at_renderer_defaults_with_true_intrinsics():
    # the setup: 8 poses at 0.35-0.75 m, DEFAULT_RENDER (quality mode), true intrinsics.
    # Targets are medians over seeds (0.02 deg, 0.1 mm; benchmarks/bench_laser.py measures them);
    # one seed is allowed twice that: over 10 seeds the worst was 0.022 deg and 0.075 mm.
    cam = Camera.ideal(640, 480, f=600.0)
    spec = paper_laser()
    renderer = Renderer(cam)
    rng = np.random.default_rng(21)
    views = [StripeImage(f"p{i}", renderer.board_view(spec, BOARD, T, rng=rng).image,
                         renderer.board_view(spec.off(), BOARD, T, rng=rng).image)
             for i, T in enumerate(stripe_board_poses(cam, spec.plane, BOARD, rng=rng))]
    cal = calibrate_laser(views, cam, BOARD, rng=0)
    assert cal.n_poses_used == 8
    assert angle_deg(cal.plane.n, spec.plane.n) < 0.04
    assert abs(cal.plane.baseline - 0.06) < 2e-4
