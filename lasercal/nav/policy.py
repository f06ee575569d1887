"""The obstacle avoidance criterion of the paper (Table 1), plus what a real robot needs.

Table 1 (``../shared/paper-notes.md``): with no obstacle within the safe distance, keep the
heading or go to the target when it is known; otherwise compute per obstacle the lateral
distances ``d_l, d_r`` of its left and right sides, take ``d̄_l`` of the leftmost obstacle and
``d̄_r`` of the rightmost, and for each adjacent pair the free width ``d_p`` and the lateral
distance ``d_m`` to its midpoint; pass a gap (virtual target at its midpoint, eq 22) if some
``d_p >`` robot width with ``d_m < d̄_l`` and ``d_m < d̄_r``, else turn right if ``d̄_l >= d̄_r``,
else left (eq 21).

Signs and magnitudes. Obstacle sides are robot-frame ``y`` (left positive, ``left_m >= right_m``).
``d̄_l = left_m`` of the leftmost obstacle is the sideways shift the robot needs to clear
everything on the left, and ``d̄_r = -right_m`` of the rightmost the shift to clear on the right:
both are positive when the obstacles straddle the centre line, and a negative value means that
side is already clear. ``d_p`` is a width (``>= 0``) and ``d_m = |y_mid|``. So "turn right if
``d̄_l >= d̄_r``" reads: go round on the side that needs the shorter detour.

Additions, each a field of :class:`PolicyConfig`:

- *Cut sides*: an obstacle side cut by the image edge (paper Sec 5: "calculated from what the
  vision system can observe") may continue beyond it, so its detour counts as unbounded in the
  comparison and a turn in progress is kept; a wall filling the view otherwise makes the robot
  swing left and right in front of it.
- *Front corridor*: only obstacles within the safe distance that overlap the robot's swept
  corridor ``|y| <= width/2 + corridor_margin_m`` trigger avoidance (Table 1's "in front"); all
  obstacles within the safe distance enter ``d̄_l, d̄_r`` and the gaps.
- *Hysteresis*: a turn keeps its direction unless the other side wins by ``hysteresis_m``;
  without it a symmetric obstacle flips the choice every frame.
- *Pre-determined direction*: Table 1's "continue along the current or a pre-determined
  direction" is the heading the robot started with (odometry), steered back to with eq 22's
  heading term while no target is known; without it a robot that turned away from an obstacle
  never looks toward a target it has not yet seen.
- *Obstacle memory*: the camera sees about 28 deg either side, so an obstacle being passed
  leaves the view long before it is behind the robot. Obstacle returns of the last
  ``memory_frames`` frames within ``memory_range_m`` are kept in the odometry frame; before
  turning back toward the goal the robot checks that the straight segment of ``guard_length_m``
  toward it clears every remembered point now out of view by half its width plus
  ``guard_margin_m``, and otherwise keeps its heading (or, if that is blocked too, turns in
  place). Points in view are left to Table 1.
- *Clearing*: after an avoidance turn the robot keeps its heading for ``clear_hold_m`` of travel
  before it turns back to the target, so the obstacle it just left the view of is not clipped.
- *Target memory*: the target's position is kept in the odometry frame and used while it is out
  of view (turned away, or too close for the camera to see its foot).
- *Missing stripe is danger*: with the sheet tilted down the floor always returns a stripe, so
  no return in the corridor means a drop-off, a black surface or something too close. The robot
  keeps its heading at reduced speed, then stops, then turns in place until the stripe returns.
  Columns toward the known target are exempt (``target_shadow_m``): a green marker returns
  little of a red laser.
- *Close obstacle*: a front obstacle nearer than ``stop_distance_m`` makes the turn one in place.
- *The target is no obstacle*: the marker post returns a stripe too; an obstacle whose middle
  lies within ``target_exclusion_m`` of the known target position is left out of Table 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from lasercal.nav.control import (
    ControlConfig,
    WheelCommand,
    saturate,
    setpoint_command,
    turn_command,
)

__all__ = [
    "Decision",
    "NavDecision",
    "PolicyConfig",
    "PolicyState",
    "decide",
    "table1",
    "wheel_command",
]


class Decision(StrEnum):
    """What the robot does this frame."""

    KEEP_HEADING = "keep_heading"
    PASS_GAP = "pass_gap"
    TURN_LEFT = "turn_left"
    TURN_RIGHT = "turn_right"
    GO_TO_TARGET = "go_to_target"
    ARRIVED = "arrived"


class _ObstacleLike(Protocol):
    left_m: float
    right_m: float
    near_m: float
    left_cut: bool
    right_cut: bool


@dataclass(frozen=True)
class PolicyConfig:
    """Parameters of Table 1 and of the additions (module docstring).

    Parameters
    ----------
    robot_width_m : float
        Robot width: a gap must be wider (Table 1).
    safe_distance_m : float
        Obstacles nearer than this (forward distance ``near_m``) trigger avoidance.
    d_s : float
        Stop this far short of the target (eq 22, Fig. 10).
    corridor_margin_m : float
        Added to half the width to decide whether an obstacle is "in front".
    gap_margin_m : float
        A gap must exceed ``robot_width_m + gap_margin_m``: an obstacle's side seen by the stripe
        is where the sheet grazes it, so a round obstacle is a little wider than it looks.
    gap_lookahead_m : float
        The virtual target sits this far beyond the nearer gap edge, on the gap's midline.
    hysteresis_m : float
        The turn direction flips only if the other side's detour is shorter by this much.
    clear_hold_m : float
        Travel with the heading kept after an avoidance turn, metres.
    stop_distance_m : float
        A front obstacle nearer than this: turn in place.
    blind_fraction : float
        Fraction of corridor scan columns without any return that counts as a missing stripe.
    blind_slow_frames, blind_stop_frames : int
        Frames of missing stripe after which the robot stops (slow before), then turns in place.
    blind_speed_scale : float
        Forward-speed factor while slowing for a missing stripe.
    cruise_wheel_speed_rad_s : float
        Wheel speed when keeping the heading (6 rad/s = 0.3 m/s with b = 0.05 m).
    arrive_tolerance_m : float
        Arrived when the target is within ``d_s + arrive_tolerance_m``.
    target_exclusion_m : float
        Obstacles whose middle is this close to the known target are the target itself.
    memory_frames, memory_stride : int
        Frames an obstacle return is remembered; keep every ``memory_stride``-th scan column.
    memory_range_m : float
        Remembered points farther than this from the robot are forgotten.
    guard_length_m, guard_margin_m : float
        The segment checked toward the goal, and the clearance beyond half the width.
    target_shadow_m : float
        Half-width around the known target whose scan columns may lack a return (the marker
        is dark to the laser) without counting as a missing stripe.
    """

    robot_width_m: float = 0.40
    safe_distance_m: float = 0.8
    d_s: float = 0.3
    corridor_margin_m: float = 0.05
    gap_margin_m: float = 0.05
    gap_lookahead_m: float = 0.4
    hysteresis_m: float = 0.25
    clear_hold_m: float = 0.3
    stop_distance_m: float = 0.3
    blind_fraction: float = 0.5
    blind_slow_frames: int = 5
    blind_stop_frames: int = 15
    blind_speed_scale: float = 0.3
    cruise_wheel_speed_rad_s: float = 6.0
    arrive_tolerance_m: float = 0.05
    target_exclusion_m: float = 0.3
    target_shadow_m: float = 0.15
    memory_frames: int = 90
    memory_stride: int = 4
    memory_range_m: float = 1.2
    guard_length_m: float = 0.45
    guard_margin_m: float = 0.08

    def __post_init__(self) -> None:
        for name in ("robot_width_m", "safe_distance_m", "cruise_wheel_speed_rad_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PolicyConfig.{name}: expected > 0, got {getattr(self, name)}")
        if not 0.0 <= self.blind_speed_scale <= 1.0:
            raise ValueError("PolicyConfig.blind_speed_scale: expected a value in [0, 1]")
        if self.d_s < 0 or self.hysteresis_m < 0 or self.clear_hold_m < 0:
            raise ValueError("PolicyConfig: d_s, hysteresis_m and clear_hold_m must be >= 0")


@dataclass(frozen=True)
class PolicyState:
    """What the policy remembers between frames (start with ``PolicyState()``).

    Parameters
    ----------
    turn : {"left", "right"} or None
        Direction of the current or last avoidance turn.
    turn_frames : int
        Frames the current turn has lasted.
    clear_from : (2,) tuple or None
        Odometry position where the last avoidance ended (heading kept from there).
    target_odom : (2,) tuple or None
        Last known target position in the odometry frame, metres.
    blind_frames : int
        Consecutive frames with a missing stripe.
    heading_odom : float or None
        The pre-determined direction (odometry heading at the first call, radians).
    memory_xy : (M, 2) float array
        Remembered obstacle returns, odometry frame, metres (treat as read-only).
    memory_age : (M,) int array
        Frames since each was seen.
    view_rad : (2,) tuple
        Bearings of the field of view's edges in the last frame (right, left), radians.
    arrived : bool
        The target was reached; the robot stays stopped.
    """

    turn: str | None = None
    turn_frames: int = 0
    clear_from: tuple[float, float] | None = None
    target_odom: tuple[float, float] | None = None
    blind_frames: int = 0
    heading_odom: float | None = None
    memory_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    memory_age: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int_), repr=False)
    view_rad: tuple[float, float] = (0.0, 0.0)
    arrived: bool = False


@dataclass(frozen=True)
class NavDecision:
    """One frame's decision with its reason and the quantities it used.

    Parameters
    ----------
    kind : Decision
    reason : str
        Human-readable why, naming the rule that fired.
    d_l_bar, d_r_bar : float
        Table 1's ``d̄_l``, ``d̄_r`` (signed shifts to clear left and right, metres); NaN if no
        obstacle was considered.
    d_p, d_m : float
        Width of the chosen (or best) gap and the lateral distance to its midpoint; NaN if none.
    goal_robot : (2,) tuple or None
        Set point of eq 22 in the robot frame (target or virtual gap target).
    d_s : float
        Stop distance for the set point (``d_s`` for the target, 0 for a gap).
    forward_scale : float
        Factor on the forward part of the command (slow-down, stop, turn in place).
    sides : tuple of (d_l, d_r)
        Per considered obstacle, ``(left_m, right_m)``, left to right.
    any_cut : bool
        A considered obstacle was cut by the image edge, so ``d̄`` is a lower bound (paper Sec 5).
    heading_error : float
        For ``keep_heading``: the pre-determined direction minus the current heading, radians.
    """

    kind: Decision
    reason: str
    d_l_bar: float = float("nan")
    d_r_bar: float = float("nan")
    d_p: float = float("nan")
    d_m: float = float("nan")
    goal_robot: tuple[float, float] | None = None
    d_s: float = 0.0
    forward_scale: float = 1.0
    sides: tuple[tuple[float, float], ...] = field(default_factory=tuple)
    any_cut: bool = False
    heading_error: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view (NaN as None)."""
        def num(x: float) -> float | None:
            return None if not np.isfinite(x) else round(float(x), 4)

        return {
            "decision": self.kind.value, "reason": self.reason, "d_l_bar": num(self.d_l_bar),
            "d_r_bar": num(self.d_r_bar), "d_p": num(self.d_p), "d_m": num(self.d_m),
            "goal_robot": None if self.goal_robot is None else [num(v) for v in self.goal_robot],
            "forward_scale": num(self.forward_scale), "any_cut": self.any_cut,
        }


