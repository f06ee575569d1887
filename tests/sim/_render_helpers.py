"""Shared fixtures for tests that render: small cameras, worlds and OpenCV corner detection."""

from __future__ import annotations

import cv2
import numpy as np

from lasercal.camera import Camera
from lasercal.frames import Mount, T_world_robot
from lasercal.scene import Box, Checkerboard, Cylinder, Wall, World


def vga_camera(k1: float = -0.2) -> Camera:
    """The paper's VGA camera (f = 600 px) with some barrel distortion."""
    return Camera.ideal(640, 480, f=600.0, dist=[k1, 0.05, 0.0, 0.0, 0.0])


def small_camera(k1: float = -0.1) -> Camera:
    """A 320 x 240 camera (f = 300 px): same field of view as VGA, four times fewer pixels."""
    return Camera.ideal(320, 240, f=300.0, dist=[k1, 0.0, 0.0, 0.0, 0.0])


def fronto_board_pose(board: Checkerboard, z: float, *, dy: float = 0.0) -> np.ndarray:
    """``T_cam_board`` of a fronto-parallel board centred on the optical axis at depth ``z``."""
    T = np.eye(4)
    x0, x1, y0, y1 = board.extent_board()
    T[:3, 3] = (-(x0 + x1) / 2, -(y0 + y1) / 2 + dy, z)
    return T


def shadow_world() -> World:
    """A low box in front of a wall: the emitter, below the camera, leaves a gap on the wall."""
    return World(boxes=(Box((0.8, 0.0), (0.2, 0.3, 0.14), 0.0),),
                 walls=(Wall((2.0, -2.0), (2.0, 2.0), 1.0),))


def obstacle_world() -> World:
    """Floor, two cylinders, a box and a wall: the closed-loop simulation's kind of scene."""
    return World(boxes=(Box((1.2, 0.35), (0.3, 0.4, 0.5), 0.3),),
                 cylinders=(Cylinder((0.9, -0.25), 0.12, 0.6), Cylinder((1.6, -0.1), 0.2, 0.4)),
                 walls=(Wall((2.6, -3.0), (2.6, 3.0), 1.0),))


def level_camera_pose(x: float = 0.0, y: float = 0.0, theta: float = 0.0,
                      height_m: float = 0.25) -> np.ndarray:
    """``T_world_cam`` of a level camera on a robot at ``(x, y, theta)``."""
    return T_world_robot(x, y, theta) @ Mount(height_m=height_m).T_robot_cam


def detect_corners(image: np.ndarray, board: Checkerboard, spacing_px: float) -> np.ndarray | None:
    """OpenCV's classic detector + cornerSubPix with a window of about a third of the spacing."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    ok, c0 = cv2.findChessboardCorners(gray, (board.cols, board.rows))
    if not ok:
        return None
    half = max(2, int(round(spacing_px / 6)))  # full window 2*half+1 ~ spacing / 3
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    return cv2.cornerSubPix(gray, c0, (half, half), (-1, -1), crit).reshape(-1, 2)
