"""Tests of lasercal.calib.stripe_points: stripe centres on the board plane, planned poses."""

from __future__ import annotations

import numpy as np
import pytest

from lasercal.calib.stripe_points import (
    board_pose_from_corners,
    stripe_board_poses,
    stripe_points_on_board,
    stripe_points_on_board_plane,
)
from lasercal.errors import ConfigError
from lasercal.laser_plane import LaserPlane
from tests.calib.synthetic_stripes import BOARD, CAM, synthetic_observations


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


def test_white_only_and_edge_guard_choose_the_centres_kept():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, Ts = synthetic_observations(truth, seed=1, noise_px=0.0)
    uv, T = obs[0].stripe_uv, Ts[0]
    white = stripe_points_on_board(uv, CAM, BOARD, T)
    both = stripe_points_on_board(uv, CAM, BOARD, T, white_only=False)
    q = (both.p_cam - T[:3, 3]) @ T[:3, :3]
    # black squares add their centres (the stripe crosses about as much black as white)
    assert np.any(BOARD.albedo_at(q[:, :2]) != BOARD.white)
    assert 1.5 < len(both.p_cam) / len(white.p_cam) < 2.5
    # a 4 mm guard keeps only the middle 17 mm of each 25 mm square, both ways
    guarded = stripe_points_on_board(uv, CAM, BOARD, T, white_only=False, edge_guard_m=4e-3)
    g = (guarded.p_cam - T[:3, 3]) @ T[:3, :3]
    frac = np.mod(g[:, :2], BOARD.square_m)
    assert 0 < len(guarded.p_cam) < len(both.p_cam)
    assert np.all((frac >= 4e-3) & (frac <= BOARD.square_m - 4e-3))
    # the unmasked back-projection of the kept pixels gives the same points
    assert np.allclose(stripe_points_on_board_plane(white.uv, CAM, T), white.p_cam, atol=1e-12)


def test_board_pose_from_corners_recovers_pose_and_refuses_bad_input():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    T = stripe_board_poses(CAM, truth, BOARD, n_poses=1, depth_range_m=(0.5, 0.5), rng=3)[0]
    corners = CAM.project(BOARD.corners_board() @ T[:3, :3].T + T[:3, 3])
    pose = board_pose_from_corners(corners, CAM, BOARD)
    # exact corners: PnP returns the pose to numerical precision
    assert np.allclose(pose.T_cam_board, T, atol=1e-8) and pose.reproj_rms_px < 1e-6
    with pytest.raises(ConfigError, match="corners, board has 54"):
        board_pose_from_corners(corners[:10], CAM, BOARD)
    with pytest.raises(ConfigError, match="at least 6 True"):
        board_pose_from_corners(corners, CAM, BOARD, valid=np.arange(54) < 5)