def table1(
    obstacles: tuple[_ObstacleLike, ...] | list[_ObstacleLike],
    *,
    config: PolicyConfig = PolicyConfig(),
) -> NavDecision:
    """Table 1 on one frame's obstacles, without memory: pass a gap, turn, or keep the heading.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        ``lasercal.localmap.Obstacle``-like: ``left_m >= right_m`` (robot y, left positive),
        ``near_m`` forward distance, ``left_cut``/``right_cut``.
    config : PolicyConfig

    Returns
    -------
    NavDecision
        ``keep_heading`` when nothing in front is within the safe distance; else ``pass_gap``
        with the virtual target, or ``turn_left``/``turn_right`` (the raw Table 1 choice).

    Examples
    --------
    >>> from types import SimpleNamespace as O
    >>> ob = O(left_m=0.3, right_m=-0.1, near_m=0.6, left_cut=False, right_cut=False)
    >>> table1([ob]).kind.value  # clearing on the right needs 0.1 m, on the left 0.3 m
    'turn_right'
    """
    near = sorted((o for o in obstacles if o.near_m < config.safe_distance_m),
                  key=lambda o: -(o.left_m + o.right_m))
    half = config.robot_width_m / 2 + config.corridor_margin_m
    front = [o for o in near if o.right_m <= half and o.left_m >= -half]
    if not front:
        return NavDecision(Decision.KEEP_HEADING, "no obstacle in front within the safe distance")
    d_l_bar, d_r_bar = float(near[0].left_m), float(-near[-1].right_m)
    sides = tuple((float(o.left_m), float(o.right_m)) for o in near)
    any_cut = bool(near[0].left_cut or near[-1].right_cut)
    common = dict(d_l_bar=d_l_bar, d_r_bar=d_r_bar, sides=sides, any_cut=any_cut)
    # A side cut by the image edge continues beyond it for all we know: its detour is unbounded.
    eff_l = np.inf if near[0].left_cut else d_l_bar
    eff_r = np.inf if near[-1].right_cut else d_r_bar
    gap = _best_gap(near, eff_l, eff_r, config)
    if gap is not None:
        d_p, y_mid, x_goal = gap
        return NavDecision(Decision.PASS_GAP,
                           f"gap {d_p:.2f} m > width, midpoint {abs(y_mid):.2f} m inside both"
                           " sides",
                           d_p=d_p, d_m=abs(y_mid), goal_robot=(x_goal, y_mid), **common)
    cut = " (cut side: unbounded)" if any_cut else ""
    if eff_l >= eff_r:
        return NavDecision(Decision.TURN_RIGHT, f"d_l {d_l_bar:.2f} >= d_r {d_r_bar:.2f} m{cut}",
                           **common)
    return NavDecision(Decision.TURN_LEFT, f"d_l {d_l_bar:.2f} < d_r {d_r_bar:.2f} m{cut}",
                       **common)


