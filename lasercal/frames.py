"""Frames and rigid transforms: the camera's mount on the robot, robot poses in the world.

``T_a_b`` is a 4x4 matrix mapping points in frame b to frame a. Frames (``docs/conventions.md``):
camera C (OpenCV: x right, y down, z forward), robot R (REP-103: x forward, y left, z up, origin on
the floor between the wheels) and world W (z up, ``theta`` counter-clockwise from x).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Mount", "T_world_robot", "apply_transform", "invert_transform"]

# Camera axes in the robot frame for a level camera: x_c -> -y_r, y_c -> -z_r, z_c -> x_r.
_R_ROBOT_CAM_LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Mount:
    """Where the camera sits on the robot.

    Parameters
    ----------
    height_m : float
        Height of the camera centre above the floor.
    x_m, y_m : float
        Forward and leftward offset of the camera centre from the robot origin, metres.
    pitch_rad : float
        Rotation about robot y; positive looks down (REP-103 sign). The optical axis is otherwise
        along robot x.

    Examples
    --------
    >>> Mount(height_m=0.25).cam_to_robot([[0.1, 0.05, 2.0]]).round(6).tolist()
    [[2.0, -0.1, 0.2]]
    """

    height_m: float = 0.25
    x_m: float = 0.0
    y_m: float = 0.0
    pitch_rad: float = 0.0

    @property
    def T_robot_cam(self) -> NDArray[np.float64]:
        """4x4 transform from frame C to the robot frame."""
        c, s = np.cos(self.pitch_rad), np.sin(self.pitch_rad)
        R_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        T = np.eye(4)
        T[:3, :3] = R_pitch @ _R_ROBOT_CAM_LEVEL
        T[:3, 3] = (self.x_m, self.y_m, self.height_m)
        return T

    def cam_to_robot(self, p_cam: ArrayLike) -> NDArray[np.float64]:
        """Map points from frame C to the robot frame.

        Parameters
        ----------
        p_cam : (N, 3) float array, metres, frame C

        Returns
        -------
        p_robot : (N, 3) float array, metres, robot frame
        """
        return apply_transform(self.T_robot_cam, p_cam)

    def floor_plane_cam(self) -> tuple[NDArray[np.float64], float]:
        """The floor (robot z = 0) as ``n . p = k`` in frame C, with ``n`` pointing up.

        Returns
        -------
        n : (3,) float array, frame C
        k : float, metres
        """
        T = invert_transform(self.T_robot_cam)
        n = T[:3, :3] @ np.array([0.0, 0.0, 1.0])
        k = float(n @ T[:3, 3])
        return n, k


def T_world_robot(x: float, y: float, theta: float) -> NDArray[np.float64]:
    """4x4 transform of a robot pose on the floor: robot frame to world frame.

    Parameters
    ----------
    x, y : float
        Robot origin in the world, metres.
    theta : float
        Heading, radians, counter-clockwise from world x.

    Returns
    -------
    (4, 4) float array
    """
    c, s = np.cos(theta), np.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x, y)
    return T


def apply_transform(T_a_b: ArrayLike, p_b: ArrayLike) -> NDArray[np.float64]:
    """Map (N, 3) points from frame b to frame a with a 4x4 transform.

    Parameters
    ----------
    T_a_b : (4, 4) float array
    p_b : (N, 3) float array

    Returns
    -------
    p_a : (N, 3) float array
    """
    T = np.asarray(T_a_b, dtype=np.float64)
    p = np.atleast_2d(np.asarray(p_b, dtype=np.float64))
    return p @ T[:3, :3].T + T[:3, 3]


def invert_transform(T_a_b: ArrayLike) -> NDArray[np.float64]:
    """Inverse of a rigid 4x4 transform, ``T_b_a``.

    Parameters
    ----------
    T_a_b : (4, 4) float array

    Returns
    -------
    (4, 4) float array
    """
    T = np.asarray(T_a_b, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out
