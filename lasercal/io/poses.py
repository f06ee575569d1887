"""The pose file: robot poses in the world frame, one row per frame, for odometry and fusion.

CSV with the header ``frame,t,x,y,theta``: frame index, time in seconds, position in metres and
heading in radians (counter-clockwise from world x), world frame W (``docs/conventions.md``).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import PoseFileError
from lasercal.io.atomic import atomic_write_text

__all__ = ["POSES_HEADER", "POSE_MAX_ABS_M", "Poses", "read_poses", "write_poses"]

POSES_HEADER = "frame,t,x,y,theta"
POSE_MAX_ABS_M = 1e5
_MAX_FRAME = 2**31 - 1     # frame indices are stored as int32 in points.ply


@dataclass(frozen=True, eq=False)
class Poses:
    """Robot poses, one per frame.

    Parameters
    ----------
    frame : (N,) int array
    t : (N,) float array, seconds
    x, y : (N,) float arrays, metres, frame W
    theta : (N,) float array, radians
    """

    frame: NDArray[np.int64]
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    theta: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.frame.size)

    def at(self, frame: int) -> tuple[float, float, float]:
        """``(x, y, theta)`` of one frame.

        Parameters
        ----------
        frame : int
            Frame index as written in the file.

        Returns
        -------
        tuple of float

        Raises
        ------
        KeyError
            If the frame is not in the file.
        """
        hit = np.flatnonzero(self.frame == frame)
        if hit.size == 0:
            raise KeyError(frame)
        i = hit[0]
        return float(self.x[i]), float(self.y[i]), float(self.theta[i])


def write_poses(path: str | os.PathLike[str], poses: Poses) -> None:
    """Write a pose file atomically.

    Parameters
    ----------
    path : path-like
    poses : Poses
    """
    buf = io.StringIO()
    buf.write(POSES_HEADER + "\n")
    for f, t, x, y, th in zip(poses.frame, poses.t, poses.x, poses.y, poses.theta, strict=True):
        buf.write(f"{int(f)},{t:.6f},{x:.6f},{y:.6f},{th:.8f}\n")
    atomic_write_text(path, buf.getvalue())


def read_poses(path: str | os.PathLike[str]) -> Poses:
    """Read a pose file.

    A leading UTF-8 byte-order mark (as spreadsheet programs write) is ignored. Each frame index
    may appear once, times must increase strictly from row to row, and positions must lie
    within :data:`POSE_MAX_ABS_M` of the origin (a larger value is a unit or export mistake, and
    would overflow the fused map's voxel grid).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Poses

    Raises
    ------
    PoseFileError
        Naming the file, the line and the values of the first problem.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except OSError as err:
        raise PoseFileError(f"{path}: cannot read the pose file ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise PoseFileError(f"{path}: not UTF-8 text (byte {err.start})") from None
    if not lines or lines[0].replace(" ", "") != POSES_HEADER:
        raise PoseFileError(f"{path}:1: expected the header '{POSES_HEADER}'")
    rows: list[list[float]] = []
    first_line: dict[int, int] = {}      # frame index -> line it first appears on
    prev_line = 0
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        vals = _row(path, i, line)
        frame = int(vals[0])
        if frame in first_line:
            raise PoseFileError(f"{path}:{i}: frame {frame} appears again (first on line "
                                f"{first_line[frame]}); each frame needs one pose")
        if rows and not vals[1] > rows[-1][1]:
            raise PoseFileError(f"{path}:{i}: t = {vals[1]:g} s does not follow t = "
                                f"{rows[-1][1]:g} s on line {prev_line}; times must increase")
        first_line[frame], prev_line = i, i
        rows.append(vals)
    a = np.array(rows, dtype=float).reshape(-1, 5)
    return Poses(frame=a[:, 0].astype(np.int64), t=a[:, 1], x=a[:, 2], y=a[:, 3], theta=a[:, 4])


def _row(path: Path, i: int, line: str) -> list[float]:
    """One data row's five numbers, checked on their own (line ``i``)."""
    parts = line.split(",")
    try:
        if len(parts) != 5:
            raise ValueError
        vals = [float(p) for p in parts]
    except ValueError:
        raise PoseFileError(f"{path}:{i}: expected 5 numbers 'frame,t,x,y,theta'") from None
    if not np.all(np.isfinite(vals)) or vals[0] != int(vals[0]):
        raise PoseFileError(f"{path}:{i}: frame must be an integer and all values finite")
    if not 0 <= vals[0] <= _MAX_FRAME:
        raise PoseFileError(f"{path}:{i}: frame {vals[0]:g} is outside 0..{_MAX_FRAME}")
    far = [f"{name} = {v:g}" for name, v in zip("xy", vals[2:4], strict=True)
           if abs(v) > POSE_MAX_ABS_M]
    if far:
        raise PoseFileError(f"{path}:{i}: {', '.join(far)} m is beyond the limit of "
                            f"{POSE_MAX_ABS_M:g} m from the origin; check the units")
    return vals