def _best_gap(
    near: list[_ObstacleLike], d_l_bar: float, d_r_bar: float, config: PolicyConfig
) -> tuple[float, float, float] | None:
    """Passable gap between adjacent obstacles nearest the centre line: (d_p, y_mid, x_goal)."""
    best: tuple[float, float, float] | None = None
    for a, b in zip(near[:-1], near[1:], strict=True):  # a is left of b
        d_p = float(a.right_m - b.left_m)
        y_mid = float(a.right_m + b.left_m) / 2
        ok = d_p > config.robot_width_m + config.gap_margin_m
        if ok and abs(y_mid) < d_l_bar and abs(y_mid) < d_r_bar:
            x_goal = float(max(a.near_m, b.near_m)) + config.gap_lookahead_m
            if best is None or abs(y_mid) < abs(best[1]):
                best = (d_p, y_mid, x_goal)
    return best


def decide(
    frame_map: Any | None,
    target_robot: ArrayLike | None,
    state: PolicyState,
    *,
    odom_pose: ArrayLike,
    config: PolicyConfig = PolicyConfig(),
) -> tuple[NavDecision, PolicyState]:
    """One frame of the navigation policy: Table 1 with memory, hysteresis and blind handling.

    Parameters
    ----------
    frame_map : lasercal.localmap.FrameMap or None
        This frame's local map; None when no stripe was detected at all (treated as danger).
    target_robot : (2,) float array or None
        The target's floor position ``(x, y)`` in the robot frame if seen this frame.
    state : PolicyState
        The previous frame's state (``PolicyState()`` at the start).
    odom_pose : (3,) float array
        Dead-reckoned pose ``(x, y, theta)`` used to remember the target and the clearing travel.
    config : PolicyConfig

    Returns
    -------
    decision : NavDecision
    state : PolicyState
        To pass to the next call.

    Raises
    ------
    ValueError
        If ``odom_pose`` is not three finite numbers.

    Notes
    -----
    Table 1 and its reading are in the module docstring and ``../shared/paper-notes.md``.
    """
    pose = np.asarray(odom_pose, dtype=np.float64).ravel()
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"odom_pose: expected (x, y, theta) finite, got {odom_pose}")
    if state.heading_odom is None:
        state = replace(state, heading_odom=float(pose[2]))
    state = _remember_target(state, target_robot, pose)
    goal = _target_in_robot(state, pose)
    state = _remember_obstacles(state, frame_map, pose, goal, config)
    if state.arrived or (goal is not None and np.hypot(*goal) <= config.d_s
                         + config.arrive_tolerance_m):
        return (NavDecision(Decision.ARRIVED, "target within d_s", goal_robot=goal,
                            forward_scale=0.0), replace(state, arrived=True))
    if _is_blind(frame_map, config, goal):
        return _blind_decision(state, goal, config)
    state = replace(state, blind_frames=0)
    raw = table1(_not_target(frame_map.obstacles, goal, config), config=config)
    if raw.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT):
        return _turn_with_hysteresis(raw, state, frame_map, config)
    if raw.kind is Decision.PASS_GAP:
        return raw, replace(state, turn=None, turn_frames=0, clear_from=None)
    return _free_decision(state, goal, pose, config)


