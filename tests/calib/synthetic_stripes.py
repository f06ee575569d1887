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
