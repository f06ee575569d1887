"""Tests of lasercal.calib.plane_refine: the stripe-line residual and the image-space refits."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lasercal.calib.plane_refine import (
    refine_plane_fixed_poses,
    refine_plane_image_space,
    stripe_line_residuals_px,
)
from lasercal.calib.stripe_points import (
    BoardPose,
    StripePoints,
    board_pose_from_corners,
    stripe_points_on_board,
)
from lasercal.laser_plane import LaserPlane
from tests.calib.synthetic_stripes import BOARD, CAM, angle_deg, synthetic_observations

TRUTH = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)


def _points(obs, Ts) -> StripePoints:
    return StripePoints.concat([stripe_points_on_board(o.stripe_uv, CAM, BOARD, T, pose_id=i)
                                for i, (o, T) in enumerate(zip(obs, Ts, strict=True))])


def _true_poses(Ts) -> list[BoardPose]:
    n = len(BOARD.corners_board())
    return [BoardPose(T_cam_board=T, corners_uv=np.zeros((n, 2)), reproj_rms_px=0.0,
                      corner_valid=np.ones(n, dtype=bool)) for T in Ts]


def test_stripe_line_residuals_vanish_on_the_true_plane_and_not_off_it():
    obs, Ts = synthetic_observations(TRUTH, seed=1, n_poses=4, noise_px=0.0)
    pts = _points(obs, Ts)
    r = stripe_line_residuals_px(TRUTH, pts, Ts, CAM)
    # noiseless centres lie on the image of the board/sheet line (interpolated between 0.2 mm
    # samples of its slightly curved distorted image: far below 1e-3 px)
    assert r.shape == (len(pts.pose_id),) and np.max(np.abs(r)) < 1e-3
    # the sheet 1 mm farther along its normal: at 0.35-0.75 m and f = 600 px every centre is
    # off the predicted line by roughly a pixel, all on the same side
    moved = stripe_line_residuals_px(LaserPlane(n=TRUTH.n, k=TRUTH.k + 1e-3), pts, Ts, CAM)
    assert 0.5 < np.min(np.abs(moved)) and np.max(np.abs(moved)) < 3.0
    assert np.all(np.sign(moved) == np.sign(moved[0]))


def test_refine_plane_fixed_poses_recovers_plane_and_honours_keep():
    obs, Ts = synthetic_observations(TRUTH, seed=2, n_poses=5, noise_px=0.0)
    pts, poses = _points(obs, Ts), _true_poses(Ts)
    start = LaserPlane.from_tilt_baseline(np.deg2rad(5.5), 0.062)
    plane = refine_plane_fixed_poses(start, pts, poses, CAM)
    # exact centres and poses: the least-squares plane is the true one to numerical precision
    assert angle_deg(plane.n, TRUTH.n) < 1e-5 and abs(plane.baseline - 0.06) < 1e-7
    # pose 0's stripe 2 px off pulls the fit, unless it is left out
    bad = replace(pts, uv=pts.uv + np.where(pts.pose_id[:, None] == 0, [0.0, 2.0], 0.0))
    assert angle_deg(refine_plane_fixed_poses(start, bad, poses, CAM).n, TRUTH.n) > 0.05
    kept = refine_plane_fixed_poses(start, bad, poses, CAM, keep=bad.pose_id != 0)
    assert angle_deg(kept.n, TRUTH.n) < 1e-5


def test_refine_plane_image_space_recovers_plane_with_noise_levels():
    obs, _ = synthetic_observations(TRUTH, seed=4, n_poses=6, noise_px=0.1)
    poses = [board_pose_from_corners(o.corners_uv, CAM, BOARD) for o in obs]
    pts = _points(obs, [p.T_cam_board for p in poses])
    start = LaserPlane.from_tilt_baseline(np.deg2rad(5.3), 0.061)
    ref = refine_plane_image_space(start, pts, poses, CAM, BOARD)
    # 0.1 px noise on corners and centres, 6 poses: within 0.03 deg and 0.1 mm (several sigma)
    assert angle_deg(ref.plane.n, TRUTH.n) < 0.03 and abs(ref.plane.baseline - 0.06) < 1e-4
    # the estimated noise levels are the simulated ones (the corners' 0.1 px per axis)
    assert 0.08 < ref.sigma_stripe_px < 0.12 and 0.08 < ref.sigma_corner_px < 0.12
    assert len(ref.T_cam_board) == 6 and ref.cov_nk.shape == (3, 3)
    assert np.all(np.linalg.eigvalsh(ref.cov_nk) > 0)
    assert [len(r) for r in ref.stripe_res_px] == list(np.bincount(pts.pose_id))
