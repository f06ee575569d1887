"""What the policy remembers in the odometry frame: obstacle returns, the target, the start heading.

Table 1 of "Real-Time Obstacle Avoidance by Visually Recognizing Laser Patterns" decides from one
frame, and the camera sees 56 deg: an obstacle the robot has turned away from is gone from the
frame but not from the floor. So the policy keeps:

- *Obstacle memory*: every obstacle return of the scan seen within ``seen_within_m``, in the
  odometry frame, one per ``cell_m`` cell (the freshest), forgotten after ``frames`` frames or
  after ``travel_m`` of motion (odometry drift grows with the motion, rotation counted at half
  the width). A return the robot has left ``range_m`` behind is out of the policy's checks
  (:func:`points_in_robot`) for good, and stays on the map a global planner reads (``xy``)
  until it is ``map_range_m`` away. Returns within the target exclusion radius of the known
  target are the marker post, not an obstacle, and are not remembered.
- *Target memory*: the target's position, used while it is out of view (turned away, or too
  close for the camera to see its foot).
- *Pre-determined direction*: Table 1's "continue along the current or a pre-determined
  direction" is the heading the robot started with (odometry); it is the goal while no target
  is known.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError
from lasercal.frames import robot_to_world_xy, world_to_robot_xy, wrap_angle
from lasercal.sensing.localmap import FrameMap

__all__ = ["MemoryConfig", "MemoryState", "goal_bearing", "goal_odom", "points_in_robot",
           "remember", "target_in_robot", "update_memory"]

_PACK = 2**31  # cell indices below this pack into one int64 (_first_per_cell)


@dataclass(frozen=True)
class MemoryConfig:
    """Horizon of the obstacle memory (module docstring).

    ``frames`` (100 s at 30 Hz) and ``travel_m`` are long because a robot that turns, retraces
    and tries again in one pocket of clutter (:mod:`lasercal.nav.retrace`) spends a minute
    and many metres of motion beside posts it saw at the start and must still avoid: with 30 s
    and 4 m it forgot them and struck them in the BARN sample. The price is odometry drift
    over those metres, and an obstacle that has moved away is remembered as long.

    ``map_range_m`` is 4 m for the same robot: the global planner that guides it after a
    retrace must still see the posts of the pocket it left (within 1.5 m only, it planned back
    into them). Only returns seen within ``seen_within_m`` enter the memory: through the image
    pipeline, where the sheet meets the floor (2.17 m ahead with the paper's rig), 6-15 % of
    the obstacle returns seen beyond 2 m lie more than 5 cm from any surface of a BARN world,
    against 1.6 % at 1.5-2 m and none closer. Kept as far as the map reaches (in an earlier
    form of it, the policy's checks reading it too), such phantoms boxed the robot in: 4 of the
    BARN sample's 30 runs through the images reached the goal.

    Parameters
    ----------
    frames : int
        Frames an obstacle return is remembered at most.
    travel_m : float
        Motion (path length plus half the width times the rotation) after which a remembered
        point is forgotten: odometry drift grows with it.
    stride : int
        Keep every ``stride``-th obstacle column of the scan.
    range_m : float
        Remembered points that get farther than this from the robot are left out of the
        policy's checks from then on.
    map_range_m : float
        Remembered points farther than this from the robot, or than ``range_m`` if that is
        more, are forgotten.
    seen_within_m : float
        Returns seen farther than this from the robot are not remembered (``inf``: all).
    cell_m : float
        One remembered point (the freshest) per square cell of this side (0: every point).
    """

    frames: int = 3000
    travel_m: float = 16.0
    stride: int = 1
    range_m: float = 1.5
    map_range_m: float = 4.0
    seen_within_m: float = 2.0
    cell_m: float = 0.03


@dataclass(frozen=True)
class MemoryState:
    """The memory between frames (start with ``MemoryState()``).

    Parameters
    ----------
    xy : (M, 2) float array
        Remembered obstacle returns, odometry frame, metres (treat as read-only).
    near : (M,) bool array or None
        Each has stayed within ``range_m`` of the robot since it was seen (None: all have).
    age : (M,) int array
        Frames since each was seen.
    seen_travel_m : (M,) float array
        ``travel_m`` when each was seen.
    travel_m : float
        Motion so far (path length plus half the width times the rotation), metres.
    last_pose : (3,) tuple or None
        The previous frame's odometry pose.
    view_rad : (2,) tuple
        Bearings of the field of view's edges in the last frame (right, left), radians.
    target_odom : (2,) tuple or None
        Last known target position in the odometry frame, metres.
    heading_odom : float or None
        The pre-determined direction (odometry heading at the first frame, radians).
    """

    xy: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    near: NDArray[np.bool_] | None = field(default=None, repr=False)
    age: NDArray[np.int_] = field(default_factory=lambda: np.zeros(0, np.int_), repr=False)
    seen_travel_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0), repr=False)
    travel_m: float = 0.0
    last_pose: tuple[float, float, float] | None = None
    view_rad: tuple[float, float] = (0.0, 0.0)
    target_odom: tuple[float, float] | None = None
    heading_odom: float | None = None


def update_memory(
    state: MemoryState,
    frame_map: FrameMap | None,
    target_robot: ArrayLike | None,
    odom_pose: ArrayLike,
    *,
    robot_width_m: float,
    target_exclusion_m: float,
    config: MemoryConfig = MemoryConfig(),
) -> MemoryState:
    """The memory after one frame: start heading, target, obstacle returns aged and added.

    Parameters
    ----------
    state : MemoryState
        The previous frame's memory.
    frame_map : lasercal.sensing.localmap.FrameMap or None
        This frame's local map (None: nothing seen, the memory only ages).
    target_robot : (2,) float array or None
        The target's floor position in the robot frame if seen this frame.
    odom_pose : (3,) float array
        Dead-reckoned pose ``(x, y, theta)`` of this frame.
    robot_width_m : float
        Robot width: rotation counts as motion at half the width.
    target_exclusion_m : float
        Returns this close to the known target are the target itself, not remembered.
    config : MemoryConfig

    Returns
    -------
    MemoryState

    Raises
    ------
    ConfigError
        If ``odom_pose`` is not three finite numbers or ``target_robot`` not two.

    Examples
    --------
    >>> m = update_memory(MemoryState(), None, (2.0, 0.0), (1.0, 0.0, np.pi / 2),
    ...                   robot_width_m=0.4, target_exclusion_m=0.3)
    >>> np.round(m.target_odom, 12).tolist(), m.heading_odom
    ([1.0, 2.0], 1.5707963267948966)
    """
    pose = np.asarray(odom_pose, dtype=np.float64).ravel()
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ConfigError(f"odom_pose: expected (x, y, theta) finite, got {odom_pose!r}")
    heading = float(pose[2]) if state.heading_odom is None else state.heading_odom
    target_odom = _remember_target(state.target_odom, target_robot, pose)
    goal = None if target_odom is None else _to_robot(target_odom, pose)
    return replace(state, heading_odom=heading, target_odom=target_odom,
                   **_remember_obstacles(state, frame_map, pose, goal, robot_width_m=robot_width_m,
                                         target_exclusion_m=target_exclusion_m, config=config))


def _remember_target(
    target_odom: tuple[float, float] | None, target_robot: ArrayLike | None,
    pose: NDArray[np.float64],
) -> tuple[float, float] | None:
    """The target in the odometry frame: this frame's sighting, else the remembered one."""
    if target_robot is None:
        return target_odom
    t = np.asarray(target_robot, dtype=np.float64).ravel()
    if t.shape != (2,) or not np.isfinite(t).all():
        raise ConfigError(f"target_robot: expected (x, y) finite or None, got {target_robot!r}")
    xy = robot_to_world_xy(pose, t)[0]
    return float(xy[0]), float(xy[1])


def _to_robot(xy_odom: tuple[float, float], odom_pose: ArrayLike) -> tuple[float, float]:
    """A point of the odometry frame in the robot frame."""
    xy = world_to_robot_xy(odom_pose, xy_odom)[0]
    return float(xy[0]), float(xy[1])


def _remember_obstacles(
    state: MemoryState, frame_map: FrameMap | None, pose: NDArray[np.float64],
    goal: tuple[float, float] | None, *, robot_width_m: float, target_exclusion_m: float,
    config: MemoryConfig,
) -> dict[str, Any]:
    """The obstacle memory's fields of :class:`MemoryState` after this frame."""
    travel = state.travel_m
    if state.last_pose is not None:   # odometry drift grows with the motion, not the time
        last = np.asarray(state.last_pose)
        travel += float(np.hypot(pose[0] - last[0], pose[1] - last[1]) + robot_width_m / 2 * abs(
            wrap_angle(pose[2] - last[2])))
    xy, age, seen = state.xy, state.age + 1, state.seen_travel_m
    dist = np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1])
    near = dist < config.range_m
    if state.near is not None:
        near &= state.near
    keep = (age < config.frames) & (travel - seen < config.travel_m) & (
        near | (dist < config.map_range_m))
    if not keep.all():
        xy, near, age, seen = xy[keep], near[keep], age[keep], seen[keep]
    view = state.view_rad
    if frame_map is not None and len(frame_map.scan_bearing_rad):
        b = np.asarray(frame_map.scan_bearing_rad, float)
        view = (float(b.min()), float(b.max()))
    if frame_map is not None:
        new = _scan_obstacles(frame_map, config.stride, config.seen_within_m)
        if goal is not None and len(new):  # the target post is no obstacle
            new = new[np.hypot(new[:, 0] - goal[0], new[:, 1] - goal[1]) > target_exclusion_m]
        if len(new):
            new = robot_to_world_xy(pose, new)
            xy = np.concatenate([new, xy])
            near = np.concatenate([np.ones(len(new), bool), near])
            age = np.concatenate([np.zeros(len(new), np.int_), age])
            seen = np.concatenate([np.full(len(new), travel), seen])
    if config.cell_m > 0 and len(xy):  # one point per cell, the freshest (first)
        first = _first_per_cell(np.floor(xy / config.cell_m).astype(np.int64))
        xy, near, age, seen = xy[first], near[first], age[first], seen[first]
    return {"xy": xy, "near": near, "age": age, "seen_travel_m": seen, "view_rad": view,
            "travel_m": travel, "last_pose": (float(pose[0]), float(pose[1]), float(pose[2]))}