def _not_target(obstacles: Any, goal: tuple[float, float] | None,
                config: PolicyConfig) -> list[Any]:
    """The obstacles that are not the target post itself."""
    if goal is None:
        return list(obstacles)
    return [o for o in obstacles if np.hypot(o.near_m - goal[0], (o.left_m + o.right_m) / 2
                                             - goal[1]) > config.target_exclusion_m]


def _remember_obstacles(state: PolicyState, frame_map: Any | None, pose: np.ndarray,
                        goal: tuple[float, float] | None, config: PolicyConfig) -> PolicyState:
    xy, age = state.memory_xy, state.memory_age + 1
    keep = (age < config.memory_frames) & (
        np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1]) < config.memory_range_m)
    xy, age = xy[keep], age[keep]
    view = state.view_rad
    if frame_map is not None and len(frame_map.scan_bearing_rad):
        b = np.asarray(frame_map.scan_bearing_rad, float)
        view = (float(b.min()), float(b.max()))
    state = replace(state, view_rad=view)
    if frame_map is not None:
        obst = np.asarray(frame_map.scan_hit, bool) & ~np.asarray(frame_map.scan_floor, bool)
        idx = np.flatnonzero(obst)[::max(1, config.memory_stride)]
        r = np.asarray(frame_map.scan_range_m, float)[idx]
        b = np.asarray(frame_map.scan_bearing_rad, float)[idx]
        p = np.column_stack([r * np.cos(b), r * np.sin(b)])
        if goal is not None:  # the target post is no obstacle
            p = p[np.hypot(p[:, 0] - goal[0], p[:, 1] - goal[1]) > config.target_exclusion_m]
        c, s = np.cos(pose[2]), np.sin(pose[2])
        new = np.column_stack([pose[0] + c * p[:, 0] - s * p[:, 1],
                               pose[1] + s * p[:, 0] + c * p[:, 1]])
        xy = np.concatenate([xy, new])
        age = np.concatenate([age, np.zeros(len(new), np.int_)])
    return replace(state, memory_xy=xy, memory_age=age)


