"""DWA under a global planner, with recovery: the reference planner a ROS user would run.

ROS's ``move_base`` as the BARN benchmark runs it: a global planner (Dijkstra on the inflated
costmap, :mod:`lasercal.nav.global_planner`) replanned at ``replan_frames`` (5 Hz at 30 Hz)
and whenever an obstacle lies on the path's next ``check_m``; the dynamic window approach
(:func:`lasercal.nav.reference.dwa_command`) as the local planner, its heading term toward the
point ``lookahead_m`` along the path; and recovery behaviours when the local planner has no
admissible velocity or the robot makes no progress: rotate in place (toward the path) until the
DWA can drive along it again or a full turn is done, and, at the next failure without progress
in between, back off.

The map is Table 1's memory (:func:`lasercal.nav.memory.update_memory`: the same returns of the
same sensor, the same cells, target exclusion and forgetting by age and by motion, the robot's
odometry drift) with three differences. A global planner needs what lies behind the robot:
with a memory of 1.5 m, a dead end the robot has backed out of is open floor again 1.5 m
later, and the path leads back in. Here returns are kept up to ``map_range_m`` (Table 1's
map: 4 m). Table 1 keeps a return for 100 s and 16 m of motion, for its retrace
(:mod:`lasercal.nav.retrace`); here for 30 s and 4 m (``memory``): kept as long as Table 1's,
``dwa`` reached 60 % of the BARN sample on the exact scan (20 % collisions) against 70 %. And
here every return of the scan is remembered, as ``dwa`` was measured; Table 1 remembers those
seen within 2 m (``MemoryConfig.seen_within_m``). The local DWA sees only returns within its
arcs' reach (1.05 m by default), which both memories hold alike. Without a known target the
goal is ``heading_goal_m`` ahead along the start heading, as Table 1's pre-determined direction.

Scan columns without a return are read as Table 1 reads them
(:func:`lasercal.nav.policy.stripe_missing`): when most of the corridor ahead has none, the
stripe is missing and those columns are obstacles close ahead (the robot turns in place until
the stripe returns); a few dark columns are unknown, not obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError, require_positive
from lasercal.frames import world_to_robot_xy
from lasercal.nav.control import WheelCommand
from lasercal.nav.global_planner import (
    GridConfig,
    cost_grid,
    lookahead_point,
    path_blocked,
    plan_path,
)
from lasercal.nav.kinematics import DriveSpec
from lasercal.nav.memory import (
    MemoryConfig,
    MemoryState,
    goal_odom,
    target_in_robot,
    update_memory,
)
from lasercal.nav.policy import BlindConfig, stripe_missing
from lasercal.nav.reference import DWAConfig, DWAResult, arc_command, dwa_command
from lasercal.sensing.localmap import FrameMap

__all__ = ["DWAPlannerConfig", "DWAPlannerState", "DWAPlannerStep", "RecoveryConfig",
           "dwa_planner_step"]

_Mode = Literal["track", "rotate", "back_off"]


@dataclass(frozen=True)
class RecoveryConfig:
    """What the robot does when the local planner fails (module docstring).

    Parameters
    ----------
    turn_rad_s : float
        Rotation rate in place, rad/s.
    turn_rad : float
        A rotation ends after this much turning at most, radians.
    aligned_rad : float
        A rotation ends early once the lookahead point is within this bearing and the DWA
        would accelerate at its full rate (not creep) toward it.
    back_speed_m_s, back_m : float
        Backing off: speed and distance (odometry), unless a remembered return is behind.
    stall_s, stall_m : float
        No progress: the robot moved less than ``stall_m`` in ``stall_s`` while tracking.
    progress_m : float
        After this much motion away from the end of the last recovery, the next failure starts
        with a rotation again.
    """

    turn_rad_s: float = 0.75
    turn_rad: float = 2.0 * np.pi
    aligned_rad: float = np.pi / 4
    back_speed_m_s: float = 0.1
    back_m: float = 0.3
    stall_s: float = 6.0
    stall_m: float = 0.15
    progress_m: float = 0.5

    def __post_init__(self) -> None:
        require_positive(self, "turn_rad_s", "turn_rad", "back_speed_m_s", "stall_s", "stall_m")


@dataclass(frozen=True)
class DWAPlannerConfig:
    """Tunables of the global planner, the local DWA, the recovery and the shared memory.

    Parameters
    ----------
    dwa : DWAConfig
        The local planner: ``DWAConfig`` with arcs of 1 s instead of 2 s. Its heading term
        looks from an arc's end to the lookahead point, so an arc must end short of that point
        (an arc that passes it scores as facing away), and the point must be close for the
        robot to follow the path round obstacles: 0.4 m of arc, 0.6 m of lookahead. Its
        ``robot_radius_m`` plus ``margin_m`` (the clearance its arcs keep) is the grid's lethal
        radius; its ``memory_*`` fields are not used (the memory is ``memory``).
    grid : GridConfig
        Cell size and inflation of the global planner's grid.
    recovery : RecoveryConfig
    memory : MemoryConfig
        The obstacle memory: Table 1's (:class:`lasercal.nav.policy.PolicyConfig` ``.memory``),
        but with returns kept up to ``map_range_m`` from the robot, and for ``frames`` and
        ``travel_m`` of this config (module docstring).
    map_range_m : float
        Returns are forgotten beyond this distance from the robot (if more than
        ``memory.map_range_m``): the global map's extent (module docstring).
    robot_width_m, target_exclusion_m : float
        As in :class:`lasercal.nav.policy.PolicyConfig`: for the memory's travel and the
        returns of the target post, which are not remembered.
    blind : BlindConfig
        Table 1's rule for a missing stripe (with ``robot_width_m`` and ``safe_distance_m``,
        :func:`lasercal.nav.policy.stripe_missing`): when the stripe is missing in the
        corridor ahead, the columns without a return are obstacles close ahead for the local
        DWA; otherwise they are unknown, as a few dark columns are.
    safe_distance_m : float
        Table 1's safe distance (the corridor's reach in that rule).
    replan_frames : int
        Replan every this many frames (and whenever the path is blocked or the goal moves).
    lookahead_m : float
        The DWA heads for the path point this far from the robot.
    check_m : float
        Length of the path checked against the memory every frame.
    heading_goal_m : float
        Without a known target, the goal lies this far along the start heading.
    """

    dwa: DWAConfig = field(default_factory=lambda: DWAConfig(horizon_s=1.0))
    grid: GridConfig = field(default_factory=GridConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    memory: MemoryConfig = field(default_factory=lambda: MemoryConfig(
        frames=900, travel_m=4.0, seen_within_m=np.inf))
    map_range_m: float = 6.0
    robot_width_m: float = 0.40
    target_exclusion_m: float = 0.3
    blind: BlindConfig = field(default_factory=BlindConfig)
    safe_distance_m: float = 0.8
    replan_frames: int = 6
    lookahead_m: float = 0.6
    check_m: float = 1.5
    heading_goal_m: float = 3.0

    def __post_init__(self) -> None:
        if self.replan_frames < 1:
            raise ConfigError(f"DWAPlannerConfig.replan_frames: expected >= 1, got "
                              f"{self.replan_frames}")
        require_positive(self, "lookahead_m", "check_m", "heading_goal_m", "robot_width_m",
                         "map_range_m")


@dataclass(frozen=True)
class DWAPlannerState:
    """What the planner keeps between frames (start with ``DWAPlannerState()``).

    Parameters
    ----------
    memory : MemoryState
        Obstacle returns, target and start heading (Table 1's memory).
    velocity : (2,) tuple
        The last commanded ``(v, omega)``: the centre of the next dynamic window.
    path : (N, 2) float array or None
        The global path, odometry frame, metres.
    goal_odom : (2,) tuple or None
        The goal the path was planned to.
    frames_since_plan : int
    mode : {"track", "rotate", "back_off"}
        Following the path, or one of the recoveries.
    turned_rad, turn_sign, back_from : float, float, (2,) tuple or None
        The recovery in progress: rotation so far and its direction (+1 left); where the
        back-off started.
    level : int
        Recoveries since the robot last made progress (even: rotate next; odd: back off).
    level_anchor : (2,) tuple or None
        Where the last recovery ended.
    stall_anchor : (3,) tuple or None
        ``(x, y, frames since)``: where the no-progress watch started.
    arrived : bool
    """

    memory: MemoryState = field(default_factory=MemoryState)
    velocity: tuple[float, float] = (0.0, 0.0)
    path: NDArray[np.float64] | None = field(default=None, repr=False)
    goal_odom: tuple[float, float] | None = None
    frames_since_plan: int = 0
    mode: _Mode = "track"
    turned_rad: float = 0.0
    turn_sign: float = 1.0
    back_from: tuple[float, float] | None = None
    level: int = 0
    level_anchor: tuple[float, float] | None = None
    stall_anchor: tuple[float, float, int] | None = None
    arrived: bool = False


@dataclass(frozen=True)
class DWAPlannerStep:
    """One frame's command and why.

    Parameters
    ----------
    command : WheelCommand
    v_m_s, omega_rad_s : float
        The commanded body speeds.
    decision : str
        ``dwa`` (tracking the path), ``recovery_rotate``, ``recovery_back_off`` or ``arrived``.
    reason : str
    path_odom : (N, 2) float array or None
        The global path in use, odometry frame.
    """

    command: WheelCommand
    v_m_s: float
    omega_rad_s: float
    decision: str
    reason: str
    path_odom: NDArray[np.float64] | None = field(default=None, repr=False)


def dwa_planner_step(
    frame_map: FrameMap | None,
    target_robot: ArrayLike | None,
    state: DWAPlannerState,
    *,
    odom_pose: ArrayLike,
    drive: DriveSpec | None = None,
    config: DWAPlannerConfig = DWAPlannerConfig(),
) -> tuple[DWAPlannerStep, DWAPlannerState]:
    """One frame: remember, replan if due, run DWA toward the path, recover if it fails.

    Parameters
    ----------
    frame_map : lasercal.sensing.localmap.FrameMap or None
        This frame's local map (None: no stripe at all; the DWA has no admissible velocity).
    target_robot : (2,) float array or None
        The target's floor position in the robot frame if seen this frame.
    state : DWAPlannerState
        The previous frame's state (``DWAPlannerState()`` at the start).
    odom_pose : (3,) float array
        Dead-reckoned pose ``(x, y, theta)``.
    drive : DriveSpec, optional
        Wheel geometry and limits (``DriveSpec()`` by default).
    config : DWAPlannerConfig

    Returns
    -------
    step : DWAPlannerStep
    state : DWAPlannerState
        To pass to the next call.

    Raises
    ------
    ConfigError
        If ``odom_pose`` is not three finite numbers or ``target_robot`` not two.

    Examples
    --------
    >>> step, state = dwa_planner_step(None, (2.0, 0.0), DWAPlannerState(), odom_pose=(0, 0, 0))
    >>> step.decision, step.v_m_s, len(state.path) > 1
    ('recovery_rotate', 0.0, True)
    """
    drive = DriveSpec() if drive is None else drive
    pose = np.asarray(odom_pose, dtype=np.float64).ravel()
    memory = update_memory(state.memory, frame_map, target_robot, pose,
                           robot_width_m=config.robot_width_m,
                           target_exclusion_m=config.target_exclusion_m,
                           config=replace(config.memory, map_range_m=max(
                               config.memory.map_range_m, config.map_range_m)))
    state = replace(state, memory=memory)
    target = target_in_robot(memory, pose)
    dc = config.dwa
    if state.arrived or (target is not None and np.hypot(*target) <= dc.d_s
                         + dc.arrive_tolerance_m):
        return (DWAPlannerStep(WheelCommand(0.0, 0.0), 0.0, 0.0, "arrived", "target within d_s",
                               state.path),
                replace(state, arrived=True, velocity=(0.0, 0.0)))
    state = _replanned(state, pose, config)
    if state.mode == "back_off":
        return _back_off(state, pose, drive, config)
    return _track_or_rotate(frame_map, state, pose, target, drive, config)


def _replanned(state: DWAPlannerState, pose: NDArray[np.float64],
               config: DWAPlannerConfig) -> DWAPlannerState:
    """The state with a fresh path when one is due, the path is blocked or the goal moved."""
    goal = goal_odom(state.memory, pose, config.heading_goal_m)
    radius = config.dwa.robot_radius_m + config.dwa.margin_m   # where the DWA's arcs stop
    due = (state.path is None or state.goal_odom is None
           or state.frames_since_plan + 1 >= config.replan_frames
           or np.hypot(goal[0] - state.goal_odom[0], goal[1] - state.goal_odom[1])
           > config.grid.cell_m
           # blocked by a cell's margin: the grid judges a cell by its centre
           or path_blocked(state.path, pose[:2], state.memory.xy,
                           robot_radius_m=radius - config.grid.cell_m, check_m=config.check_m))
    if not due:
        return replace(state, frames_since_plan=state.frames_since_plan + 1)
    grid = cost_grid(state.memory.xy, pose[:2], goal, robot_radius_m=radius, config=config.grid)
    path = plan_path(grid, pose[:2], goal)
    return replace(state, path=path.xy, goal_odom=goal, frames_since_plan=0)


def _local_goal(state: DWAPlannerState, pose: NDArray[np.float64],
                target: tuple[float, float] | None, config: DWAPlannerConfig
                ) -> NDArray[np.float64]:
    """The lookahead point in the robot frame; the goal itself once the path's end is close."""
    assert state.path is not None and state.goal_odom is not None, "_replanned sets both"
    point = world_to_robot_xy(pose, lookahead_point(state.path, pose[:2], config.lookahead_m))[0]
    dc = config.dwa
    if np.hypot(*point) > dc.d_s + dc.arrive_tolerance_m + config.grid.cell_m:
        return point
    # the path ends here (a goal cell next to the robot, or the reachable cell nearest it)
    return world_to_robot_xy(pose, state.goal_odom)[0] if target is None else np.asarray(target)


def _track_or_rotate(
    frame_map: FrameMap | None, state: DWAPlannerState, pose: NDArray[np.float64],
    target: tuple[float, float] | None, drive: DriveSpec, config: DWAPlannerConfig,
) -> tuple[DWAPlannerStep, DWAPlannerState]:
    goal = _local_goal(state, pose, target, config)
    dc = config.dwa
    pts = world_to_robot_xy(pose, state.memory.xy[state.memory.age > 0])  # this frame's: scan
    # no arc of the window reaches farther: the rest cannot change which arcs are admissible
    reach = dc.max_speed_m_s * dc.horizon_s + dc.robot_radius_m + dc.margin_m + 1e-6
    blind = frame_map is not None and stripe_missing(
        frame_map, target, robot_width_m=config.robot_width_m,
        safe_distance_m=config.safe_distance_m, blind=config.blind)
    res = dwa_command(frame_map, goal, state.velocity, memory_robot=pts[np.hypot(*pts.T) < reach],
                      drive=drive, blind=blind, config=dc)
    bearing = float(np.arctan2(goal[1], goal[0]))
    if state.mode == "rotate":
        accelerates = res.v_m_s >= state.velocity[0] + dc.accel_m_s2 * dc.period_s - 1e-9
        if res.n_admissible > 0 and accelerates and abs(bearing) <= config.recovery.aligned_rad:
            return _dwa_step(res, _end_recovery(state, pose), pose, config)
        return _rotate(state, pose, drive, config)
    if res.n_admissible == 0 or _stalled(state, config):
        return _start_recovery(state, pose, bearing, drive, config)
    return _dwa_step(res, state, pose, config)


def _dwa_step(res: DWAResult, state: DWAPlannerState, pose: NDArray[np.float64],
              config: DWAPlannerConfig) -> tuple[DWAPlannerStep, DWAPlannerState]:
    """Drive the DWA's arc; watch progress."""
    rc, anchor = config.recovery, state.stall_anchor
    if anchor is None or np.hypot(pose[0] - anchor[0], pose[1] - anchor[1]) >= rc.stall_m:
        anchor = (float(pose[0]), float(pose[1]), 0)
    else:
        anchor = (anchor[0], anchor[1], anchor[2] + 1)
    level, last = state.level, state.level_anchor
    if last is not None and np.hypot(pose[0] - last[0], pose[1] - last[1]) >= rc.progress_m:
        level, last = 0, None
    step = DWAPlannerStep(res.command, res.v_m_s, res.omega_rad_s, "dwa",
                          f"{res.n_admissible} admissible arcs", state.path)
    return step, replace(state, velocity=(res.v_m_s, res.omega_rad_s), stall_anchor=anchor,
                         level=level, level_anchor=last)


def _stalled(state: DWAPlannerState, config: DWAPlannerConfig) -> bool:
    anchor = state.stall_anchor
    return anchor is not None and anchor[2] * config.dwa.period_s >= config.recovery.stall_s


def _start_recovery(state: DWAPlannerState, pose: NDArray[np.float64], bearing: float,
                    drive: DriveSpec, config: DWAPlannerConfig
                    ) -> tuple[DWAPlannerStep, DWAPlannerState]:
    """The next recovery of the sequence: rotate (even level), back off (odd level)."""
    state = replace(state, level=state.level + 1, stall_anchor=None, turned_rad=0.0,
                    frames_since_plan=config.replan_frames)   # replan next frame
    if state.level % 2 == 0:
        return _back_off(replace(state, mode="back_off", back_from=(float(pose[0]),
                                                                    float(pose[1]))),
                         pose, drive, config)
    return _rotate(replace(state, mode="rotate", turn_sign=1.0 if bearing >= 0 else -1.0),
                   pose, drive, config)


def _end_recovery(state: DWAPlannerState, pose: NDArray[np.float64]) -> DWAPlannerState:
    return replace(state, mode="track", turned_rad=0.0, back_from=None, stall_anchor=None,
                   level_anchor=(float(pose[0]), float(pose[1])))


def _rotate(state: DWAPlannerState, pose: NDArray[np.float64], drive: DriveSpec,
            config: DWAPlannerConfig) -> tuple[DWAPlannerStep, DWAPlannerState]:
    """Turn in place (toward the path when the recovery began); after a full turn, back off."""
    rc = config.recovery
    if state.turned_rad >= rc.turn_rad:
        state = replace(_end_recovery(state, pose), level=state.level + 1, mode="back_off",
                        back_from=(float(pose[0]), float(pose[1])))
        return _back_off(state, pose, drive, config)
    w = rc.turn_rad_s * state.turn_sign
    step = DWAPlannerStep(arc_command(0.0, w, drive=drive), 0.0, w, "recovery_rotate",
                          "no admissible velocity or no progress: rotate in place", state.path)
    return step, replace(state, velocity=(0.0, w),
                         turned_rad=state.turned_rad + rc.turn_rad_s * config.dwa.period_s)


def _back_off(state: DWAPlannerState, pose: NDArray[np.float64], drive: DriveSpec,
              config: DWAPlannerConfig) -> tuple[DWAPlannerStep, DWAPlannerState]:
    """Reverse along the heading until ``back_m`` is covered or a remembered return is behind."""
    rc, dc = config.recovery, config.dwa
    assert state.back_from is not None, "a back-off starts from a position"
    done = np.hypot(pose[0] - state.back_from[0], pose[1] - state.back_from[1]) >= rc.back_m
    behind = world_to_robot_xy(pose, state.memory.xy)
    reach = dc.robot_radius_m + dc.margin_m
    # checked every frame: the back-off stops 10 cm before a remembered return would be within
    # the clearance the DWA keeps
    blocked = np.any((behind[:, 0] < 0) & (behind[:, 0] > -reach - 0.1)
                     & (np.abs(behind[:, 1]) < reach))
    if done or blocked:
        state = replace(_end_recovery(state, pose), frames_since_plan=config.replan_frames)
        step = DWAPlannerStep(WheelCommand(0.0, 0.0), 0.0, 0.0, "recovery_back_off",
                              "backed off" if done else "backing off: a return behind",
                              state.path)
        return step, replace(state, velocity=(0.0, 0.0))
    v = -rc.back_speed_m_s
    step = DWAPlannerStep(arc_command(v, 0.0, drive=drive), v, 0.0, "recovery_back_off",
                          "rotation did not free the way: back off", state.path)
    return step, replace(state, velocity=(v, 0.0))
