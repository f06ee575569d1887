"""The navigation policy: the paper's Table 1, plus what a real robot needs.

:mod:`lasercal.nav.table1` is the obstacle avoidance criterion of "Real-Time Obstacle Avoidance
by Visually Recognizing Laser Patterns" (Table 1) on one frame. It has no plan beyond the frame;
in clutter that makes the robot swing left and right in front of the same obstacle and clip
obstacles that have left the 56 deg field of view. :func:`decide` composes it with a short-lived
map (:mod:`lasercal.nav.memory`), a detour it commits to (:mod:`lasercal.nav.detour`) and, for
a long robot, a check of its corners' sweep when it turns (:mod:`lasercal.nav.sweep`) and a
retrace of its trail when that check wedges it between posts (:mod:`lasercal.nav.retrace`); Table 1
still decides *whether* to avoid, which side it prefers and when a gap is taken, and every
decision keeps its reason and ``d_l, d_r, d_p, d_m``. :class:`PolicyConfig` holds the parts'
configs and the fields they share; :class:`PolicyState` the parts' states.

Two additions live here:

- *Missing stripe is danger*: with the sheet tilted down the floor always returns a stripe, so
  no return in the corridor means a drop-off, a black surface or something too close. The robot
  keeps its heading at reduced speed, then stops, then turns in place until the stripe returns
  (:class:`BlindConfig`). Columns toward the known target are exempt (``target_shadow_m``): a
  green marker returns little of a red laser.
- *The target is no obstacle*: the marker post returns a stripe too; an obstacle whose middle
  lies within ``target_exclusion_m`` of the known target position is left out of Table 1, and
  returns that close to it are not remembered.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError, require_positive
from lasercal.frames import world_to_robot_xy, wrap_angle
from lasercal.nav.control import (
    ControlConfig,
    WheelCommand,
    saturate,
    setpoint_command,
    turn_command,
)
from lasercal.nav.detour import (
    DetourConfig,
    DetourState,
    detour,
    end_detour,
    footprint_blocked,
    side_guard,
    way_is_free,
)
from lasercal.nav.memory import (
    MemoryConfig,
    MemoryState,
    goal_bearing,
    goal_odom,
    points_in_robot,
    remember,
    target_in_robot,
    update_memory,
)
from lasercal.nav.global_planner import cost_grid, lookahead_point, plan_path
from lasercal.nav.kinematics import DriveSpec, wheel_speeds
from lasercal.nav.retrace import (
    RetraceConfig,
    RetraceState,
    record_pose,
    retrace_step,
    watch_rocking,
    wedge_points,
)
from lasercal.nav.sweep import SweepConfig, sweep_guard
from lasercal.nav.table1 import Decision, NavDecision, Table1Config, table1_decision
from lasercal.sensing.localmap import FrameMap, Obstacle

# Decision and NavDecision are Table 1's, re-exported: they are what decide returns
__all__ = ["BlindConfig", "Decision", "NavDecision", "PolicyConfig", "PolicyState", "decide",
           "stripe_missing", "wheel_command"]


@dataclass(frozen=True)
class BlindConfig:
    """What the robot does while the stripe is missing ahead (module docstring).

    Parameters
    ----------
    fraction : float
        Fraction of corridor scan columns without any return that counts as a missing stripe.
    slow_frames, stop_frames : int
        Frames of missing stripe after which the robot stops (slow before), then turns in place.
    speed_scale : float
        Forward-speed factor while slowing, in [0, 1].
    target_shadow_m : float
        Half-width around the known target whose scan columns may lack a return (the marker
        is dark to the laser) without counting as a missing stripe.
    """

    fraction: float = 0.5
    slow_frames: int = 5
    stop_frames: int = 15
    speed_scale: float = 0.3
    target_shadow_m: float = 0.15

    def __post_init__(self) -> None:
        if not 0.0 <= self.speed_scale <= 1.0:
            raise ConfigError("BlindConfig.speed_scale: expected a value in [0, 1], got "
                              f"{self.speed_scale}")


@dataclass(frozen=True)
class PolicyConfig:
    """The parts' configs and the fields they share.

    Parameters
    ----------
    robot_width_m : float
        Robot width: a gap must be wider (Table 1), and the corridors of the detour and the
        footprint checks are as wide plus their margins.
    robot_length_m : float or None
        Robot length, for the sweep of its corners when it turns (:mod:`lasercal.nav.sweep`);
        None: a round robot.
    d_s : float
        Stop this far short of the target (eq 22, Fig. 10).
    arrive_tolerance_m : float
        Arrived when the target is within ``d_s + arrive_tolerance_m``.
    cruise_wheel_speed_rad_s : float
        Wheel speed when keeping the heading (6 rad/s = 0.3 m/s with b = 0.05 m).
    target_exclusion_m : float
        Obstacles whose middle is this close to the known target are the target itself, and
        returns this close to it are not remembered.
    table1 : Table1Config
        Table 1's safe distance, corridor and gap margins.
    memory : MemoryConfig
        Horizon of the obstacle memory.
    detour : DetourConfig
        The committed detour and the footprint checks.
    blind : BlindConfig
        The handling of a missing stripe.
    sweep : SweepConfig
        The check of a turn's sweep (with ``robot_length_m``).
    retrace : RetraceConfig
        When the sweep check wedges the robot, and how far it retraces its trail.
    """

    robot_width_m: float = 0.40
    robot_length_m: float | None = None
    d_s: float = 0.3
    arrive_tolerance_m: float = 0.05
    cruise_wheel_speed_rad_s: float = 6.0
    target_exclusion_m: float = 0.3
    table1: Table1Config = field(default_factory=Table1Config)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    detour: DetourConfig = field(default_factory=DetourConfig)
    blind: BlindConfig = field(default_factory=BlindConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)
    retrace: RetraceConfig = field(default_factory=RetraceConfig)

    def __post_init__(self) -> None:
        require_positive(self, "robot_width_m", "cruise_wheel_speed_rad_s")
        if self.d_s < 0:
            raise ConfigError(f"PolicyConfig.d_s: expected >= 0, got {self.d_s}")
        if self.robot_length_m is not None and not self.robot_length_m > 0:
            raise ConfigError(f"PolicyConfig.robot_length_m: expected > 0 or None, got "
                              f"{self.robot_length_m}")


@dataclass(frozen=True)
class PolicyState:
    """What the policy remembers between frames (start with ``PolicyState()``).

    Parameters
    ----------
    memory : MemoryState
        Obstacle returns, target and start heading in the odometry frame.
    detour : DetourState
        The detour in progress, or the last one's side.
    blind_frames : int
        Consecutive frames with a missing stripe.
    arrived : bool
        The target was reached; the robot stays stopped.
    sweep_turn : float
        The turn the sweep guard imposed last frame (+1 left, -1 right, 0 none).
    retrace : RetraceState
        The trail of odometry poses, the rocking counted, a retrace in progress.
    """

    memory: MemoryState = field(default_factory=MemoryState)
    detour: DetourState = field(default_factory=DetourState)
    blind_frames: int = 0
    arrived: bool = False
    sweep_turn: float = 0.0
    retrace: RetraceState = field(default_factory=RetraceState)


def decide(
    frame_map: FrameMap | None,
    target_robot: ArrayLike | None,
    state: PolicyState,
    *,
    odom_pose: ArrayLike,
    config: PolicyConfig = PolicyConfig(),
) -> tuple[NavDecision, PolicyState]:
    """One frame of the navigation policy: Table 1 with memory, a committed detour, blind handling.

    Parameters
    ----------
    frame_map : lasercal.sensing.localmap.FrameMap or None
        This frame's local map; None when no stripe was detected at all (treated as danger).
    target_robot : (2,) float array or None
        The target's floor position ``(x, y)`` in the robot frame if seen this frame.
    state : PolicyState
        The previous frame's state (``PolicyState()`` at the start).
    odom_pose : (3,) float array
        Dead-reckoned pose ``(x, y, theta)`` used to remember the target, the obstacles and the
        travel.
    config : PolicyConfig

    Returns
    -------
    decision : NavDecision
    state : PolicyState
        To pass to the next call.

    Raises
    ------
    ConfigError
        If ``odom_pose`` is not three finite numbers or ``target_robot`` not two.

    Notes
    -----
    Table 1 and its reading are in :mod:`lasercal.nav.table1` and ``docs/paper-errata.md``.

    Examples
    --------
    >>> d, state = decide(None, None, PolicyState(), odom_pose=(0.0, 0.0, 0.0))
    >>> d.reason, d.forward_scale
    ('no stripe detected: keep heading, slow down', 0.3)
    """
    pose = np.asarray(odom_pose, dtype=np.float64).ravel()
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ConfigError(f"odom_pose: expected (x, y, theta) finite, got {odom_pose!r}")
    memory = update_memory(state.memory, frame_map, target_robot, pose,
                           robot_width_m=config.robot_width_m,
                           target_exclusion_m=config.target_exclusion_m, config=config.memory)
    state = replace(state, memory=memory)
    goal = target_in_robot(memory, pose)
    if state.retrace.retracing:
        back, trail = retrace_step(state.retrace, pose)
        if back is not None:
            return back, replace(state, retrace=trail)
        state = replace(state, retrace=replace(trail, guided_m=config.retrace.guide_m))
    state = replace(state, retrace=record_pose(state.retrace, pose, config.retrace))
    if state.arrived or (goal is not None and np.hypot(*goal) <= config.d_s
                         + config.arrive_tolerance_m):
        return (NavDecision(Decision.ARRIVED, "target within d_s", goal_robot=goal,
                            forward_scale=0.0), replace(state, arrived=True))
    if frame_map is None:
        return _blind_decision(state, goal, config, "no stripe detected")
    dark = _dark_corridor(frame_map, goal, robot_width_m=config.robot_width_m,
                          safe_distance_m=config.table1.safe_distance_m, blind=config.blind)
    if _too_dark(dark, config.blind):
        return _blind_decision(state, goal, config, "no stripe in the corridor ahead (" + (
            f"{dark[0]} of its {dark[1]} scan columns dark)" if dark[1] else "no scan columns)"))
    obstacles = _not_target(frame_map.obstacles, goal, config)
    raw = table1_decision(obstacles, robot_width_m=config.robot_width_m, config=config.table1)
    pts, unseen = points_in_robot(memory, pose)
    planned = _planned_way(memory, pose, config) if state.retrace.guided_m > 0 else None
    decision, detour_state = _avoid(raw, state.detour, goal, pose, pts, memory, config, planned)
    decision = side_guard(decision, pts[unseen], robot_width_m=config.robot_width_m,
                          config=config.detour)
    decision, held, stopped = sweep_guard(decision, pts, state.sweep_turn,
                                          robot_width_m=config.robot_width_m,
                                          robot_length_m=config.robot_length_m,
                                          config=config.sweep)
    trail, wedged = watch_rocking(state.retrace, pose, started=held != 0 and not state.sweep_turn,
                                  stopped=stopped, config=config.retrace)
    state = replace(state, detour=detour_state, blind_frames=0, sweep_turn=held, retrace=trail)
    if wedged:  # only the sweep guard's turns and stops wedge: a robot of known length
        return _wedged(state, pose, config)
    return decision, state


def _wedged(state: PolicyState, pose: NDArray[np.float64], config: PolicyConfig
            ) -> tuple[NavDecision, PolicyState]:
    """Remember where the robot is wedged, and take the first step of the retrace."""
    assert config.robot_length_m is not None, "the sweep guard acts only with a length"
    mark = wedge_points(pose, robot_width_m=config.robot_width_m,
                        robot_length_m=config.robot_length_m, config=config.retrace)
    state = replace(state, memory=remember(state.memory, mark), sweep_turn=0.0)
    back, trail = retrace_step(state.retrace, pose)
    state = replace(state, retrace=trail)
    if back is None:  # no trail behind: the first frame
        return NavDecision(Decision.KEEP_HEADING, "wedged, no trail to retrace: stopped",
                           forward_scale=0.0), state
    return back, state


def _avoid(raw: NavDecision, state: DetourState, goal: tuple[float, float] | None,
           pose: NDArray[np.float64], pts: NDArray[np.float64], memory: MemoryState,
           config: PolicyConfig, planned: tuple[float, float] | None = None
           ) -> tuple[NavDecision, DetourState]:
    """Table 1's gap, the free way to the goal, or a committed detour.

    After a retrace (``planned``: the planned path's bearing and distance) the path's way
    instead of the goal's, and no gap.
    """
    width, cfg = config.robot_width_m, config.detour
    if planned is not None:
        bearing, dist = planned
        if raw.kind is Decision.KEEP_HEADING and way_is_free(state, pts, bearing, dist,
                                                             robot_width_m=width, config=cfg):
            if footprint_blocked(pts, robot_width_m=width, config=cfg):
                kind = Decision.TURN_LEFT if bearing > 0 else Decision.TURN_RIGHT
                return NavDecision(kind, "after a retrace, planned way clear, footprint not: "
                                   "turn in place", forward_scale=0.0), state
            return NavDecision(Decision.KEEP_HEADING, "after a retrace: along the planned path",
                               heading_error=bearing), state
        return detour(raw, state, bearing=bearing, odom_pose=pose, pts=pts, robot_width_m=width,
                      config=cfg)
    if raw.kind is Decision.PASS_GAP and not footprint_blocked(pts, robot_width_m=width,
                                                               config=cfg):
        return raw, end_detour(state, pose, clear=False)
    bearing, dist = goal_bearing(memory, goal, pose)
    if raw.kind is Decision.KEEP_HEADING and way_is_free(state, pts, bearing, dist,
                                                         robot_width_m=width, config=cfg):
        return _free_decision(state, goal, bearing, pose, pts, config)
    return detour(raw, state, bearing=bearing, odom_pose=pose, pts=pts, robot_width_m=width,
                  config=cfg)


def _planned_way(memory: MemoryState, pose: NDArray[np.float64], config: PolicyConfig
                 ) -> tuple[float, float]:
    """Bearing and distance (robot frame) of the shortest path's point ``lookahead_m`` ahead.

    The path runs through the remembered map to the target, or without one 5 m along the
    pre-determined direction (:mod:`lasercal.nav.retrace`).
    """
    rc = config.retrace
    goal_xy = goal_odom(memory, pose, 5.0)
    grid = cost_grid(memory.xy, pose[:2], goal_xy,
                     robot_radius_m=config.robot_width_m / 2 + rc.clearance_m)
    path = plan_path(grid, pose[:2], goal_xy)
    x, y = world_to_robot_xy(pose, [lookahead_point(path.xy, pose[:2], rc.lookahead_m)])[0]
    return float(np.arctan2(y, x)), float(np.hypot(x, y))


def _free_decision(
    state: DetourState, goal: tuple[float, float] | None, bearing: float,
    pose: NDArray[np.float64], pts: NDArray[np.float64], config: PolicyConfig
) -> tuple[NavDecision, DetourState]:
    """Nothing in front and the way to the goal clear: end a detour, clear, go to the goal."""
    if state.side is not None:
        state = end_detour(state, pose, clear=True)
    blocked = footprint_blocked(pts, robot_width_m=config.robot_width_m, config=config.detour)
    if state.clear_from is not None:
        travelled = float(np.hypot(pose[0] - state.clear_from[0], pose[1] - state.clear_from[1]))
        if travelled < config.detour.clear_hold_m and not blocked:
            return NavDecision(Decision.KEEP_HEADING, "clearing the obstacle: keep heading"), state
        state = replace(state, clear_from=None)
    if blocked:   # the footprint would clip a point: face the goal first
        kind = Decision.TURN_LEFT if bearing > 0 else Decision.TURN_RIGHT
        return NavDecision(kind, "way to the goal clear, footprint not: turn in place",
                           forward_scale=0.0), state
    if goal is not None:
        return (NavDecision(Decision.GO_TO_TARGET, "path clear, target known", goal_robot=goal,
                            d_s=config.d_s), state)
    return NavDecision(Decision.KEEP_HEADING, "path clear, no target known: pre-determined "
                       "direction", heading_error=bearing), state


def _not_target(obstacles: Sequence[Obstacle], goal: tuple[float, float] | None,
                config: PolicyConfig) -> list[Any]:
    """The obstacles that are not the target post itself."""
    if goal is None:
        return list(obstacles)
    return [o for o in obstacles if np.hypot(o.near_m - goal[0], (o.left_m + o.right_m) / 2
                                             - goal[1]) > config.target_exclusion_m]


def stripe_missing(frame_map: FrameMap, goal: tuple[float, float] | None, *,
                   robot_width_m: float, safe_distance_m: float,
                   blind: BlindConfig = BlindConfig()) -> bool:
    """No return in the robot's corridor: a drop-off, a black surface or something too close.

    More than ``blind.fraction`` of the scan columns in the corridor (the robot's width, out to
    the free range or ``safe_distance_m``) have no return. Columns toward the known target are
    left out: the marker's colour reflects little of a red laser, so the post itself is a
    legitimate hole in the stripe.

    Parameters
    ----------
    frame_map : lasercal.sensing.localmap.FrameMap
    goal : (2,) tuple or None
        The known target, robot frame, metres.
    robot_width_m, safe_distance_m : float
    blind : BlindConfig

    Returns
    -------
    bool
    """
    return _too_dark(_dark_corridor(frame_map, goal, robot_width_m=robot_width_m,
                                    safe_distance_m=safe_distance_m, blind=blind), blind)


def _too_dark(dark: tuple[int, int], blind: BlindConfig) -> bool:
    """More than ``blind.fraction`` of the corridor's columns dark (:func:`_dark_corridor`)."""
    return dark[0] > blind.fraction * dark[1]


def _dark_corridor(frame_map: FrameMap, goal: tuple[float, float] | None, *,
                   robot_width_m: float, safe_distance_m: float,
                   blind: BlindConfig) -> tuple[int, int]:
    """Scan columns of the corridor without a return, and the corridor's columns.

    See :func:`stripe_missing`. ``(1, 0)`` for a scan without columns (dark at any fraction),
    ``(0, 0)`` when every corridor column is toward the target (not dark).
    """
    bearing = np.asarray(frame_map.scan_bearing_rad, dtype=np.float64)
    hit = np.asarray(frame_map.scan_hit, dtype=bool)
    if bearing.size == 0:
        return 1, 0
    reach = max(float(frame_map.free_range_m), safe_distance_m)
    if not np.isfinite(reach):
        reach = safe_distance_m
    # array methods, not np.any & co.: this runs every frame and their wrappers cost more
    corridor = np.abs(np.tan(bearing.clip(-1.5, 1.5))) * reach <= robot_width_m / 2
    if not corridor.any():
        corridor = np.abs(bearing) <= np.abs(bearing).min() + 1e-9
    if goal is not None and np.hypot(*goal) > 1e-6:
        half = np.arctan2(blind.target_shadow_m, np.hypot(*goal))
        corridor &= np.abs(wrap_angle(bearing - np.arctan2(goal[1], goal[0]))) > half
        if not corridor.any():
            return 0, 0
    return int((~hit[corridor]).sum()), int(corridor.sum())


def _blind_decision(
    state: PolicyState, goal: tuple[float, float] | None, config: PolicyConfig, why: str
) -> tuple[NavDecision, PolicyState]:
    n, blind = state.blind_frames + 1, config.blind
    state = replace(state, blind_frames=n)
    if n <= blind.slow_frames:
        return NavDecision(Decision.KEEP_HEADING, f"{why}: keep heading, slow down",
                           forward_scale=blind.speed_scale), state
    if n <= blind.stop_frames:
        return NavDecision(Decision.KEEP_HEADING, f"{why}: stopped", forward_scale=0.0), state
    direction = state.detour.side or ("right" if goal is not None and goal[1] < 0 else "left")
    kind = Decision.TURN_LEFT if direction == "left" else Decision.TURN_RIGHT
    return (NavDecision(kind, f"{why}: turn in place", forward_scale=0.0),
            replace(state, detour=replace(state.detour, side=direction)))


def wheel_command(
    decision: NavDecision,
    *,
    config: PolicyConfig = PolicyConfig(),
    control: ControlConfig | None = None,
    drive: DriveSpec | None = None,
    period_s: float = 1.0 / 30.0,
) -> WheelCommand:
    """Wheel speeds for a decision: eq 21 for turns, eq 22 for set points, straight otherwise.

    A ``retrace`` decision's arc is driven exactly over ``period_s`` (slower, along the same
    arc, where the wheel-speed limit requires).

    Parameters
    ----------
    decision : NavDecision
    config : PolicyConfig
        For the cruise speed of ``keep_heading``.
    control : ControlConfig, optional
        Gains and wheel-speed limit (``ControlConfig()`` by default).
    drive : DriveSpec, optional
        Wheel radius and half axle, for a ``retrace`` arc (``DriveSpec()`` by default).
    period_s : float
        The control period a command holds, seconds, for a ``retrace`` arc.

    Returns
    -------
    WheelCommand

    Examples
    --------
    >>> wheel_command(NavDecision(Decision.ARRIVED, "done"))
    WheelCommand(omega_l=0.0, omega_r=0.0)
    """
    control = ControlConfig() if control is None else control
    k = decision.kind
    if k is Decision.ARRIVED:
        return WheelCommand(0.0, 0.0)
    if decision.arc is not None:
        return saturate(*wheel_speeds(decision.arc[0] / period_s, decision.arc[1] / period_s,
                                      drive=DriveSpec() if drive is None else drive),
                        control.max_wheel_speed_rad_s)
    if k in (Decision.TURN_LEFT, Decision.TURN_RIGHT):
        side: Literal["left", "right"] = "left" if k is Decision.TURN_LEFT else "right"
        return turn_command(side, config=control, forward_scale=decision.forward_scale)
    if k in (Decision.PASS_GAP, Decision.GO_TO_TARGET) and decision.goal_robot is not None:
        return setpoint_command(decision.goal_robot, d_s=decision.d_s, config=control,
                                speed_scale=decision.forward_scale)
    w = min(config.cruise_wheel_speed_rad_s, control.max_wheel_speed_rad_s)
    fwd, turn = w * decision.forward_scale, control.g4 * decision.heading_error
    return saturate(fwd - turn, fwd + turn, control.max_wheel_speed_rad_s)