def _blocked(state: PolicyState, pose: np.ndarray, angle: float, config: PolicyConfig) -> bool:
    """Whether a remembered point out of view lies in the corridor of the segment to ``angle``.

    Points inside the current field of view are this frame's business (Table 1), so only those
    beside or behind the view count: the guard covers what the camera cannot see.
    """
    if len(state.memory_xy) == 0:
        return False
    d = state.memory_xy - pose[:2]
    lo, hi = state.view_rad
    rel = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - pose[2])))
    d = d[(rel < lo) | (rel > hi)]
    a = pose[2] + angle
    along = np.clip(d @ [np.cos(a), np.sin(a)], 0.0, config.guard_length_m)
    foot = along[:, None] * [np.cos(a), np.sin(a)]
    gap = np.hypot(*(d - foot).T)
    return bool(np.any(gap < config.robot_width_m / 2 + config.guard_margin_m))


def _remember_target(
    state: PolicyState, target_robot: ArrayLike | None, pose: np.ndarray
) -> PolicyState:
    if target_robot is None:
        return state
    t = np.asarray(target_robot, dtype=np.float64).ravel()
    if t.shape != (2,) or not np.all(np.isfinite(t)):
        raise ValueError(f"target_robot: expected (x, y) finite or None, got {target_robot}")
    c, s = np.cos(pose[2]), np.sin(pose[2])
    xy = (float(pose[0] + c * t[0] - s * t[1]), float(pose[1] + s * t[0] + c * t[1]))
    return replace(state, target_odom=xy)


