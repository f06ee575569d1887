"""The laser-plane calibration from board stripes with a fisheye camera (cv2.fisheye's model)."""

from __future__ import annotations


import numpy as np
import pytest

from lasercal.calib.fisheye import FISHEYE_PARAM_NAMES
from lasercal.calib.laser import StripeImage, calibrate_laser, calibrate_laser_observations
from lasercal.calib.stripe_points import board_pose_from_corners, stripe_board_poses
from lasercal.camera import Camera
from lasercal.errors import ConfigError, DegenerateGeometryError
from lasercal.laser_plane import LaserPlane
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser
from lasercal.sim.stripe_observations import synthetic_stripe_observations
from tests.calib.synthetic_stripes import BOARD, angle_deg, sigma_rms_over_seeds

# a wide-angle webcam: f = 300 px on VGA sees 120 degrees across
FISH = Camera(K=[[300.0, 0, 322.0], [0, 301.0, 238.0], [0, 0, 1]],
              dist=[0.05, -0.02, 0.01, -0.003], lens_model="fisheye")
# half the pinhole tests' depths (0.35-0.75 m at f = 600 px): the board's squares cover as many
# pixels, 20-40 px
DEPTHS = (0.18, 0.36)
TRUTH = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)


def _observations(seed, n_poses=6):
    return synthetic_stripe_observations(FISH, TRUTH, BOARD, n_poses=n_poses, noise_px=0.1,
                                         depth_range_m=DEPTHS, rng=seed)


def test_board_pose_from_exact_fisheye_corners():
    T = stripe_board_poses(FISH, TRUTH, BOARD, n_poses=1, depth_range_m=(0.3, 0.3), rng=3)[0]
    corners = FISH.project(BOARD.corners_board() @ T[:3, :3].T + T[:3, 3])
    pose = board_pose_from_corners(corners, FISH, BOARD)
    # exact corners: the pose to numerical precision (OpenCV's pinhole PnP with these four
    # coefficients read as k1, k2, p1, p2 is millimetres off)
    assert np.allclose(pose.T_cam_board, T, atol=1e-8) and pose.reproj_rms_px < 1e-6


def test_fisheye_corners_beyond_90_degrees_are_refused():
    cam = Camera.ideal(640, 480, 100.0, lens_model="fisheye")  # 90 degrees at 157 px
    u, v = np.meshgrid(np.linspace(20, 620, 9), np.linspace(20, 460, 6))
    with pytest.raises(DegenerateGeometryError, match="have no ray"):
        board_pose_from_corners(np.column_stack([u.ravel(), v.ravel()]), cam, BOARD)


def test_calibrate_fisheye_observations_recovers_plane():
    obs, _ = _observations(seed=4, n_poses=8)
    cal = calibrate_laser_observations(obs, FISH, BOARD, rng=0)
    q = cal.quality
    # the pinhole test's bounds (0.1 px noise, 8 poses); here 1 sigma is ~0.007 deg, 0.03 mm
    assert angle_deg(cal.plane.n, TRUTH.n) < 0.02
    assert abs(cal.plane.baseline - 0.06) < 1e-4
    assert abs(q.roll_deg) < 0.02
    assert q.n_poses == 8 and cal.skipped == []
    # residuals in the undistorted image, where off-axis pixels are stretched: a little over
    # the 0.1 px noise
    assert 0.07 < q.rms_px < 0.15 and q.loo_miss_px < 0.17


@pytest.mark.slow
def test_fisheye_sigmas_are_honest_over_seeds():
    rms = sigma_rms_over_seeds(lambda seed: _observations(seed=seed)[0], FISH, TRUTH)
    # 8 seeds: the RMS of 8 unit normals lies in 0.5..1.6 with 99% probability
    assert np.all(rms > 0.5) and np.all(rms < 1.6), rms


def test_fisheye_intrinsics_covariance_is_propagated():
    obs, _ = _observations(seed=9)
    cal = calibrate_laser_observations(obs, FISH, BOARD, rng=0, intrinsics_cov=[[1.0]],
                                       intrinsics_names=["cy"])
    # a principal-point row error moves alpha almost one for one: 1 px / 301 px = 0.19 deg
    assert 0.15 < cal.quality.std.tilt_deg < 0.23
    assert cal.quality.std_given_camera.tilt_deg < 0.02
    # the fisheye's own names: k1..k4 are its four coefficients, each one moves the plane
    cov = np.diag([1.0, 1.0, 1.0, 1.0, 1e-4, 1e-4, 1e-4, 1e-4])
    full = calibrate_laser_observations(obs, FISH, BOARD, rng=0, intrinsics_cov=cov,
                                        intrinsics_names=FISHEYE_PARAM_NAMES)
    assert full.quality.std.tilt_deg > cal.quality.std.tilt_deg
    for k in ("k1", "k2", "k3", "k4"):
        one = calibrate_laser_observations(obs, FISH, BOARD, rng=0, intrinsics_cov=[[1e-4]],
                                           intrinsics_names=[k])
        assert one.quality.std.baseline_m > one.quality.std_given_camera.baseline_m, k
    with pytest.raises(ConfigError, match="unknown parameter 'p1' of a fisheye lens"):
        calibrate_laser_observations(obs, FISH, BOARD, rng=0, intrinsics_cov=[[1.0]],
                                     intrinsics_names=["p1"])


@pytest.fixture(scope="module")
def rendered():
    """Six rendered fisheye on/off pairs (fast mode: the tests' time budget), the paper's laser."""
    spec = paper_laser()
    renderer = Renderer(FISH, config=DEFAULT_RENDER.fast())
    Ts = stripe_board_poses(FISH, spec.plane, BOARD, n_poses=6, depth_range_m=DEPTHS, rng=6)
    on = [renderer.board_view(spec, BOARD, T, rng=i).image for i, T in enumerate(Ts)]
    off = [renderer.board_view(spec.off(), BOARD, T, rng=50 + i).image for i, T in enumerate(Ts)]
    return spec, on, off


def test_calibrate_laser_from_rendered_fisheye_twins(rendered):
    spec, on, off = rendered
    views = [StripeImage(f"p{i}", a, b) for i, (a, b) in enumerate(zip(on, off, strict=True))]
    cal = calibrate_laser(views, FISH, BOARD, rng=0)
    assert cal.n_poses_used == 6
    # the pinhole test's budget (fast-mode renders, 6 poses): 0.05 deg and 0.3 mm
    assert angle_deg(cal.plane.n, spec.plane.n) < 0.05
    assert abs(np.rad2deg(cal.plane.tilt - spec.plane.tilt)) < 0.05
    assert abs(cal.plane.baseline - spec.plane.baseline) < 3e-4
    assert cal.quality.loo_miss_px < 0.5
    # and the reported sigma covers the error
    s = np.sqrt(np.diag(cal.cov))
    assert abs(cal.plane.tilt - spec.plane.tilt) < 4 * s[0]
    assert abs(cal.plane.baseline - spec.plane.baseline) < 4 * s[1]


def test_calibrate_laser_from_rendered_fisheye_single_images(rendered):
    spec, on, _ = rendered
    cal = calibrate_laser([StripeImage(f"s{i}", im) for i, im in enumerate(on)], FISH, BOARD,
                          rng=0)
    assert cal.n_poses_used == 6
    assert angle_deg(cal.plane.n, spec.plane.n) < 0.05
