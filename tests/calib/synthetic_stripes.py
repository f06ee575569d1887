"""Analytic stripe observations for the laser-plane tests: exact projection plus Gaussian noise."""

from __future__ import annotations

import numpy as np

from lasercal.calib.stripe_points import StripeObservation, stripe_board_poses
from lasercal.camera import Camera
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard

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
