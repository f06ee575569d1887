"""The committed detour: free headings in the remembered map, the side kept, footprint checks.

Table 1 of "Real-Time Obstacle Avoidance by Visually Recognizing Laser Patterns" decides *whether*
to avoid, which side it prefers and when a gap is taken, one frame at a time; alone, in clutter,
it swings the robot left and right in front of the same obstacle and clips obstacles that have
left the field of view. The detour plans in the remembered map (:mod:`lasercal.nav.memory`),
robot frame, and replaces a per-frame hysteresis on ``d̄_l - d̄_r``:

- *Free heading*: a heading is free when no remembered point lies in the corridor of length
  ``lookahead_m`` and half-width ``width/2 + margin_m`` along it (points within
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
  and ending detours in turn.
- *Footprint checks*: any forward motion needs the corridor of ``swipe_length_m`` along the
  heading clear by ``swipe_margin_m``, else the robot turns in place; a turn is made in place
  when a point lies ahead within ``turn_clear_m``; and the robot never steers toward a
  remembered point beside it out of view (``|x| <= side_reach_m``,
  ``|y| < width/2 + side_margin_m``) but away from it by at least ``side_steer_rad``:
  side-swipes on obstacles that have left the view.
- *Clearing*: after a detour the robot may keep its heading for ``clear_hold_m`` of travel
  (0 by default: the memory covers what this was for).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError
from lasercal.frames import wrap_angle
from lasercal.nav.table1 import Decision, NavDecision

__all__ = ["DetourConfig", "DetourState", "detour", "end_detour", "footprint_blocked",
           "side_guard", "way_is_free"]

_OTHER = {"left": "right", "right": "left"}


@dataclass(frozen=True)
class DetourConfig:
    """Parameters of the detour and the footprint checks (module docstring).

    Parameters
    ----------
    lookahead_m, margin_m : float
        Length of the corridor a free heading needs and its clearance beyond half the width.
        Longer than Table 1's safe distance: an obstacle that starts a detour from just inside
        the safe distance must lie inside every corridor toward it (at equal lengths a heading
        through it read free whenever its returns lay a centimetre beyond).
    heading_step_rad : float
        Step of the heading search, in (0, pi/4].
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
    clear_hold_m : float
        Travel with the heading kept after a detour, metres.
    """

    lookahead_m: float = 1.0
    margin_m: float = 0.05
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
    clear_hold_m: float = 0.0

    def __post_init__(self) -> None:
        if not (0 < self.heading_step_rad <= np.pi / 4 and self.lookahead_m > 0):
            raise ConfigError("DetourConfig: heading_step_rad must be in (0, pi/4] and "
                              "lookahead_m > 0")
        if self.clear_hold_m < 0:
            raise ConfigError(f"DetourConfig.clear_hold_m: expected >= 0, got "
                              f"{self.clear_hold_m}")


@dataclass(frozen=True)
class DetourState:
    """The detour between frames (start with ``DetourState()``).

    Parameters
    ----------
    side : {"left", "right"} or None
        Side of the goal line of the detour in progress (None: no detour).
    frames : int
        Frames the detour has lasted.
    heading : float or None
        Committed detour heading, odometry frame, radians.
    flips : int
        Flips of the committed side in this detour.
    last_side : {"left", "right"} or None
        Side of the last detour (kept for ``commit_travel_m``).
    trigger_from : (2,) tuple or None
        Odometry position where Table 1 last saw an obstacle in front or the side was chosen.
    clear_from : (2,) tuple or None
        Odometry position where the last detour ended (heading kept from there).
    """

    side: str | None = None
    frames: int = 0
    heading: float | None = None
    flips: int = 0
    last_side: str | None = None
    trigger_from: tuple[float, float] | None = None
    clear_from: tuple[float, float] | None = None


def way_is_free(state: DetourState, pts: NDArray[np.float64], bearing: float, distance: float,
                *, robot_width_m: float, config: DetourConfig = DetourConfig()) -> bool:
    """No remembered point in the corridor toward the goal, with the Schmitt trigger's slack.

    Parameters
    ----------
    state : DetourState
    pts : (M, 2) float array
        Remembered points, robot frame, metres.
    bearing, distance : float
        The goal's bearing (radians) and distance (metres), robot frame; the corridor is
        ``lookahead_m`` long at most.
    robot_width_m : float
    config : DetourConfig

    Returns
    -------
    bool
        A detour in progress ends only with the full clearance toward the goal; free travel
        starts a detour only when the clearance is short by ``clearance_slack_m``.
    """
    length = min(config.lookahead_m, distance)
    half = _half(robot_width_m, config, pts) - (0.0 if state.side is not None
                                                 else config.clearance_slack_m)
    return not _blocked_headings(pts, np.array([bearing]), length, half)[0]


def footprint_blocked(pts: NDArray[np.float64], *, robot_width_m: float,
                      config: DetourConfig = DetourConfig()) -> bool:
    """Driving straight on, the footprint would touch a point within ``swipe_length_m``.

    Parameters
    ----------
    pts : (M, 2) float array
        Remembered points, robot frame, metres.
    robot_width_m : float
    config : DetourConfig

    Returns
    -------
    bool
    """
    return _swipe(pts, 0.0, robot_width_m, config)


def end_detour(state: DetourState, odom_pose: NDArray[np.float64], *,
               clear: bool) -> DetourState:
    """A detour is over: remember its side for ``commit_travel_m``, reset the counters.

    Parameters
    ----------
    state : DetourState
    odom_pose : (3,) float array
        This frame's odometry pose.
    clear : bool
        Start the clearing hold (``clear_hold_m``) here.

    Returns
    -------
    DetourState
    """
    here = (float(odom_pose[0]), float(odom_pose[1]))
    if state.side is None:
        return replace(state, frames=0, flips=0)
    return replace(state, last_side=state.side, side=None, frames=0, heading=None, flips=0,
                   clear_from=here if clear else None)


def detour(
    raw: NavDecision, state: DetourState, *, bearing: float, odom_pose: NDArray[np.float64],
    pts: NDArray[np.float64], robot_width_m: float, config: DetourConfig = DetourConfig(),
) -> tuple[NavDecision, DetourState]:
    """Go round: steer to the free heading nearest the goal on the committed side.

    Parameters
    ----------
    raw : NavDecision
        Table 1's decision this frame (a turn, or ``keep_heading`` with the way blocked).
    state : DetourState
    bearing : float
        The goal's bearing, robot frame, radians.
    odom_pose : (3,) float array
        This frame's odometry pose.
    pts : (M, 2) float array
        Remembered points, robot frame, metres.
    robot_width_m : float
    config : DetourConfig

    Returns
    -------
    decision : NavDecision
        A turn toward the detour heading (in place when a point is close ahead or the footprint
        is blocked), or ``keep_heading`` steering to it; Table 1's quantities are kept.
    state : DetourState
    """
    heads = _free_headings(pts, bearing, robot_width_m, config)
    committed_before = state.side
    side, flips, why = _detour_side(raw, state, odom_pose, heads, bearing, config)
    base = raw.reason if raw.kind is not Decision.KEEP_HEADING else \
        "remembered obstacle toward the goal"
    if side is None:                                 # nothing free: turn in place, Table 1's way
        turn = "right" if raw.kind is Decision.TURN_RIGHT else (state.side or "left")
        kind = Decision.TURN_LEFT if turn == "left" else Decision.TURN_RIGHT
        return (replace(raw, kind=kind, reason=f"{base}; boxed in: turn in place",
                        forward_scale=0.0, detour=turn), replace(state, side=turn, frames=0))
    rel = heads[side]
    assert rel is not None
    if state.heading is not None and side == committed_before:
        rel = _kept_heading(state.heading - odom_pose[2], rel, pts, bearing, robot_width_m, config)
    reason = f"{base}; detour {side} of the goal ({why}), heading {np.degrees(rel):+.0f} deg"
    state = replace(state, side=side, flips=flips, frames=state.frames + 1, clear_from=None,
                    heading=float(odom_pose[2] + rel))
    if raw.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT) or side != committed_before:
        state = replace(state, trigger_from=(float(odom_pose[0]), float(odom_pose[1])))
    swipe = _swipe(pts, 0.0, robot_width_m, config)
    if abs(rel) > config.turn_tolerance_rad or swipe:
        kind = Decision.TURN_LEFT if rel > 0 else Decision.TURN_RIGHT
        near = np.hypot(pts[:, 0], pts[:, 1]) < config.turn_clear_m
        close = bool(np.any(near & (pts[:, 0] > 0))) or swipe
        return (replace(raw, kind=kind, reason=reason + ("; too close: in place" if close
                                                         else ""),
                        forward_scale=0.0 if close else 1.0, detour=side), state)
    return (replace(raw, kind=Decision.KEEP_HEADING, reason=reason, heading_error=rel,
                    goal_robot=None, forward_scale=1.0, detour=side), state)


def _kept_heading(committed: float, rel: float, pts: NDArray[np.float64], bearing: float,
                  robot_width_m: float, config: DetourConfig) -> float:
    """The committed heading (robot frame) while it is free and no new one is much nearer."""
    kept = wrap_angle(committed)
    free = not _blocked_headings(pts, np.array([kept]), config.lookahead_m,
                                 _half(robot_width_m, config, pts) - config.clearance_slack_m)[0]
    gain = abs(wrap_angle(kept - bearing)) - abs(wrap_angle(rel - bearing))
    return kept if free and gain < config.heading_hysteresis_rad else rel


def _detour_side(raw: NavDecision, state: DetourState, pose: NDArray[np.float64],
                 heads: dict[str, float | None], bearing: float,
                 config: DetourConfig) -> tuple[str | None, int, str]:
    """The side to pass on: committed, or chosen from Table 1, the goal and the map."""
    def cost(side: str) -> float:
        h = heads[side]
        return np.inf if h is None else abs(wrap_angle(h - bearing))

    recent = state.trigger_from is not None and np.hypot(
        pose[0] - state.trigger_from[0], pose[1] - state.trigger_from[1]) \
        < config.commit_travel_m
    committed = state.side if state.side is not None else state.last_side
    if recent and committed is not None:            # the same obstacle: keep the side
        side, flips = committed, state.flips
        if heads[side] is None or (flips < config.max_flips and cost(side) > cost(_OTHER[side])
                                   + config.flip_margin_rad):
            if heads[_OTHER[side]] is None:
                return None, flips, "boxed in"
            return _OTHER[side], flips + 1, f"committed side {side} blocked: flip"
        return side, flips, f"committed to the {side}"
    if raw.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT):
        pref, why = ("left" if raw.kind is Decision.TURN_LEFT else "right"), "Table 1's side"
    elif state.side is not None:
        pref, why = state.side, "side kept"
    else:
        pref, why = ("left" if cost("left") <= cost("right") else "right"), "nearer the goal"
    if cost(pref) > cost(_OTHER[pref]) + config.side_margin_rad:
        pref, why = _OTHER[pref], "the goal and the map prefer it"
    if heads[pref] is None:
        return None, 0, "boxed in"
    return pref, 0, why


def side_guard(decision: NavDecision, unseen: NDArray[np.float64], *, robot_width_m: float,
               config: DetourConfig = DetourConfig()) -> NavDecision:
    """Never steer toward remembered points beside the robot (out of view): a side-swipe.

    A point beside the footprint (``|x| <= side_reach_m``, ``|y| < width/2 + side_margin_m``)
    is one seen point of a surface whose nearer part the camera cannot see, so a forward
    motion curving toward it may clip it: steer away by ``side_steer_rad`` instead (straight
    on if both sides have such points), and turn in place rather than on an arc.

    Parameters
    ----------
    decision : NavDecision
    unseen : (M, 2) float array
        Remembered points outside this frame's field of view, robot frame, metres.
    robot_width_m : float
    config : DetourConfig

    Returns
    -------
    NavDecision
        ``decision``, or the same made in place, or ``keep_heading`` steering away.
    """
    beside = (np.abs(unseen[:, 0]) <= config.side_reach_m) & (
        np.abs(unseen[:, 1]) < robot_width_m / 2 + config.side_margin_m)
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
    away = _steer_away(decision, left, right, config.side_steer_rad)
    if away is None:
        return decision
    side = "both sides" if left and right else ("left" if left else "right")
    return NavDecision(Decision.KEEP_HEADING, f"{decision.reason}; remembered point beside "
                       f"on the {side}: steer away", d_l_bar=decision.d_l_bar,
                       d_r_bar=decision.d_r_bar, sides=decision.sides,
                       any_cut=decision.any_cut, heading_error=away, detour=decision.detour)


def _steer_away(decision: NavDecision, left: bool, right: bool,
                steer_rad: float) -> float | None:
    """Heading error away from points beside on the given sides (None: no change needed)."""
    k = decision.kind
    if k is Decision.KEEP_HEADING:
        steer = decision.heading_error
    elif decision.goal_robot is not None:
        steer = float(np.arctan2(decision.goal_robot[1], decision.goal_robot[0]))
    else:
        return None
    if left and right:
        away = 0.0
    elif k is Decision.KEEP_HEADING:      # at least steer_rad away from the points
        away = min(steer, -steer_rad) if left else max(steer, steer_rad)
    elif (steer > 0 and left) or (steer < 0 and right):
        away = -steer_rad if left else steer_rad
    else:
        return None
    return None if away == steer else away


def _blocked_headings(pts: NDArray[np.float64], angles: NDArray[np.float64], length: float,
                      half: float | NDArray[np.floating[Any]]) -> NDArray[np.bool_]:
    """Per heading (robot frame, rad): a point lies in the corridor of ``length``, ``half``."""
    # a point beyond every corridor's far corner is in none (1e-9 m^2 above rounding), and the
    # (points x headings) products below are the policy's largest arrays
    per_point = np.ndim(half) > 0
    near = pts[:, 0] ** 2 + pts[:, 1] ** 2 <= length ** 2 + np.square(half) + 1e-9
    pts = pts[near]
    if len(pts) == 0:
        return np.zeros(len(angles), bool)
    h = np.asarray(half, dtype=np.float64)[near][:, None] if per_point else float(half)
    ca, sa = np.cos(angles), np.sin(angles)
    along = pts[:, :1] * ca + pts[:, 1:] * sa                    # (M, A)
    lateral = np.abs(pts[:, 1:] * ca - pts[:, :1] * sa)
    return np.any((along >= 0) & (along <= length) & (lateral < h), axis=0)


def _swipe(pts: NDArray[np.float64], angle: float, robot_width_m: float,
           config: DetourConfig) -> bool:
    """The footprint would touch a known point within ``swipe_length_m`` along ``angle``."""
    half = robot_width_m / 2 + config.swipe_margin_m
    return bool(_blocked_headings(pts, np.array([angle]), config.swipe_length_m, half)[0])


def _free_headings(pts: NDArray[np.float64], bearing: float, robot_width_m: float,
                   config: DetourConfig) -> dict[str, float | None]:
    """Per side, the free heading nearest the goal bearing on it (robot frame), or None."""
    n = int(np.pi / config.heading_step_rad)
    steps = config.heading_step_rad * np.arange(n, dtype=np.float64)
    cand = {"left": wrap_angle(bearing + steps), "right": wrap_angle(bearing - steps)}
    blocked = _blocked_headings(pts, np.concatenate([cand["left"], cand["right"]]),
                                config.lookahead_m, _half(robot_width_m, config, pts))
    heads: dict[str, float | None] = {}
    for side, b in (("left", blocked[:n]), ("right", blocked[n:])):
        free = np.flatnonzero(~b)
        heads[side] = None if free.size == 0 else float(cand[side][free[0]])
    return heads


def _half(robot_width_m: float, config: DetourConfig,
          pts: NDArray[np.float64]) -> NDArray[np.floating[Any]]:
    """Half-width of the corridor a heading must keep clear, per point.

    Points within ``near_radius_m`` of the robot get ``near_margin_m`` more: the camera sees
    none of a surface that close, so its seen points may not be its nearest.
    """
    base = robot_width_m / 2 + config.margin_m
    near = np.hypot(pts[:, 0], pts[:, 1]) < config.near_radius_m
    return base + config.near_margin_m * near
