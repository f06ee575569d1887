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

Additions, each a field of :class:`PolicyConfig`. Table 1 decides from one frame and has no
plan beyond it; in clutter that makes the robot swing left and right in front of the same
obstacle and clip obstacles that have left the 56 deg field of view. The additions give it a
short-lived map and a detour it commits to; Table 1 still decides *whether* to avoid, which
side it prefers and when a gap is taken, and every decision keeps its reason and
``d_l, d_r, d_p, d_m``.

- *Cut sides*: an obstacle side cut by the image edge (paper Sec 5: "calculated from what the
  vision system can observe") may continue beyond it, so its detour counts as unbounded in
  Table 1's comparison.
- *Front corridor*: only obstacles within the safe distance that overlap the robot's swept
  corridor ``|y| <= width/2 + corridor_margin_m`` trigger avoidance (Table 1's "in front"); all
  obstacles within the safe distance enter ``d̄_l, d̄_r`` and the gaps.
- *Pre-determined direction*: Table 1's "continue along the current or a pre-determined
  direction" is the heading the robot started with (odometry); it is the goal while no target
  is known.
- *Obstacle memory*: every obstacle return of the scan is kept in the odometry frame, one per
  ``memory_cell_m`` cell (the freshest), and forgotten beyond ``memory_range_m``, after
  ``memory_frames`` or after ``memory_travel_m`` of motion (odometry drift grows with the
  motion, rotation counted at half the width).
- *Free heading*: a heading is free when no remembered point lies in the corridor of length
  ``detour_lookahead_m`` and half-width ``width/2 + detour_margin_m`` along it (points within
  ``near_radius_m`` of the robot get ``near_margin_m`` more: the camera sees no part of a
  surface that close, so its seen points need not be its nearest). Headings are searched in
  steps of ``heading_step_rad`` outward from the goal bearing, on each side of it.
- *Committed detour*: when Table 1 says turn, or the way to the goal is blocked in the map,
  the robot goes round on one side of the goal line, steering to the free heading nearest the
  goal on that side (a turn, eq 21, when it is more than ``turn_tolerance_rad`` away, else
  the heading term of eq 22). The side is Table 1's choice unless the map puts the other
  side's free heading nearer the goal by ``side_margin_rad``; it is then kept until the robot
  has travelled ``commit_travel_m`` without Table 1 seeing an obstacle in front, flipped only if
  no heading on it is free or the other is better by ``flip_margin_rad`` (at most
  ``max_flips`` times). The heading itself is kept while free unless a new one is nearer the
  goal by ``heading_hysteresis_rad``. The detour ends when the way to the goal is free; a
  Schmitt trigger (``clearance_slack_m``) keeps a point at the corridor's edge from starting
  and ending detours in turn. This replaces the per-frame hysteresis on ``d̄_l - d̄_r``.
- *Footprint checks*: any forward motion needs the corridor of ``swipe_length_m`` along the
  heading clear by ``swipe_margin_m``, else the robot turns in place; a turn is made in place
  when a point lies ahead within ``turn_clear_m``; and the robot never steers toward a
  remembered point beside it out of view (``|x| <= side_reach_m``,
  ``|y| < width/2 + side_margin_m``) but away from it by at least ``side_steer_rad``:
  side-swipes on obstacles that have left the view.
- *Clearing*: after a detour the robot may keep its heading for ``clear_hold_m`` of travel
  (0 by default: the memory now covers what this was for).
- *Target memory*: the target's position is kept in the odometry frame and used while it is out
  of view (turned away, or too close for the camera to see its foot).
- *Missing stripe is danger*: with the sheet tilted down the floor always returns a stripe, so
  no return in the corridor means a drop-off, a black surface or something too close. The robot
  keeps its heading at reduced speed, then stops, then turns in place until the stripe returns.
  Columns toward the known target are exempt (``target_shadow_m``): a green marker returns
  little of a red laser.
- *The target is no obstacle*: the marker post returns a stripe too; an obstacle whose middle
  lies within ``target_exclusion_m`` of the known target position is left out of Table 1, and
  returns that close to it are not remembered.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from lasercal.errors import ConfigError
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
    clear_hold_m : float
        Travel with the heading kept after a detour, metres.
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
        Frames an obstacle return is remembered at most; keep every ``memory_stride``-th scan
        column.
    memory_travel_m : float
        Motion (path length plus half the width times the rotation) after which a remembered
        point is forgotten: odometry drift grows with it.
    memory_range_m : float
        Remembered points farther than this from the robot are forgotten.
    memory_cell_m : float
        One remembered point (the freshest) per square cell of this side.
    detour_lookahead_m, detour_margin_m : float
        Length of the corridor a free heading needs and its clearance beyond half the width.
        Longer than ``safe_distance_m``: an obstacle that starts a detour from just inside the
        safe distance must lie inside every corridor toward it (at equal lengths a heading
        through it read free whenever its returns lay a centimetre beyond).
    heading_step_rad : float
        Step of the heading search.
    heading_hysteresis_rad : float
        A committed detour heading is replaced only by one this much nearer the goal.
    clearance_slack_m : float
        Schmitt trigger on the corridor clearance (module docstring).
    turn_tolerance_rad : float
        A detour heading farther than this from the current one is turned to (eq 21).
    side_margin_rad, flip_margin_rad : float
        The map overrides Table 1's side when the other side's free heading is this much
        nearer the goal; a committed side flips when the other is better by ``flip_margin_rad``.
    max_flips : int
        Flips of the committed side allowed per detour for ``flip_margin_rad``.
    commit_travel_m : float
        The side is kept until the robot has travelled this far since Table 1 last saw an
        obstacle in front (or the side was chosen).
    swipe_length_m, swipe_margin_m : float
        Corridor along the heading that forward motion needs clear, and its clearance beyond
        half the width.
    turn_clear_m : float
        A point ahead nearer than this makes a turn one in place.
    side_reach_m, side_margin_m, side_steer_rad : float
        Remembered points out of view with ``|x| <= side_reach_m`` and
        ``|y| < width/2 + side_margin_m`` are beside the robot: steer away by this much.
    near_radius_m, near_margin_m : float
        Points within ``near_radius_m`` need ``near_margin_m`` more clearance.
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
    clear_hold_m: float = 0.0
    blind_fraction: float = 0.5
    blind_slow_frames: int = 5
    blind_stop_frames: int = 15
    blind_speed_scale: float = 0.3
    cruise_wheel_speed_rad_s: float = 6.0
    arrive_tolerance_m: float = 0.05
    target_exclusion_m: float = 0.3
    target_shadow_m: float = 0.15
    memory_frames: int = 900
    memory_travel_m: float = 4.0
    memory_stride: int = 1
    memory_range_m: float = 1.5
    memory_cell_m: float = 0.03
    detour_lookahead_m: float = 1.0
    detour_margin_m: float = 0.05
    heading_step_rad: float = 0.0873
    heading_hysteresis_rad: float = 0.175
    clearance_slack_m: float = 0.03
    turn_tolerance_rad: float = 0.25
    side_margin_rad: float = 0.2
    flip_margin_rad: float = 1.5
    max_flips: int = 2
    commit_travel_m: float = 0.6
    swipe_length_m: float = 0.3
    swipe_margin_m: float = 0.02
    turn_clear_m: float = 0.35
    side_reach_m: float = 0.25
    side_margin_m: float = 0.12
    side_steer_rad: float = 0.15
    near_radius_m: float = 0.35
    near_margin_m: float = 0.04

    def __post_init__(self) -> None:
        for name in ("robot_width_m", "safe_distance_m", "cruise_wheel_speed_rad_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"PolicyConfig.{name}: expected > 0, got {getattr(self, name)}")
        if not 0.0 <= self.blind_speed_scale <= 1.0:
            raise ConfigError("PolicyConfig.blind_speed_scale: expected a value in [0, 1]")
        if self.d_s < 0 or self.clear_hold_m < 0:
            raise ConfigError("PolicyConfig: d_s and clear_hold_m must be >= 0")
        if not (0 < self.heading_step_rad <= np.pi / 4 and self.detour_lookahead_m > 0):
            raise ConfigError("PolicyConfig: heading_step_rad must be in (0, pi/4] and "
                             "detour_lookahead_m > 0")


@dataclass(frozen=True)
class PolicyState:
    """What the policy remembers between frames (start with ``PolicyState()``).

    Parameters
    ----------
    turn : {"left", "right"} or None
        Side of the goal line of the detour in progress (None: no detour).
    turn_frames : int
        Frames the detour has lasted.
    clear_from : (2,) tuple or None
        Odometry position where the last detour ended (heading kept from there).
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
    memory_travel : (M,) float array
        ``travel_m`` when each was seen.
    travel_m : float
        Motion so far (path length plus half the width times the rotation), metres.
    detour_heading : float or None
        Committed detour heading, odometry frame, radians.
    last_pose : (3,) tuple or None
        The previous call's odometry pose.
    view_rad : (2,) tuple
        Bearings of the field of view's edges in the last frame (right, left), radians.
    arrived : bool
        The target was reached; the robot stays stopped.
    flips : int
        Flips of the committed side in this detour.
    last_side : {"left", "right"} or None
        Side of the last detour (kept for ``commit_travel_m``).
    trigger_from : (2,) tuple or None
        Odometry position where Table 1 last saw an obstacle in front or the side was chosen.
    """

    turn: str | None = None
    turn_frames: int = 0
    clear_from: tuple[float, float] | None = None
    target_odom: tuple[float, float] | None = None
    blind_frames: int = 0
    heading_odom: float | None = None
    memory_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    memory_age: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int_), repr=False)
    memory_travel: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    travel_m: float = 0.0
    detour_heading: float | None = None
    last_pose: tuple[float, float, float] | None = None
    view_rad: tuple[float, float] = (0.0, 0.0)
    arrived: bool = False
    flips: int = 0
    last_side: str | None = None
    trigger_from: tuple[float, float] | None = None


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
    detour : {"left", "right"} or None
        Side of the goal line of the detour this decision belongs to (None outside one): the
        stage of a run is "avoid left" through the turns and the steering of one detour.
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
    detour: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view (NaN as None)."""
        def num(x: float) -> float | None:
            return None if not np.isfinite(x) else round(float(x), 4)

        return {
            "decision": self.kind.value, "reason": self.reason, "d_l_bar": num(self.d_l_bar),
            "d_r_bar": num(self.d_r_bar), "d_p": num(self.d_p), "d_m": num(self.d_m),
            "goal_robot": None if self.goal_robot is None else [num(v) for v in self.goal_robot],
            "forward_scale": num(self.forward_scale), "any_cut": self.any_cut,
            "detour": self.detour,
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
        ``lasercal.sensing.localmap.Obstacle``-like: ``left_m >= right_m`` (robot y, left positive),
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
    ValueError
        If ``odom_pose`` is not three finite numbers.

    Notes
    -----
    Table 1 and its reading are in the module docstring and ``../shared/paper-notes.md``.
    """
    pose = np.asarray(odom_pose, dtype=np.float64).ravel()
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ConfigError(f"odom_pose: expected (x, y, theta) finite, got {odom_pose}")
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
    obstacles = _not_target(frame_map.obstacles, goal, config)
    raw = table1(obstacles, config=config)
    pts, unseen = _map_points(state, pose)
    decision, state = _avoid(raw, state, goal, pose, pts, config)
    return _side_guard(decision, pts[unseen], config), state


def _avoid(raw: NavDecision, state: PolicyState, goal: tuple[float, float] | None,
           pose: np.ndarray, pts: np.ndarray,
           config: PolicyConfig) -> tuple[NavDecision, PolicyState]:
    """Table 1's gap, the free way to the goal, or a committed detour."""
    if raw.kind is Decision.PASS_GAP and not _swipe(pts, 0.0, config):
        return raw, _end_episode(state, pose, clear=False)
    if raw.kind is Decision.KEEP_HEADING:
        bearing, dist = _goal_bearing(state, goal, pose)
        length = min(config.detour_lookahead_m, dist)
        # Schmitt trigger: a detour in progress ends only with the full clearance toward the
        # goal; free travel starts a detour only when the clearance is short by the slack
        half = _half(config, pts) - (0.0 if state.turn is not None
                                     else config.clearance_slack_m)
        if not _blocked_headings(pts, np.array([bearing]), length, half)[0]:
            return _free_decision(state, goal, pose, pts, config)
    return _detour(raw, state, goal, pose, pts, config)


def _side_guard(decision: NavDecision, unseen: np.ndarray,
                config: PolicyConfig) -> NavDecision:
    """Never steer toward remembered points beside the robot (out of view): a side-swipe.

    A point beside the footprint (``|x| <= side_reach_m``, ``|y| < width/2 + side_margin_m``)
    is one seen point of a surface whose nearer part the camera cannot see, so a forward
    motion curving toward it may clip it: steer away by ``side_steer_rad`` instead (straight
    on if both sides have such points), and turn in place rather than on an arc.
    """
    beside = (np.abs(unseen[:, 0]) <= config.side_reach_m) & (
        np.abs(unseen[:, 1]) < config.robot_width_m / 2 + config.side_margin_m)
    left, right = bool(np.any(beside & (unseen[:, 1] > 0))), bool(np.any(beside
                                                                       & (unseen[:, 1] < 0)))
    if not (left or right) or decision.forward_scale == 0.0:
        return decision
    k = decision.kind
    if k in (Decision.TURN_LEFT, Decision.TURN_RIGHT):
        if (k is Decision.TURN_LEFT and left) or (k is Decision.TURN_RIGHT and right):
            return replace(decision, forward_scale=0.0,
                           reason=decision.reason + "; point beside: in place")
        return decision
    if k is Decision.KEEP_HEADING:
        steer = decision.heading_error
    elif decision.goal_robot is not None:
        steer = float(np.arctan2(decision.goal_robot[1], decision.goal_robot[0]))
    else:
        return decision
    if left and right:
        away = 0.0
    elif k is Decision.KEEP_HEADING:      # at least side_steer_rad away from the points
        away = min(steer, -config.side_steer_rad) if left else max(steer, config.side_steer_rad)
    elif (steer > 0 and left) or (steer < 0 and right):
        away = -config.side_steer_rad if left else config.side_steer_rad
    else:
        return decision
    if away == steer:
        return decision
    side = "both sides" if left and right else ("left" if left else "right")
    return NavDecision(Decision.KEEP_HEADING, f"{decision.reason}; remembered point beside "
                       f"on the {side}: steer away", d_l_bar=decision.d_l_bar,
                       d_r_bar=decision.d_r_bar, sides=decision.sides,
                       any_cut=decision.any_cut, heading_error=away, detour=decision.detour)


def _half(config: PolicyConfig, pts: np.ndarray | None = None) -> float | np.ndarray:
    """Half-width of the corridor a heading must keep clear, per point if ``pts`` is given.

    Points within ``near_radius_m`` of the robot get ``near_margin_m`` more: the camera sees
    none of a surface that close, so its seen points may not be its nearest.
    """
    base = config.robot_width_m / 2 + config.detour_margin_m
    if pts is None:
        return base
    near = np.hypot(pts[:, 0], pts[:, 1]) < config.near_radius_m
    return base + config.near_margin_m * near


def _goal_bearing(state: PolicyState, goal: tuple[float, float] | None,
                  pose: np.ndarray) -> tuple[float, float]:
    """Bearing (robot frame) and distance of the goal: the target, else the start heading."""
    if goal is not None:
        return float(np.arctan2(goal[1], goal[0])), float(np.hypot(*goal))
    return float(np.angle(np.exp(1j * ((state.heading_odom or 0.0) - pose[2])))), np.inf


def _not_target(obstacles: Any, goal: tuple[float, float] | None,
                config: PolicyConfig) -> list[Any]:
    """The obstacles that are not the target post itself."""
    if goal is None:
        return list(obstacles)
    return [o for o in obstacles if np.hypot(o.near_m - goal[0], (o.left_m + o.right_m) / 2
                                             - goal[1]) > config.target_exclusion_m]


def _remember_obstacles(state: PolicyState, frame_map: Any | None, pose: np.ndarray,
                        goal: tuple[float, float] | None, config: PolicyConfig) -> PolicyState:
    travel = state.travel_m
    if state.last_pose is not None:   # odometry drift grows with the motion, not the time
        last = np.asarray(state.last_pose)
        travel += float(np.hypot(*(pose[:2] - last[:2])) + config.robot_width_m / 2 * abs(
            np.angle(np.exp(1j * (pose[2] - last[2])))))
    xy, age, seen = state.memory_xy, state.memory_age + 1, state.memory_travel
    keep = (age < config.memory_frames) & (travel - seen < config.memory_travel_m) & (
        np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1]) < config.memory_range_m)
    xy, age, seen = xy[keep], age[keep], seen[keep]
    view = state.view_rad
    if frame_map is not None and len(frame_map.scan_bearing_rad):
        b = np.asarray(frame_map.scan_bearing_rad, float)
        view = (float(b.min()), float(b.max()))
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
        xy = np.concatenate([new, xy])
        age = np.concatenate([np.zeros(len(new), np.int_), age])
        seen = np.concatenate([np.full(len(new), travel), seen])
    if config.memory_cell_m > 0 and len(xy):  # one point per cell, the freshest (first)
        _, first = np.unique(np.floor(xy / config.memory_cell_m).astype(np.int64), axis=0,
                             return_index=True)
        first.sort()
        xy, age, seen = xy[first], age[first], seen[first]
    return replace(state, memory_xy=xy, memory_age=age, memory_travel=seen, view_rad=view,
                   travel_m=travel, last_pose=(float(pose[0]), float(pose[1]), float(pose[2])))


