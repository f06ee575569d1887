"""Analytic stripe observations for the laser-plane tests: exact projection plus Gaussian noise."""

from __future__ import annotations

import numpy as np

from lasercal.camera import Camera
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard
from lasercal.sim.stripe_observations import synthetic_stripe_observations

BOARD = Checkerboard()
CAM = Camera(K=np.array([[600.0, 0, 322.0], [0, 600.0, 238.0], [0, 0, 1]]),
             dist=[-0.2, 0.05, 0, 0, 0], width=640, height=480)


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(a @ b))))))


def synthetic_observations(plane: LaserPlane, seed: int, *, n_poses: int = 8,
                           noise_px: float = 0.1, camera: Camera = CAM,
                           depth_range_m: tuple[float, float] = (0.35, 0.75)):
    return synthetic_stripe_observations(camera, plane, BOARD, n_poses=n_poses, noise_px=noise_px,
                                         depth_range_m=depth_range_m, rng=seed)


def sigma_rms_over_seeds(observe, camera: Camera, truth: LaserPlane,
                         seeds: range = range(8)) -> np.ndarray:
    """RMS over seeds of the plane's error / reported sigma: tilt, baseline, normal angle.

    ``observe(seed)`` gives one seed's stripe observations; each is calibrated with
    ``rng=seed`` (its warnings silenced). Honest sigmas give about 1 for each.
    """
    import warnings

    from lasercal.calib.laser import calibrate_laser_observations
    from lasercal.errors import LasercalWarning

    z = []
    for seed in seeds:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LasercalWarning)
            cal = calibrate_laser_observations(observe(100 + seed), camera, BOARD, rng=seed)
        s = np.sqrt(np.diag(cal.cov))
        z.append([(cal.plane.tilt - truth.tilt) / s[0],
                  (cal.plane.baseline - truth.baseline) / s[1],
                  angle_deg(cal.plane.n, truth.n) / cal.quality.std.normal_deg])
    return np.sqrt(np.mean(np.square(z), axis=0))
