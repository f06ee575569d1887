"""Tests of lasercal.calib.plane_uncertainty: honest sigmas, intrinsics, leave-one-out."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lasercal.calib.laser import LaserCalibConfig, calibrate_laser_observations
from lasercal.errors import LasercalWarning
from lasercal.laser_plane import LaserPlane
from tests.calib.synthetic_stripes import (
    BOARD,
    CAM,
    sigma_rms_over_seeds,
    synthetic_observations,
)


@pytest.mark.slow
def test_reported_sigmas_are_honest_over_seeds():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    rms = sigma_rms_over_seeds(
        lambda seed: synthetic_observations(truth, seed=seed, n_poses=6)[0], CAM, truth)
    # 8 seeds: the RMS of 8 unit normals lies in 0.5..1.6 with 99% probability
    assert np.all(rms > 0.5) and np.all(rms < 1.6), rms


def test_intrinsics_covariance_is_propagated():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, _ = synthetic_observations(truth, seed=9, n_poses=6)
    cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0, intrinsics_cov=[[1.0]],
                                       intrinsics_names=["cy"])
    q = cal.quality
    # a principal-point row error moves alpha almost one for one: 1 px / 600 px = 0.095 deg
    assert 0.07 < q.std.tilt_deg < 0.12
    assert q.std_given_camera.tilt_deg < 0.01 and q.std_includes_intrinsics
    with pytest.raises(ValueError, match="unknown parameter 'q1'"):
        calibrate_laser_observations(obs, CAM, BOARD, rng=0, intrinsics_cov=[[1.0]],
                                     intrinsics_names=["q1"])
    with pytest.raises(ValueError, match=r"shape \(1, 1\) does not match intrinsics_names"):
        calibrate_laser_observations(obs, CAM, BOARD, rng=0, intrinsics_cov=[[1.0]],
                                     intrinsics_names=["cx", "cy"])


def test_bent_board_shows_in_leave_one_out_and_warns():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    obs, _ = synthetic_observations(truth, seed=5)
    # pose 3's stripe 1 px off (about 1 mm at 0.5 m: a bent board): within a 3 mm RANSAC
    # tolerance it stays in, and leave-one-out predicts its stripe from the others 1 px off
    obs[3] = replace(obs[3], stripe_uv=obs[3].stripe_uv + np.array([0.0, 1.0]))
    with pytest.warns(LasercalWarning, match="pose3: leave-one-out miss"):
        cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0,
                                           config=LaserCalibConfig(inlier_tol_m=3e-3))
    miss = [p.loo_miss_px for p in cal.quality.per_pose]
    assert int(np.argmax(miss)) == 3 and miss[3] > 0.8
    assert any("pose3: leave-one-out miss" in w for w in cal.quality.warnings)
    # with the default 0.5 mm tolerance the pose is dropped as off the others' plane
    obs[3] = replace(obs[3], stripe_uv=obs[3].stripe_uv + np.array([0.0, 2.0]))
    with pytest.warns(LasercalWarning, match=r"pose3: stripe \d\.\d mm off the plane"):
        cal = calibrate_laser_observations(obs, CAM, BOARD, rng=0)
    assert cal.n_poses_used == 7 and cal.skipped[0][0] == "pose3"