def _target_in_robot(state: PolicyState, pose: np.ndarray) -> tuple[float, float] | None:
    if state.target_odom is None:
        return None
    dx, dy = state.target_odom[0] - pose[0], state.target_odom[1] - pose[1]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return float(c * dx + s * dy), float(-s * dx + c * dy)


def _is_blind(frame_map: Any | None, config: PolicyConfig,
              goal: tuple[float, float] | None = None) -> bool:
    """No return in the robot's corridor: a drop-off, a black surface or something too close.

    Columns toward the known target are left out: the marker's colour reflects little of a red
    laser, so the post itself is a legitimate hole in the stripe.
    """
    if frame_map is None:
        return True
    bearing = np.asarray(frame_map.scan_bearing_rad, dtype=np.float64)
    hit = np.asarray(frame_map.scan_hit, dtype=bool)
    if bearing.size == 0:
        return True
    reach = max(float(frame_map.free_range_m), config.safe_distance_m)
    if not np.isfinite(reach):
        reach = config.safe_distance_m
    corridor = np.abs(np.tan(np.clip(bearing, -1.5, 1.5))) * reach <= config.robot_width_m / 2
    if not np.any(corridor):
        corridor = np.abs(bearing) <= np.min(np.abs(bearing)) + 1e-9
    if goal is not None and np.hypot(*goal) > 1e-6:
        half = np.arctan2(config.target_shadow_m, np.hypot(*goal))
        corridor &= np.abs(np.angle(np.exp(1j * (bearing - np.arctan2(goal[1], goal[0]))))) > half
        if not np.any(corridor):
            return False
    return float(np.mean(~hit[corridor])) > config.blind_fraction


def _blind_decision(
    state: PolicyState, goal: tuple[float, float] | None, config: PolicyConfig
) -> tuple[NavDecision, PolicyState]:
    n = state.blind_frames + 1
    state = replace(state, blind_frames=n)
    if n <= config.blind_slow_frames:
        return NavDecision(Decision.KEEP_HEADING, "no stripe ahead: keep heading, slow down",
                           forward_scale=config.blind_speed_scale), state
    if n <= config.blind_stop_frames:
        return NavDecision(Decision.KEEP_HEADING, "no stripe ahead: stopped",
                           forward_scale=0.0), state
    direction = state.turn or ("right" if goal is not None and goal[1] < 0 else "left")
    kind = Decision.TURN_LEFT if direction == "left" else Decision.TURN_RIGHT
    return (NavDecision(kind, "no stripe ahead: turn in place", forward_scale=0.0),
            replace(state, turn=direction))


def _turn_with_hysteresis(
    raw: NavDecision, state: PolicyState, frame_map: Any, config: PolicyConfig
) -> tuple[NavDecision, PolicyState]:
    want = "left" if raw.kind is Decision.TURN_LEFT else "right"
    margin = abs(raw.d_l_bar - raw.d_r_bar)
    if raw.any_cut:  # a cut side makes the comparison a guess: keep a turn in progress
        margin = 0.0
    keep = state.turn is not None and state.turn != want and margin < config.hysteresis_m
    direction, reason = (state.turn, f"{raw.reason}; hysteresis keeps {state.turn}") if keep \
        else (want, raw.reason)
    frames = state.turn_frames + 1 if direction == state.turn else 1
    kind = Decision.TURN_LEFT if direction == "left" else Decision.TURN_RIGHT
    half = config.robot_width_m / 2 + config.corridor_margin_m
    close = any(o.near_m < config.stop_distance_m and o.right_m <= half and o.left_m >= -half
                for o in frame_map.obstacles)  # the target too: never drive into the post
    decision = replace(raw, kind=kind, reason=reason + ("; too close: in place" if close else ""),
                       forward_scale=0.0 if close else 1.0)
    return decision, replace(state, turn=direction, turn_frames=frames, clear_from=None)