def _map_points(state: PolicyState, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remembered obstacle returns in the robot frame (this frame's included) and which are unseen.

    Returns ``(pts, unseen)``: (M, 2) metres, and (M,) True for points outside this frame's
    field of view (remembered, not seen now).
    """
    d = state.memory_xy - pose[:2]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    pts = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    lo, hi = state.view_rad
    bearing = np.arctan2(pts[:, 1], pts[:, 0])
    return pts, (bearing < lo) | (bearing > hi)


def _blocked_headings(pts: np.ndarray, angles: np.ndarray, length: float,
                      half: float | np.ndarray) -> np.ndarray:
    """Per heading (robot frame, rad): a point lies in the corridor of ``length``, ``half``."""
    if len(pts) == 0:
        return np.zeros(len(angles), bool)
    ca, sa = np.cos(angles), np.sin(angles)
    along = pts[:, :1] * ca + pts[:, 1:] * sa                    # (M, A)
    lateral = np.abs(pts[:, 1:] * ca - pts[:, :1] * sa)
    h = np.broadcast_to(np.asarray(half, dtype=np.float64), (len(pts),))[:, None]
    return np.any((along >= 0) & (along <= length) & (lateral < h), axis=0)


def _swipe(pts: np.ndarray, angle: float, config: PolicyConfig) -> bool:
    """The footprint would touch a known point within ``swipe_length_m`` along ``angle``."""
    half = config.robot_width_m / 2 + config.swipe_margin_m
    return bool(_blocked_headings(pts, np.array([angle]), config.swipe_length_m, half)[0])


def _free_heading(pts: np.ndarray, bearing: float, side: str,
                  config: PolicyConfig) -> float | None:
    """The free heading nearest the goal bearing on one side of it (robot frame), or None."""
    n = int(np.pi / config.heading_step_rad)
    sign = 1.0 if side == "left" else -1.0
    cand = np.angle(np.exp(1j * (bearing + sign * config.heading_step_rad * np.arange(n))))
    blocked = _blocked_headings(pts, cand, config.detour_lookahead_m, _half(config, pts))
    free = np.flatnonzero(~blocked)
    return None if free.size == 0 else float(cand[free[0]])


def _detour_side(raw: NavDecision, state: PolicyState, pose: np.ndarray,
                 heads: dict[str, float | None], bearing: float,
                 config: PolicyConfig) -> tuple[str | None, int, str]:
    """The side to pass on: committed, or chosen from Table 1, the goal and the map."""
    def cost(side: str) -> float:
        h = heads[side]
        return np.inf if h is None else abs(float(np.angle(np.exp(1j * (h - bearing)))))

    other = {"left": "right", "right": "left"}
    recent = state.trigger_from is not None and np.hypot(
        pose[0] - state.trigger_from[0], pose[1] - state.trigger_from[1]) \
        < config.commit_travel_m
    committed = state.turn if state.turn is not None else state.last_side
    if recent and committed is not None:            # the same obstacle: keep the side
        side, flips = committed, state.flips
        if heads[side] is None or (flips < config.max_flips and cost(side) > cost(other[side])
                                   + config.flip_margin_rad):
            if heads[other[side]] is None:
                return None, flips, "boxed in"
            return other[side], flips + 1, f"committed side {side} blocked: flip"
        return side, flips, f"committed to the {side}"
    if raw.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT):
        pref, why = ("left" if raw.kind is Decision.TURN_LEFT else "right"), "Table 1's side"
    elif state.turn is not None:
        pref, why = state.turn, "side kept"
    else:
        pref, why = ("left" if cost("left") <= cost("right") else "right"), "nearer the goal"
    if cost(pref) > cost(other[pref]) + config.side_margin_rad:
        pref, why = other[pref], "the goal and the map prefer it"
    if heads[pref] is None:
        return None, 0, "boxed in"
    return pref, 0, why


def _detour(raw: NavDecision, state: PolicyState, goal: tuple[float, float] | None,
            pose: np.ndarray, pts: np.ndarray,
            config: PolicyConfig) -> tuple[NavDecision, PolicyState]:
    """Go round: steer to the free heading nearest the goal on the committed side."""
    bearing, _ = _goal_bearing(state, goal, pose)
    heads = {side: _free_heading(pts, bearing, side, config)
             for side in ("left", "right")}
    committed_before = state.turn
    side, flips, why = _detour_side(raw, state, pose, heads, bearing, config)
    base = raw.reason if raw.kind is not Decision.KEEP_HEADING else \
        "remembered obstacle toward the goal"
    if side is None:                                 # nothing free: turn in place, Table 1's way
        turn = "right" if raw.kind is Decision.TURN_RIGHT else (state.turn or "left")
        kind = Decision.TURN_LEFT if turn == "left" else Decision.TURN_RIGHT
        return (replace(raw, kind=kind, reason=f"{base}; boxed in: turn in place",
                        forward_scale=0.0, detour=turn), replace(state, turn=turn, turn_frames=0))
    rel = heads[side]
    assert rel is not None
    if state.detour_heading is not None and side == committed_before:
        kept = float(np.angle(np.exp(1j * (state.detour_heading - pose[2]))))
        free = not _blocked_headings(pts, np.array([kept]), config.detour_lookahead_m,
                                     _half(config, pts) - config.clearance_slack_m)[0]
        gain = abs(np.angle(np.exp(1j * (kept - bearing)))) - abs(
            np.angle(np.exp(1j * (rel - bearing))))
        if free and gain < config.heading_hysteresis_rad:   # keep the committed heading
            rel = kept
    reason = f"{base}; detour {side} of the goal ({why}), heading {np.degrees(rel):+.0f} deg"
    state = replace(state, turn=side, flips=flips, turn_frames=state.turn_frames + 1,
                    clear_from=None, detour_heading=float(pose[2] + rel))
    if raw.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT) or side != committed_before:
        state = replace(state, trigger_from=(float(pose[0]), float(pose[1])))
    swipe = _swipe(pts, 0.0, config)
    if abs(rel) > config.turn_tolerance_rad or swipe:
        kind = Decision.TURN_LEFT if rel > 0 else Decision.TURN_RIGHT
        near = np.hypot(pts[:, 0], pts[:, 1]) < config.turn_clear_m
        close = bool(np.any(near & (pts[:, 0] > 0))) or swipe
        return (replace(raw, kind=kind, reason=reason + ("; too close: in place" if close
                                                         else ""),
                        forward_scale=0.0 if close else 1.0, detour=side), state)
    return (replace(raw, kind=Decision.KEEP_HEADING, reason=reason, heading_error=rel,
                    goal_robot=None, forward_scale=1.0, detour=side), state)


def _end_episode(state: PolicyState, pose: np.ndarray, *, clear: bool) -> PolicyState:
    """A detour is over: remember its side for ``commit_travel_m``, reset the counters."""
    here = (float(pose[0]), float(pose[1]))
    if state.turn is None:
        return replace(state, turn_frames=0, flips=0)
    return replace(state, last_side=state.turn, turn=None, turn_frames=0, detour_heading=None,
                   flips=0, clear_from=here if clear else None)


def _remember_target(
    state: PolicyState, target_robot: ArrayLike | None, pose: np.ndarray
) -> PolicyState:
    if target_robot is None:
        return state
    t = np.asarray(target_robot, dtype=np.float64).ravel()
    if t.shape != (2,) or not np.all(np.isfinite(t)):
        raise ConfigError(f"target_robot: expected (x, y) finite or None, got {target_robot}")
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


def _free_decision(
    state: PolicyState, goal: tuple[float, float] | None, pose: np.ndarray, pts: np.ndarray,
    config: PolicyConfig
) -> tuple[NavDecision, PolicyState]:
    """Nothing in front and the way to the goal clear: end a detour, clear, go to the goal."""
    if state.turn is not None:
        state = _end_episode(state, pose, clear=True)
    bearing, _ = _goal_bearing(state, goal, pose)
    if state.clear_from is not None:
        travelled = float(np.hypot(pose[0] - state.clear_from[0], pose[1] - state.clear_from[1]))
        if travelled < config.clear_hold_m and not _swipe(pts, 0.0, config):
            return NavDecision(Decision.KEEP_HEADING, "clearing the obstacle: keep heading"), state
        state = replace(state, clear_from=None)
    if _swipe(pts, 0.0, config):   # the footprint would clip a point: face the goal first
        kind = Decision.TURN_LEFT if bearing > 0 else Decision.TURN_RIGHT
        return NavDecision(kind, "way to the goal clear, footprint not: turn in place",
                           forward_scale=0.0), state
    if goal is not None:
        return (NavDecision(Decision.GO_TO_TARGET, "path clear, target known", goal_robot=goal,
                            d_s=config.d_s), state)
    return NavDecision(Decision.KEEP_HEADING, "path clear, no target known: pre-determined "
                       "direction", heading_error=bearing), state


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
