"""Frames and rigid transforms: the camera's mount on the robot, robot poses in the world.

``T_a_b`` is a 4x4 matrix mapping points in frame b to frame a. Frames (``docs/conventions.md``):
camera C (OpenCV: x right, y down, z forward), robot R (REP-103: x forward, y left, z up, origin on
the floor between the wheels) and world W (z up, ``theta`` counter-clockwise from x).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Mount", "T_from_rvec_tvec", "T_world_robot", "apply_transform", "invert_transform",
           "robot_to_world_xy", "rotation_z", "world_to_robot_xy", "wrap_angle"]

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


def T_from_rvec_tvec(rvec: ArrayLike, tvec: ArrayLike) -> NDArray[np.float64]:
    """4x4 transform from OpenCV's rotation vector and translation (``solvePnP``'s output).

    Parameters
    ----------
    rvec : (3,) float array
        Rotation vector (axis times angle, radians) of ``T_a_b``, as OpenCV returns it.
    tvec : (3,) float array
        Translation of ``T_a_b``, metres.

    Returns
    -------
    T_a_b : (4, 4) float array

    Examples
    --------
    >>> T = T_from_rvec_tvec([0.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0])
    >>> apply_transform(T, [[1.0, 0.0, 0.0]]).round(12)
    array([[1., 1., 0.]])
    """
    import cv2  # the one cv2 call of the geometry core: Rodrigues' formula

    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]
    T[:3, 3] = np.asarray(tvec, dtype=np.float64).reshape(3)
    return T


def rotation_z(psi: float) -> NDArray[np.float64]:
    """3x3 rotation by ``psi`` radians about z (counter-clockwise seen from +z).

    Parameters
    ----------
    psi : float
        Angle, radians.

    Returns
    -------
    (3, 3) float array
    """
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@overload
def wrap_angle(angle: float) -> float: ...
@overload
def wrap_angle(angle: NDArray[np.float64]) -> NDArray[np.float64]: ...
def wrap_angle(angle: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """Wrap angles to [-pi, pi] (the angle of the unit complex number ``exp(i angle)``).

    Parameters
    ----------
    angle : float or float array
        Radians.

    Returns
    -------
    float or float array
        The same angle, in [-pi, pi]; a float for a float.

    Examples
    --------
    >>> round(wrap_angle(3 * np.pi / 2), 12)
    -1.570796326795
    """
    wrapped = np.angle(np.exp(1j * np.asarray(angle, dtype=np.float64)))
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def robot_to_world_xy(pose: ArrayLike, xy_robot: ArrayLike) -> NDArray[np.float64]:
    """Floor points from the robot frame to the world frame.

    Parameters
    ----------
    pose : (3,) float array
        Robot pose ``(x, y, theta)`` in the world, metres and radians.
    xy_robot : (N, 2) float array
        Points in the robot frame, metres.

    Returns
    -------
    xy_world : (N, 2) float array

    Examples
    --------
    >>> robot_to_world_xy([1.0, 0.0, np.pi / 2], [[1.0, 0.0]]).round(12)
    array([[1., 1.]])
    """
    x, y, theta = np.asarray(pose, dtype=np.float64)[:3]
    p = np.atleast_2d(np.asarray(xy_robot, dtype=np.float64))
    c, s = np.cos(theta), np.sin(theta)
    # one point: numpy scalars, the same arithmetic with less overhead
    px, py = (p[0, 0], p[0, 1]) if len(p) == 1 else (p[:, 0], p[:, 1])
    out = np.empty((len(p), 2))
    out[:, 0] = x + c * px - s * py
    out[:, 1] = y + s * px + c * py
    return out


def world_to_robot_xy(pose: ArrayLike, xy_world: ArrayLike) -> NDArray[np.float64]:
    """Floor points from the world frame to the robot frame.

    The inverse of :func:`robot_to_world_xy`.

    Parameters
    ----------
    pose : (3,) float array
        Robot pose ``(x, y, theta)`` in the world, metres and radians.
    xy_world : (N, 2) float array
        Points in the world frame, metres.

    Returns
    -------
    xy_robot : (N, 2) float array

    Examples
    --------
    >>> world_to_robot_xy([1.0, 0.0, np.pi / 2], [[1.0, 1.0]]).round(12)
    array([[1., 0.]])
    """
    x, y, theta = np.asarray(pose, dtype=np.float64)[:3]
    d = np.atleast_2d(np.asarray(xy_world, dtype=np.float64)) - (x, y)
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = (d[0, 0], d[0, 1]) if len(d) == 1 else (d[:, 0], d[:, 1])  # as robot_to_world_xy
    out = np.empty((len(d), 2))
    out[:, 0] = c * dx + s * dy
    out[:, 1] = -s * dx + c * dy
    return out