def remember(state: MemoryState, xy_odom: NDArray[np.float64]) -> MemoryState:
    """The memory with obstacle points added as if seen this frame (odometry frame, (N, 2)).

    For obstacles the policy infers rather than sees (:func:`lasercal.nav.retrace.wedge_points`);
    they are forgotten as seen ones are.

    Parameters
    ----------
    state : MemoryState
    xy_odom : (N, 2) float array
        Metres.

    Returns
    -------
    MemoryState
    """
    n = len(xy_odom)
    return replace(state, xy=np.concatenate([np.asarray(xy_odom, np.float64), state.xy]),
                   near=None if state.near is None else np.concatenate([np.ones(n, bool),
                                                                        state.near]),
                   age=np.concatenate([np.zeros(n, np.int_), state.age]),
                   seen_travel_m=np.concatenate([np.full(n, state.travel_m),
                                                 state.seen_travel_m]))


def _first_per_cell(cell: NDArray[np.int64]) -> NDArray[np.intp]:
    """Index of the first row of each distinct row of ``cell`` (M, 2), M >= 1, increasing.

    The two cell indices packed into one integer, which is one-to-one while both are below
    ``2**31`` in magnitude; ``np.unique`` of the rows otherwise (same result, slower).
    """
    if not (-_PACK < cell.min() and cell.max() < _PACK):  # (np.abs overflows at int64's min)
        _, first = np.unique(cell, axis=0, return_index=True)
        first.sort()
        return first
    key = cell[:, 0] * (2 * _PACK) + cell[:, 1]
    order = np.argsort(key, kind="stable")  # np.unique's own: each cell's first comes first
    k = key[order]
    head = np.empty(k.size, dtype=bool)
    head[0] = True
    np.not_equal(k[1:], k[:-1], out=head[1:])
    first = order[head]
    first.sort()
    return first


