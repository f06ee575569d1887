"""The turn's sweep: a long robot's corners swing out when it turns.

A rectangular robot turning about its centre sweeps the circle through its corners: a point
beside it, clear of its sides, is struck by a rear corner when it turns away from the point
and by a front corner when it turns toward it. The detour's corridors and the side guard
(:mod:`lasercal.nav.detour`) judge a point by the robot's width; for a robot of known length
(``PolicyConfig.robot_length_m``) this guard checks, every frame, the rotation the decision
asks for over the next ``rotation_rad``: each remembered point rotated about the centre must
stay outside the rectangle grown by ``margin_m``. A blocked turn is made the other way if that
sweep is clear, else the robot drives straight on if its corridor ahead is clear, else it stops
and waits (the memory, or a later frame, may free it). Steering while driving turns the body
too and is checked the same way; blocked, the robot drives straight on.

Without a length the robot is taken as round (it sweeps nothing) and the guard does nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, require_positive
from lasercal.nav.table1 import Decision, NavDecision

__all__ = ["Guarded", "SweepConfig", "sweep_blocked", "sweep_guard"]


@dataclass(frozen=True)
class SweepConfig:
    """How far ahead a turn is checked, and with what clearance.

    Parameters
    ----------
    rotation_rad : float
        Rotation checked ahead of the current heading (about 7 frames of an in-place turn).
    step_rad : float
        Step of the check.
    margin_m : float
        Clearance around the rectangle, metres.
    ahead_m : float
        Length of the corridor straight ahead that driving on needs clear.
    """

    rotation_rad: float = 0.2
    step_rad: float = 0.02
    margin_m: float = 0.03
    ahead_m: float = 0.3

    def __post_init__(self) -> None:
        require_positive(self, "rotation_rad", "step_rad", "ahead_m")
        if not self.margin_m >= 0:
            raise ConfigError(f"SweepConfig.margin_m: expected >= 0, got {self.margin_m}")


def sweep_blocked(pts: NDArray[np.float64], sign: float, *, robot_width_m: float,
                  robot_length_m: float, config: SweepConfig = SweepConfig()) -> bool:
    """Whether turning by up to ``config.rotation_rad`` (left if ``sign > 0``) strikes a point.

    Parameters
    ----------
    pts : (M, 2) float array
        Remembered points, robot frame (x forward, y left), metres.
    sign : float
        +1: turning left (counter-clockwise), -1: right.
    robot_width_m, robot_length_m : float
        The rectangle, centred on the robot frame's origin.
    config : SweepConfig

    Returns
    -------
    bool

    Examples
    --------
    >>> beside = np.array([[-0.2, 0.26]])   # clear of a 0.43 x 0.508 m body, near its rear
    >>> sweep_blocked(beside, -1.0, robot_width_m=0.43, robot_length_m=0.508)   # rear corner
    True
    >>> sweep_blocked(beside, 1.0, robot_width_m=0.43, robot_length_m=0.508)
    False
    """
    half = np.array([robot_length_m, robot_width_m]) / 2 + config.margin_m
    near = pts[np.hypot(pts[:, 0], pts[:, 1]) < np.hypot(*half)]
    if len(near) == 0:
        return False
    # turning the body by +a moves the points by -a in its frame
    a = -sign * np.arange(config.step_rad, config.rotation_rad + 1e-12, config.step_rad)
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    x = c * near[:, 0] - s * near[:, 1]
    y = s * near[:, 0] + c * near[:, 1]
    return bool(((np.abs(x) < half[0]) & (np.abs(y) < half[1])).any())


def _turn_sign(decision: NavDecision) -> float:
    """The rotation the decision asks for: +1 left, -1 right, 0 none."""
    k = decision.kind
    if k is Decision.TURN_LEFT:
        return 1.0
    if k is Decision.TURN_RIGHT:
        return -1.0
    if k is Decision.KEEP_HEADING:
        return float(np.sign(decision.heading_error))
    if decision.goal_robot is not None and k in (Decision.GO_TO_TARGET, Decision.PASS_GAP):
        return float(np.sign(decision.goal_robot[1]))
    return 0.0


class Guarded(NamedTuple):
    """What :func:`sweep_guard` made of a decision.

    Parameters
    ----------
    decision : NavDecision
    held : float
        The turn the guard imposes (+1 left, -1 right, 0 none): pass it to the next frame's
        call.
    stopped : bool
        Every turn strikes a point and the way ahead is not clear: the guard stops the robot.
    """

    decision: NavDecision
    held: float
    stopped: bool = False


def sweep_guard(decision: NavDecision, pts: NDArray[np.float64], held: float = 0.0, *,
                robot_width_m: float, robot_length_m: float | None,
                config: SweepConfig = SweepConfig()) -> Guarded:
    """The decision, or the other turn, straight on, or a stop when its turn strikes a point.

    Parameters
    ----------
    decision : NavDecision
    pts : (M, 2) float array
        Remembered points, robot frame, metres (seen this frame or not).
    held : float
        The turn this guard imposed last frame (+1 left, -1 right, 0 none). It is kept while
        its sweep is clear and the decision still asks for a turn: the turn asked for is clear
        again a frame later, by the step just made, and taking it would turn the robot back.
    robot_width_m : float
    robot_length_m : float or None
        None: a round robot, the decision is returned as it is.
    config : SweepConfig

    Returns
    -------
    Guarded
    """
    sign = _turn_sign(decision)
    if robot_length_m is None or sign == 0.0:
        return Guarded(decision, 0.0)
    length = robot_length_m

    def blocked(turn: float) -> bool:
        return sweep_blocked(pts, turn, robot_width_m=robot_width_m, robot_length_m=length,
                             config=config)

    turning = decision.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT)
    if turning and held == -sign and not blocked(held):
        return Guarded(_turned(decision, held, "; still the other way in place"), held)
    if not blocked(sign):
        return Guarded(decision, 0.0)
    if turning and not blocked(-sign):
        return Guarded(_turned(decision, -sign, "; a corner would strike a point: the other "
                               "way in place"), -sign)
    half = robot_width_m / 2 + config.margin_m
    ahead = (pts[:, 0] > 0) & (pts[:, 0] < robot_length_m / 2 + config.ahead_m) & (
        np.abs(pts[:, 1]) < half)
    free = not bool(np.any(ahead))
    why = ("; a corner would strike a point: straight on" if free
           else "; every turn strikes a point: stop")
    straight = NavDecision(Decision.KEEP_HEADING, decision.reason + why,
                           d_l_bar=decision.d_l_bar, d_r_bar=decision.d_r_bar,
                           sides=decision.sides, any_cut=decision.any_cut, heading_error=0.0,
                           forward_scale=(1.0 if turning else decision.forward_scale) if free
                           else 0.0, detour=decision.detour)
    return Guarded(straight, 0.0, stopped=not free)


def _turned(decision: NavDecision, sign: float, why: str) -> NavDecision:
    kind = Decision.TURN_LEFT if sign > 0 else Decision.TURN_RIGHT
    return replace(decision, kind=kind, forward_scale=0.0, reason=decision.reason + why)
