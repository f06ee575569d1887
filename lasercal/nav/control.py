"""Wheel-speed controllers of the paper: turning (eq 21) and set point (eq 22), with saturation.

Both produce ``(omega_L, omega_R)`` in rad/s. A wheel-speed limit is applied by scaling both wheels
by the same factor, so the ratio of the wheels (the curvature of the path) survives; clipping
each wheel separately would straighten a turn exactly when it matters
(``docs/paper-errata.md``).

Gains (defaults of :class:`ControlConfig`, for ``b`` = 0.05 m, ``s`` = 0.17 m, 10 rad/s):

- ``g1 = 2 rad/s``: forward part of a turn, ``v = b g1 = 0.10 m/s``, slow enough that the robot
  covers only 3 mm per frame at 30 Hz while its camera sweeps past the obstacle.
- ``g2 = 3 rad/s``: turn part, ``omega = b g2 / s = 0.88 rad/s``, a quarter turn in 1.8 s and a
  turning radius ``v / omega = 0.11 m``, well inside a 0.8 m safe distance.
- ``g3 = 6 rad/s per m``: distance gain, ``v = b g3 e_d`` gives a time constant
  ``1 / (b g3) = 3.3 s`` (0.3 m/s at 1 m from the set point; the 10 rad/s limit caps it at
  0.5 m/s beyond 1.7 m).
- ``g4 = 7 rad/s per rad``: heading gain, ``omega = b g4 e_theta / s`` gives a time constant
  ``s / (b g4) = 0.49 s``, i.e. 15 frames at 30 Hz: fast enough to line up on a gap within a
  robot length, slow enough to stay well inside the discrete-time stability limit (2 frames).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from lasercal.errors import ConfigError

__all__ = ["ControlConfig", "WheelCommand", "saturate", "setpoint_command", "turn_command"]


@dataclass(frozen=True)
class ControlConfig:
    """Gains of eq 21 and 22 and the wheel-speed limit (see the module docstring for the choice).

    Parameters
    ----------
    g1, g2 : float
        Eq 21: forward and turning parts of a turn, rad/s.
    g3 : float
        Eq 22 distance gain, rad/s per metre of ``e_d``.
    g4 : float
        Eq 22 heading gain, rad/s per radian of ``e_theta``.
    max_wheel_speed_rad_s : float
        Limit applied by scaling both wheels (:func:`saturate`).
    """

    g1: float = 2.0
    g2: float = 3.0
    g3: float = 6.0
    g4: float = 7.0
    max_wheel_speed_rad_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("g1", "g2", "g3", "g4", "max_wheel_speed_rad_s"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ConfigError(
                    f"ControlConfig.{name}: expected a finite number >= 0, got {value}")


@dataclass(frozen=True)
class WheelCommand:
    """Left and right wheel speeds, rad/s, positive driving forward."""

    omega_l: float
    omega_r: float


def saturate(omega_l: float, omega_r: float, limit: float) -> WheelCommand:
    """Scale both wheel speeds by one factor so that neither exceeds ``limit``.

    Parameters
    ----------
    omega_l, omega_r : float
        Wheel speeds, rad/s.
    limit : float
        Largest allowed magnitude, rad/s (> 0).

    Returns
    -------
    WheelCommand
        ``(omega_l, omega_r) * min(1, limit / max(|omega_l|, |omega_r|))``.

    Raises
    ------
    ValueError
        If ``limit`` is not positive or a speed is not finite.

    Examples
    --------
    >>> saturate(5.0, 20.0, 10.0)
    WheelCommand(omega_l=2.5, omega_r=10.0)
    """
    if not limit > 0:
        raise ConfigError(f"limit: expected a positive wheel-speed limit, got {limit}")
    if not (np.isfinite(omega_l) and np.isfinite(omega_r)):
        raise ConfigError(f"wheel speeds: expected finite values, got {omega_l}, {omega_r}")
    peak = max(abs(omega_l), abs(omega_r))
    scale = 1.0 if peak <= limit else limit / peak
    return WheelCommand(float(omega_l * scale), float(omega_r * scale))


def turn_command(
    direction: Literal["left", "right"],
    *,
    config: ControlConfig = ControlConfig(),
    forward_scale: float = 1.0,
) -> WheelCommand:
    """Wheel speeds of a turn (eq 21): ``[omega_L, omega_R] = [g1 + mu g2, g1 - mu g2]``.

    Parameters
    ----------
    direction : {"left", "right"}
        ``mu = -1`` turns left (the right wheel is faster), ``mu = +1`` turns right.
    config : ControlConfig
    forward_scale : float
        Multiplies ``g1`` (0 turns in place; used when the stripe is missing), in [0, 1].

    Returns
    -------
    WheelCommand
        Saturated by :func:`saturate`.

    Raises
    ------
    ValueError
        For another ``direction`` or a ``forward_scale`` outside [0, 1].

    Examples
    --------
    >>> turn_command("left")
    WheelCommand(omega_l=-1.0, omega_r=5.0)
    """
    if direction not in ("left", "right"):
        raise ConfigError(f"direction: expected 'left' or 'right', got {direction!r}")
    if not 0.0 <= forward_scale <= 1.0:
        raise ConfigError(f"forward_scale: expected a value in [0, 1], got {forward_scale}")
    mu = -1.0 if direction == "left" else 1.0
    g1 = config.g1 * forward_scale
    return saturate(g1 + mu * config.g2, g1 - mu * config.g2, config.max_wheel_speed_rad_s)


def setpoint_command(
    goal_robot: ArrayLike,
    *,
    d_s: float = 0.3,
    config: ControlConfig = ControlConfig(),
    speed_scale: float = 1.0,
) -> WheelCommand:
    """Wheel speeds toward a set point (eq 22): ``g3 e_d [1, 1] + g4 e_theta [-1, 1]``.

    Parameters
    ----------
    goal_robot : (2,) float array
        Goal ``(x_r, y_r)`` in the robot frame (x forward, y left), metres.
    d_s : float
        Stop this far short of the goal, metres (``e_d = hypot(x_r, y_r) - d_s``); 0 for a virtual
        target such as a gap midpoint.
    config : ControlConfig
    speed_scale : float
        Multiplies the forward part ``g3 e_d`` (slow-down near unseen danger), in [0, 1].

    Returns
    -------
    WheelCommand
        Saturated by :func:`saturate`. A negative ``e_d`` (closer than ``d_s``) drives backwards,
        as eq 22 says; the policy stops before that (``arrived``).

    Raises
    ------
    ValueError
        If ``goal_robot`` is not two finite numbers, ``d_s`` is negative or ``speed_scale`` is
        outside [0, 1].

    Notes
    -----
    ``e_theta = atan2(y_r, x_r)`` wrapped to (-pi, pi]: a goal on the left (``e_theta > 0``) speeds
    up the right wheel (``docs/paper-errata.md``; ``atan2(x_c, z_c)`` in camera axes would steer
    away).

    Examples
    --------
    >>> c = setpoint_command([1.3, 0.0], d_s=0.3)
    >>> c.omega_l == c.omega_r == 6.0
    True
    >>> c = setpoint_command([1.0, 0.5], d_s=0.0)
    >>> c.omega_r > c.omega_l
    True
    """
    g = np.asarray(goal_robot, dtype=np.float64).ravel()
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise ConfigError(f"goal_robot: expected (x, y) finite, robot frame, got {goal_robot!r}")
    if not d_s >= 0:
        raise ConfigError(f"d_s: expected a distance >= 0 metres, got {d_s}")
    if not 0.0 <= speed_scale <= 1.0:
        raise ConfigError(f"speed_scale: expected a value in [0, 1], got {speed_scale}")
    e_theta = float(np.arctan2(g[1], g[0]))
    e_d = float(np.hypot(g[0], g[1])) - d_s
    fwd = config.g3 * e_d * speed_scale
    turn = config.g4 * e_theta
    return saturate(fwd - turn, fwd + turn, config.max_wheel_speed_rad_s)