def _scan_obstacles(frame_map: FrameMap, stride: int, within_m: float = np.inf
                    ) -> NDArray[np.float64]:
    """Every ``stride``-th obstacle return of the scan within ``within_m``, robot frame (N, 2)."""
    r = np.asarray(frame_map.scan_range_m, float)
    obst = np.asarray(frame_map.scan_hit, bool) & ~np.asarray(frame_map.scan_floor, bool)
    if within_m < np.inf:
        obst &= r < within_m
    idx = np.flatnonzero(obst)[::max(1, stride)]
    r = r[idx]
    b = np.asarray(frame_map.scan_bearing_rad, float)[idx]
    out = np.empty((len(idx), 2))
    out[:, 0] = r * np.cos(b)
    out[:, 1] = r * np.sin(b)
    return out


def target_in_robot(state: MemoryState, odom_pose: ArrayLike) -> tuple[float, float] | None:
    """The remembered target in the robot frame, metres (None while no target was seen).

    Parameters
    ----------
    state : MemoryState
    odom_pose : (3,) float array
        This frame's odometry pose ``(x, y, theta)``.

    Returns
    -------
    (2,) tuple or None
    """
    if state.target_odom is None:
        return None
    return _to_robot(state.target_odom, odom_pose)


def points_in_robot(
    state: MemoryState, odom_pose: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Remembered obstacle returns in the robot frame (this frame's included) and which are unseen.

    The returns that have stayed within ``range_m`` (``state.near``): the policy's checks.

    Parameters
    ----------
    state : MemoryState
        The memory after this frame's :func:`update_memory`.
    odom_pose : (3,) float array
        This frame's odometry pose ``(x, y, theta)``.

    Returns
    -------
    pts : (M, 2) float array
        Robot frame, metres.
    unseen : (M,) bool array
        True for points outside this frame's field of view (remembered, not seen now).
    """
    xy = state.xy if state.near is None or state.near.all() else state.xy[state.near]
    pts = world_to_robot_xy(odom_pose, xy)
    lo, hi = state.view_rad
    bearing = np.arctan2(pts[:, 1], pts[:, 0])
    return pts, (bearing < lo) | (bearing > hi)


def goal_odom(state: MemoryState, odom_pose: ArrayLike, ahead_m: float) -> tuple[float, float]:
    """A goal for a planner, odometry frame: the target, else a point along the start heading.

    Parameters
    ----------
    state : MemoryState
    odom_pose : (3,) float array
        This frame's odometry pose ``(x, y, theta)``.
    ahead_m : float
        Without a known target, the goal lies this far from the robot along the pre-determined
        direction (the robot's heading before the first frame).

    Returns
    -------
    (2,) tuple
        Metres.
    """
    if state.target_odom is not None:
        return state.target_odom
    pose = np.asarray(odom_pose, dtype=np.float64).ravel()
    h = pose[2] if state.heading_odom is None else state.heading_odom
    return float(pose[0] + ahead_m * np.cos(h)), float(pose[1] + ahead_m * np.sin(h))


def goal_bearing(state: MemoryState, goal: tuple[float, float] | None,
                 odom_pose: ArrayLike) -> tuple[float, float]:
    """Bearing (robot frame, radians) and distance (metres) of the goal.

    The goal is the target when one is known, else the pre-determined direction (the start
    heading, at infinite distance).

    Parameters
    ----------
    state : MemoryState
    goal : (2,) tuple or None
        The target in the robot frame (:func:`target_in_robot`).
    odom_pose : (3,) float array
        This frame's odometry pose ``(x, y, theta)``.

    Returns
    -------
    bearing, distance : float
    """
    if goal is not None:
        return float(np.arctan2(goal[1], goal[0])), float(np.hypot(*goal))
    theta = np.asarray(odom_pose, dtype=np.float64)[2]
    return wrap_angle((state.heading_odom or 0.0) - theta), np.inf
