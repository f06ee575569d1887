"""Wedged between posts: drive back the way the robot came.

A long robot that has driven close to posts can be boxed in so that the way ahead is too close
and a corner strikes a remembered point whichever way it turns (:mod:`lasercal.nav.sweep`). The
sweep guard then turns it a few degrees one way, then the other, for as long as the run lasts.
Turning cannot free it, and backing straight out strikes posts beside it that the 56 degree
camera never saw. The one way known to be free is the one it came by.

So the policy keeps a trail of its odometry poses, and counts the rocking: each time the sweep
guard starts imposing a turn while the robot is within ``still_m`` of where the first such turn
began. After ``flips`` of them, or ``stall_frames`` frames in a row on which it stops because
every turn strikes a point, the robot retraces the trail backward for ``back_m``: each frame
it drives the arc from where it is to the trail's previous pose (``NavDecision.arc``). The
trail holds every frame's pose, and the kinematics integrate an arc exactly, so in a static
world the body sweeps only where it has been (on wheels that slip, where odometry says it has
been). A run of turns in place is kept as one net turn
(its angle unwrapped), which lies within the headings the run visited. Where the robot was
wedged is remembered as an obstacle, the front edge of its body (:func:`wedge_points`).

Back where it came from, the robot would take the same way again: the reactive policy decides
from the same map. So for ``guide_m`` of travel after a retrace it steers along the shortest path
to the goal through the remembered map (:mod:`lasercal.nav.global_planner`, cells closer than
half the width plus ``clearance_m`` to a point are blocked), the wedge's points included, and
the posts the robot has left behind (up to ``MemoryConfig.map_range_m``): from the reactive
policy's 1.5 m alone, the path led back into the pocket. The guidance starts on the frame
:func:`retrace_step` says the retrace is over: once its last step is driven, or when the trail
is spent.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, require_positive
from lasercal.frames import wrap_angle
from lasercal.nav.table1 import Decision, NavDecision

__all__ = ["RetraceConfig", "RetraceState", "arc_to", "record_pose", "retrace_step",
           "watch_rocking", "wedge_points"]

_AT_M, _AT_RAD = 1e-6, 1e-6  # a trail pose is reached (the arcs land on it to ~1e-15)

Pose = tuple[float, float, float]  # x, y (metres) and the heading unwrapped (radians)


@dataclass(frozen=True)
class RetraceConfig:
    """When the robot counts as wedged, and how far it retraces (module docstring).

    Parameters
    ----------
    flips : int
        Turns the sweep guard starts, with the robot within ``still_m`` of where the first
        began, that make it wedged.
    still_m : float
        "Without getting anywhere", metres.
    stall_frames : int
        Frames in a row stopped by the sweep guard that make the robot wedged.
    back_m : float
        Path length retraced, metres (less if the trail is shorter).
    trail_poses : int
        Poses the trail keeps, the newest.
    mark_step_m : float
        Spacing of the points remembered along the wedged body's front edge, metres.
    guide_m : float
        Travel after a retrace steered along the planned path, metres.
    clearance_m : float
        The planned path keeps half the width plus this from every point, metres.
    lookahead_m : float
        The robot steers to the path's point this far ahead, metres.
    """

    flips: int = 3
    still_m: float = 0.05
    stall_frames: int = 30
    back_m: float = 0.6
    trail_poses: int = 1000
    mark_step_m: float = 0.05
    guide_m: float = 3.0
    clearance_m: float = 0.03
    lookahead_m: float = 0.5

    def __post_init__(self) -> None:
        if min(self.flips, self.stall_frames) < 1 or self.trail_poses < 2:
            raise ConfigError("RetraceConfig: flips and stall_frames must be >= 1 and "
                              f"trail_poses >= 2, got {self.flips}, {self.stall_frames}, "
                              f"{self.trail_poses}")
        require_positive(self, "still_m", "back_m", "mark_step_m", "lookahead_m")


@dataclass(frozen=True)
class RetraceState:
    """The trail and the rocking between frames (start with ``RetraceState()``).

    Parameters
    ----------
    trail : tuple of (x, y, heading)
        Odometry poses, oldest first, headings unwrapped (continuous from frame to frame).
    flips : int
        Turns the sweep guard started near ``anchor``.
    anchor : (2,) tuple or None
        Odometry position where the first of them began.
    stalled : int
        Frames in a row stopped by the sweep guard.
    retracing : bool
        A retrace is in progress (its last step may be under way with ``left_m`` spent).
    left_m : float
        Path length still to retrace, counted as each step of the trail is begun.
    guided_m : float
        Travel still to steer along the planned path (0: not guided).
    """

    trail: tuple[Pose, ...] = ()
    flips: int = 0
    anchor: tuple[float, float] | None = None
    stalled: int = 0
    retracing: bool = False
    left_m: float = 0.0
    guided_m: float = 0.0


def record_pose(state: RetraceState, odom_pose: NDArray[np.float64],
                config: RetraceConfig = RetraceConfig()) -> RetraceState:
    """The trail with this frame's odometry pose added, and the guided travel left less its step.

    A pose where the robot stands still is not added; a turn in place that follows another
    replaces it, so a run of them is one net turn.

    Parameters
    ----------
    state : RetraceState
    odom_pose : (3,) float array
        ``(x, y, theta)``, metres and radians.
    config : RetraceConfig

    Returns
    -------
    RetraceState
    """
    x, y, th = float(odom_pose[0]), float(odom_pose[1]), float(odom_pose[2])
    trail = state.trail
    if not trail:
        return replace(state, trail=((x, y, th),))
    last = trail[-1]
    pose = (x, y, last[2] + wrap_angle(th - last[2]))
    if state.guided_m > 0:
        state = replace(state, guided_m=max(0.0, state.guided_m - float(np.hypot(
            x - last[0], y - last[1]))))
    if x == last[0] and y == last[1]:   # a turn in place leaves x, y bit for bit
        if pose[2] == last[2]:
            return state
        if len(trail) > 1 and trail[-2][:2] == last[:2]:
            return replace(state, trail=(*trail[:-1], pose))
    return replace(state, trail=(*trail[-config.trail_poses + 1:], pose))


def watch_rocking(state: RetraceState, odom_pose: NDArray[np.float64], *, started: bool,
                  stopped: bool, config: RetraceConfig = RetraceConfig()
                  ) -> tuple[RetraceState, bool]:
    """Count the sweep guard's turns without getting anywhere, and its stops; start a retrace.

    Parameters
    ----------
    state : RetraceState
    odom_pose : (3,) float array
    started : bool
        The sweep guard started imposing a turn this frame.
    stopped : bool
        The sweep guard stopped the robot this frame (every turn strikes a point).
    config : RetraceConfig

    Returns
    -------
    state : RetraceState
    wedged : bool
        The robot is wedged (``flips`` turns or ``stall_frames`` stops): ``state`` now
        retraces (``retracing``) ``back_m``.
    """
    xy = (float(odom_pose[0]), float(odom_pose[1]))
    anchor, flips = state.anchor, state.flips
    if anchor is not None and np.hypot(xy[0] - anchor[0], xy[1] - anchor[1]) > config.still_m:
        anchor, flips = None, 0
    if started:
        anchor, flips = (xy if anchor is None else anchor), flips + 1
    stalled = state.stalled + 1 if stopped else 0
    if flips >= config.flips or stalled >= config.stall_frames:
        return replace(state, anchor=None, flips=0, stalled=0, retracing=True,
                       left_m=config.back_m), True
    if (anchor, flips, stalled) == (state.anchor, state.flips, state.stalled):
        return state, False
    return replace(state, anchor=anchor, flips=flips, stalled=stalled), False


def retrace_step(state: RetraceState, odom_pose: NDArray[np.float64]
                 ) -> tuple[NavDecision | None, RetraceState]:
    """The arc back along the trail for this frame, or None when the retrace is over.

    Parameters
    ----------
    state : RetraceState
        Retracing (``retracing``).
    odom_pose : (3,) float array

    Returns
    -------
    decision : NavDecision or None
        A ``retrace`` decision whose ``arc`` leads to the trail's previous pose (the wheel
        speed limit may make it a part of that arc).
    state : RetraceState
        The trail without the poses reached; ``left_m`` less the length of each step of the
        trail as it is begun. Over (``retracing`` False, ``left_m`` 0) on the first trail
        pose reached once ``back_m`` is driven, or when the trail is spent.
    """
    over = replace(state, retracing=False, left_m=0.0)
    trail = state.trail
    if not trail:
        return None, over
    last = trail[-1]
    here = (float(odom_pose[0]), float(odom_pose[1]),
            last[2] + wrap_angle(float(odom_pose[2]) - last[2]))
    left = state.left_m
    while len(trail) > 1 and _at(here, trail[-1]):
        if left <= 0:
            return None, replace(over, trail=trail)
        left -= float(np.hypot(trail[-1][0] - trail[-2][0], trail[-1][1] - trail[-2][1]))
        trail = trail[:-1]
    if len(trail) == 1 and _at(here, trail[0]):
        return None, replace(over, trail=trail)
    dist, turn = arc_to(here, trail[-1])
    decision = NavDecision(Decision.RETRACE, f"wedged: retracing the trail ({left:.2f} m to go)",
                           forward_scale=0.0, arc=(dist, turn))
    return decision, replace(state, trail=trail, left_m=left)


def _at(a: Pose, b: Pose) -> bool:
    return abs(a[0] - b[0]) < _AT_M and abs(a[1] - b[1]) < _AT_M and abs(a[2] - b[2]) < _AT_RAD


def arc_to(start: Pose, end: Pose) -> tuple[float, float]:
    """The arc from one pose to another: signed path length (metres) and turn (radians).

    Exact when ``end`` lies on a circle (or line) tangent to ``start``'s heading, as every pose
    that one constant wheel command leads to does; the turn is ``end``'s heading less
    ``start``'s, unwrapped.

    Parameters
    ----------
    start, end : (x, y, heading)

    Returns
    -------
    distance_m : float
        Negative backward.
    turn_rad : float

    Examples
    --------
    >>> d, t = arc_to((0.0, 0.0, 0.0), (1.0, 1.0, np.pi / 2))   # a quarter circle, radius 1
    >>> round(d, 6), round(t, 6)
    (1.570796, 1.570796)
    """
    turn = end[2] - start[2]
    c, s = np.cos(start[2]), np.sin(start[2])
    ex, ey = end[0] - start[0], end[1] - start[1]
    dx, dy = c * ex + s * ey, -s * ex + c * ey
    chord = float(np.hypot(dx, dy))
    if chord == 0.0:
        return 0.0, turn
    half = turn / 2
    # the chord points along the heading half way through the turn; the arc is that much longer
    along = dx * np.cos(half) + dy * np.sin(half)
    length = chord * (half / np.sin(half) if abs(half) > 1e-9 else 1.0)
    return float(np.copysign(length, along)), turn


def wedge_points(odom_pose: NDArray[np.float64], *, robot_width_m: float,
                 robot_length_m: float, config: RetraceConfig = RetraceConfig()
                 ) -> NDArray[np.float64]:
    """Points along the front edge of the body, odometry frame: where it was wedged.

    Parameters
    ----------
    odom_pose : (3,) float array
    robot_width_m, robot_length_m : float
    config : RetraceConfig
        ``mark_step_m``: their spacing.

    Returns
    -------
    (N, 2) float array
    """
    n = max(2, int(np.ceil(robot_width_m / config.mark_step_m)) + 1)
    y = np.linspace(-robot_width_m / 2, robot_width_m / 2, n)
    x = np.full(n, robot_length_m / 2)
    c, s = np.cos(odom_pose[2]), np.sin(odom_pose[2])
    return np.column_stack([odom_pose[0] + c * x - s * y, odom_pose[1] + s * x + c * y])
