"""Analytic stripe observations on board poses: exact projection plus Gaussian pixel noise.

The laser-plane fit's ground truth without the renderer: for each board pose, the inner corners
and the line where the laser sheet crosses the board, projected through the camera and perturbed
by ``noise_px``. Tests and the laser benchmark share it, so both measure the fit on the same data.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lasercal.calib.stripe_points import StripeObservation, stripe_board_poses
from lasercal.camera import Camera
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard

__all__ = ["stripe_line_uv", "synthetic_stripe_observations"]


def stripe_line_uv(camera: Camera, plane: LaserPlane, T_cam_board: NDArray[np.float64],
                   board: Checkerboard, rng: np.random.Generator,
                   noise_px: float) -> NDArray[np.float64]:
    """Centres of the board/sheet intersection line at integer columns, with row noise.

    Parameters
    ----------
    camera : Camera
    plane : LaserPlane
        The sheet, frame C.
    T_cam_board : (4, 4) float array
        Board pose.
    board : Checkerboard
        Only the part of the line on the board's extent is kept.
    rng : numpy Generator
        Draws the row noise.
    noise_px : float
        Standard deviation of the row noise, pixels.

    Returns
    -------
    uv : (M, 2) float array
        One centre per integer column the line spans, pixels.
    """
    normal, offset = T_cam_board[:3, 2], T_cam_board[:3, 2] @ T_cam_board[:3, 3]
    direction = np.cross(plane.n, normal)
    direction /= np.linalg.norm(direction)
    p0 = np.linalg.solve(np.stack([plane.n, normal, direction]),
                         np.array([plane.k, offset, 0.0], dtype=np.float64))
    p = p0 + np.linspace(-1.5, 1.5, 15000)[:, None] * direction
    q = (p - T_cam_board[:3, 3]) @ T_cam_board[:3, :3]
    x0, x1, y0, y1 = board.extent_board()
    p = p[(q[:, 0] > x0) & (q[:, 0] < x1) & (q[:, 1] > y0) & (q[:, 1] < y1)]
    uv = camera.project(p)
    uv = uv[np.argsort(uv[:, 0])]
    cols = np.arange(np.ceil(uv[0, 0]), np.floor(uv[-1, 0]) + 1)
    rows = np.interp(cols, uv[:, 0], uv[:, 1])
    return np.column_stack([cols, rows + rng.normal(0, noise_px, len(cols))])


def synthetic_stripe_observations(
    camera: Camera, plane: LaserPlane, board: Checkerboard, *, n_poses: int = 8,
    noise_px: float = 0.1, depth_range_m: tuple[float, float] = (0.35, 0.75),
    rng: int | np.random.Generator | None = None,
) -> tuple[list[StripeObservation], list[NDArray[np.float64]]]:
    """Board poses that the sheet crosses, observed analytically with pixel noise.

    Parameters
    ----------
    camera : Camera
    plane : LaserPlane
        The true sheet, frame C.
    board : Checkerboard
    n_poses : int
        Board poses (:func:`lasercal.calib.stripe_points.stripe_board_poses`).
    noise_px : float
        Standard deviation of the corner and stripe-row noise, pixels.
    depth_range_m : (float, float)
        Depths of the poses, metres.
    rng : int, Generator or None
        Seed or generator of the poses and the noise.

    Returns
    -------
    observations : list of StripeObservation
        Named ``pose0``, ``pose1``, ...
    T_cam_board : list of (4, 4) float arrays
        The true poses.

    Examples
    --------
    >>> from lasercal.sim.render.config import paper_camera, paper_laser
    >>> obs, poses = synthetic_stripe_observations(paper_camera(), paper_laser().plane,
    ...                                            Checkerboard(), n_poses=3, rng=0)
    >>> len(obs), obs[0].corners_uv.shape
    (3, (54, 2))
    """
    gen = np.random.default_rng(rng)
    poses = stripe_board_poses(camera, plane, board, n_poses=n_poses,
                               depth_range_m=depth_range_m, rng=gen)
    obs = []
    for i, T in enumerate(poses):
        X = board.corners_board() @ T[:3, :3].T + T[:3, 3]
        corners = camera.project(X) + gen.normal(0, noise_px, (len(X), 2))
        obs.append(StripeObservation(f"pose{i}", corners,
                                     stripe_line_uv(camera, plane, T, board, gen, noise_px)))
    return obs, poses