def _free_decision(
    state: PolicyState, goal: tuple[float, float] | None, pose: np.ndarray, config: PolicyConfig
) -> tuple[NavDecision, PolicyState]:
    if state.turn is not None and state.turn_frames > 0:
        state = replace(state, turn_frames=0, clear_from=(float(pose[0]), float(pose[1])))
    desired = float(np.arctan2(goal[1], goal[0])) if goal is not None else float(
        np.angle(np.exp(1j * ((state.heading_odom or 0.0) - pose[2]))))
    clearing = False
    if state.clear_from is not None:
        travelled = float(np.hypot(pose[0] - state.clear_from[0], pose[1] - state.clear_from[1]))
        clearing = travelled < config.clear_hold_m
    if clearing or _blocked(state, pose, desired, config):
        if not _blocked(state, pose, 0.0, config):
            why = "clearing the obstacle" if clearing else "remembered obstacle toward the goal"
            return NavDecision(Decision.KEEP_HEADING, f"{why}: keep heading"), state
        side = state.turn or _free_side(state, pose, config)   # one direction per episode
        kind = Decision.TURN_LEFT if side == "left" else Decision.TURN_RIGHT
        return NavDecision(kind, "remembered obstacle ahead: turn in place away from it",
                           forward_scale=0.0), replace(state, turn=side)
    # The avoidance episode is over: the next obstacle gets a fresh Table 1 choice.
    state = replace(state, turn=None, turn_frames=0, clear_from=None)
    if goal is not None:
        return (NavDecision(Decision.GO_TO_TARGET, "path clear, target known", goal_robot=goal,
                            d_s=config.d_s), state)
    return NavDecision(Decision.KEEP_HEADING, "path clear, no target known: pre-determined "
                       "direction", heading_error=desired), state


def _free_side(state: PolicyState, pose: np.ndarray, config: PolicyConfig) -> str:
    """The side with less remembered obstacle nearby (closeness-weighted)."""
    d = state.memory_xy - pose[:2]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    y = -s * d[:, 0] + c * d[:, 1]
    dist = np.hypot(d[:, 0], d[:, 1])
    near = dist < config.memory_range_m
    w = 1.0 / np.maximum(dist[near], 0.05)
    left, right = float(w[y[near] > 0].sum()), float(w[y[near] <= 0].sum())
    if abs(left - right) < 1e-9:
        return state.turn or "left"
    return "left" if left < right else "right"


def wheel_command(
    decision: NavDecision,
    *,
    config: PolicyConfig = PolicyConfig(),
    control: ControlConfig | None = None,
) -> WheelCommand:
    """Wheel speeds for a decision: eq 21 for turns, eq 22 for set points, straight otherwise.

    Parameters
    ----------
    decision : NavDecision
    config : PolicyConfig
        For the cruise speed of ``keep_heading``.
    control : ControlConfig, optional
        Gains and wheel-speed limit (``ControlConfig()`` by default).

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
    if k in (Decision.TURN_LEFT, Decision.TURN_RIGHT):
        side = "left" if k is Decision.TURN_LEFT else "right"
        return turn_command(side, config=control, forward_scale=decision.forward_scale)
    if k in (Decision.PASS_GAP, Decision.GO_TO_TARGET) and decision.goal_robot is not None:
        return setpoint_command(decision.goal_robot, d_s=decision.d_s, config=control,
                                speed_scale=decision.forward_scale)
    w = min(config.cruise_wheel_speed_rad_s, control.max_wheel_speed_rad_s)
    fwd, turn = w * decision.forward_scale, control.g4 * decision.heading_error
    return saturate(fwd - turn, fwd + turn, control.max_wheel_speed_rad_s)
