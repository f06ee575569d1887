"""What the renderer draws and the simulator drives through: checkerboards and worlds.

One schema serves the renderer, ``calib_data/`` and ``lasercal simulate``. Worlds are in frame W
(metres, z up, the floor at z = 0); a checkerboard has its own frame B (OpenCV's object frame:
origin at the first inner corner, x along a row of inner corners, y down the columns, z into the
board). ``lasercal.io.worldfile`` reads and writes these as YAML (``docs/conventions.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Box", "Checkerboard", "Cylinder", "RobotSpec", "Target", "Wall", "World"]


@dataclass(frozen=True)
class Checkerboard:
    """A planar checkerboard target.

    Parameters
    ----------
    cols, rows : int
        Inner corners along x and along y (OpenCV's ``patternSize = (cols, rows)``).
    square_m : float
        Side of one square, metres.
    margin_m : float
        White border around the outer squares, metres.
    black, white : float
        Albedo of the dark and light squares, 0..1.

    Examples
    --------
    >>> Checkerboard(9, 6, 0.025).corners_board().shape
    (54, 3)
    """

    cols: int = 9
    rows: int = 6
    square_m: float = 0.025
    margin_m: float = 0.02
    black: float = 0.05
    white: float = 0.85

    def corners_board(self) -> NDArray[np.float64]:
        """Inner corners in frame B, OpenCV's order (row by row, x fastest), metres."""
        i, j = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        xyz = np.column_stack([i.ravel(), j.ravel(), np.zeros(i.size)]) * self.square_m
        return np.asarray(xyz, dtype=np.float64)

    def extent_board(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the board including its margin, frame B, metres."""
        s, m = self.square_m, self.margin_m
        return (-s - m, self.cols * s + m, -s - m, self.rows * s + m)

    def albedo_at(self, xy_board: NDArray[np.float64]) -> NDArray[np.float64]:
        """Albedo at points of the board plane (NaN off the board).

        Parameters
        ----------
        xy_board : (N, 2) float array, metres, frame B

        Returns
        -------
        (N,) float array
        """
        x, y = xy_board[:, 0], xy_board[:, 1]
        x0, x1, y0, y1 = self.extent_board()
        s = self.square_m
        on = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        inside = (x >= -s) & (x <= self.cols * s) & (y >= -s) & (y <= self.rows * s)
        dark = (np.floor(x / s) + np.floor(y / s)) % 2 == 0
        out = np.where(inside & dark, self.black, self.white)
        return np.where(on, out, np.nan)


@dataclass(frozen=True)
class Box:
    """A box standing on the floor: centre (x, y), sides, yaw about z, albedo."""

    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    albedo: float = 0.6


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the floor: centre (x, y), radius, height, albedo."""

    center: tuple[float, float]
    radius: float
    height: float = 0.6
    albedo: float = 0.6


@dataclass(frozen=True)
class Wall:
    """A vertical wall from ``start`` to ``end`` (x, y), standing on the floor; thickness 0."""

    start: tuple[float, float]
    end: tuple[float, float]
    height: float = 1.0
    albedo: float = 0.7


@dataclass(frozen=True)
class Target:
    """The coloured marker the robot drives to (paper Sec 3): a short vertical post.

    ``color`` is linear RGB reflectance 0..1; the default green is far from any laser colour.
    """

    position: tuple[float, float]
    radius: float = 0.08
    height: float = 0.30
    color: tuple[float, float, float] = (0.05, 0.6, 0.1)


@dataclass(frozen=True)
class RobotSpec:
    """The robot: start pose (x, y, theta) in frame W and its footprint.

    ``footprint_radius_m`` is the circle the planners keep clear; ``width_m`` the width Table 1
    steers by. With ``length_m`` (along the heading) the simulator checks collisions on the
    ``width_m x length_m`` rectangle centred on the pose, the body a benchmark such as BARN
    tests; without it, on the circle (:func:`lasercal.sim.collision.footprint_collides`).
    """

    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    footprint_radius_m: float = 0.2
    width_m: float = 0.40
    length_m: float | None = None


@dataclass(frozen=True)
class World:
    """A floor with obstacles, a target and a robot; the frame of a simulation or sequence.

    ``rig`` names a rig file (relative to the world file) or is None for the default rig.
    ``reference_path`` holds the waypoints of a benchmark's reference route (frame W, metres;
    empty when none is known): its length from the robot's start through the waypoints to the
    target sets the optimal time of a score such as BARN's
    (:func:`lasercal.sim.evaluate.barn_metric`).
    """

    floor_albedo: float = 0.35
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    walls: tuple[Wall, ...] = ()
    target: Target | None = None
    robot: RobotSpec = field(default_factory=RobotSpec)
    rig: str | None = None
    reference_path: tuple[tuple[float, float], ...] = ()
