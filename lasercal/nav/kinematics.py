"""Differential-drive kinematics (paper eq 19, corrected) and exact integration over a step.

The paper's eq 19 has two identical columns, so speed and turn rate would both follow
``omega_L + omega_R`` (``docs/paper-errata.md``). lasercal uses the standard differential
drive: wheel radius ``b``, half axle ``s``, ``v = b (omega_R + omega_L) / 2``,
``omega = b (omega_R - omega_L) / (2 s)``, and integrates the unicycle exactly over a step
(an arc of constant curvature), so a constant command gives the same pose whatever the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError

__all__ = ["DriveSpec", "body_velocity", "dead_reckon", "integrate_pose", "wheel_speeds"]


@dataclass(frozen=True)
class DriveSpec:
    """Geometry and limits of a differential-drive robot (defaults: a small research robot).

    Parameters
    ----------
    wheel_radius_m : float
        ``b`` in eq 19, metres.
    half_axle_m : float
        ``s`` in eq 19: half the distance between the wheels, metres.
    max_wheel_speed_rad_s : float
        Wheel speed limit, rad/s (10 rad/s with ``b`` = 0.05 m is 0.5 m/s straight ahead).
    """

    wheel_radius_m: float = 0.05
    half_axle_m: float = 0.17
    max_wheel_speed_rad_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("wheel_radius_m", "half_axle_m", "max_wheel_speed_rad_s"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"DriveSpec.{name}: expected a positive number, got {value}")


def body_velocity(
    omega_l: ArrayLike, omega_r: ArrayLike, *, drive: DriveSpec = DriveSpec()
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Forward speed and turn rate from the wheel speeds (eq 19, corrected).

    Parameters
    ----------
    omega_l, omega_r : float or (N,) float array
        Left and right wheel speeds, rad/s, positive driving forward.
    drive : DriveSpec
        Wheel radius ``b`` and half axle ``s``.

    Returns
    -------
    v : float array, m/s
        ``b (omega_R + omega_L) / 2``.
    omega : float array, rad/s, counter-clockwise positive
        ``b (omega_R - omega_L) / (2 s)``.

    Notes
    -----
    Eq 19 as printed is rank 1 (``docs/paper-errata.md``, "Kinematics"); this is its corrected form.

    Examples
    --------
    >>> v, w = body_velocity(-2.0, 2.0)
    >>> float(v), round(float(w), 4)
    (0.0, 0.5882)
    """
    wl = np.asarray(omega_l, dtype=np.float64)
    wr = np.asarray(omega_r, dtype=np.float64)
    if wl.ndim == 0 and wr.ndim == 0:  # numpy scalars: the same numbers, sooner than 0-d arrays
        wl, wr = wl[()], wr[()]
    b, s = drive.wheel_radius_m, drive.half_axle_m
    return b * (wr + wl) / 2.0, b * (wr - wl) / (2.0 * s)


def wheel_speeds(v_m_s: float, omega_rad_s: float, *,
                 drive: DriveSpec = DriveSpec()) -> tuple[float, float]:
    """Wheel speeds of a forward speed and turn rate: :func:`body_velocity` inverted.

    Parameters
    ----------
    v_m_s, omega_rad_s : float
        Forward speed (negative: backward), m/s, and turn rate, rad/s.
    drive : DriveSpec

    Returns
    -------
    omega_l, omega_r : float
        ``((v - omega s) / b, (v + omega s) / b)``, rad/s, not limited.

    Examples
    --------
    >>> wheel_speeds(0.25, 0.0)
    (5.0, 5.0)
    """
    b, s = drive.wheel_radius_m, drive.half_axle_m
    return (v_m_s - omega_rad_s * s) / b, (v_m_s + omega_rad_s * s) / b


def integrate_pose(
    pose: ArrayLike,
    omega_l: float,
    omega_r: float,
    dt: float,
    *,
    drive: DriveSpec = DriveSpec(),
) -> NDArray[np.float64]:
    """Pose after driving constant wheel speeds for ``dt`` seconds, integrated exactly.

    Parameters
    ----------
    pose : (3,) float array
        ``(x, y, theta)`` in the world frame, metres and radians (theta counter-clockwise from x).
    omega_l, omega_r : float
        Wheel speeds held over the step, rad/s.
    dt : float
        Step, seconds (>= 0).
    drive : DriveSpec

    Returns
    -------
    (3,) float array
        The new pose; theta wrapped to (-pi, pi].

    Raises
    ------
    ValueError
        If ``pose`` is not three finite numbers or ``dt`` is negative.

    Notes
    -----
    ``x' = v cos theta``, ``y' = v sin theta``, ``theta' = omega`` (eq 19). Over a
    step of constant ``v, omega`` the path is an arc: ``dx = v (sin(theta + omega dt) -
    sin theta) / omega`` and so on, with the straight line as the limit ``omega -> 0``.

    Examples
    --------
    >>> integrate_pose([0.0, 0.0, 0.0], 4.0, 4.0, 1.0).round(6).tolist()
    [0.2, 0.0, 0.0]
    """
    p = np.asarray(pose, dtype=np.float64).ravel()
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ConfigError(f"pose: expected (x, y, theta) finite, got {pose!r}")
    if not dt >= 0:
        raise ConfigError(f"dt: expected >= 0 seconds, got {dt}")
    v_m_s, w_rad_s = body_velocity(omega_l, omega_r, drive=drive)
    v, w = float(v_m_s), float(w_rad_s)
    x, y, th = p
    dth = w * dt
    if abs(dth) < 1e-9:
        # Second-order expansion of the arc: exact to O(dth^2) relative, far below float noise.
        mid = th + dth / 2.0
        x, y = x + v * dt * np.cos(mid), y + v * dt * np.sin(mid)
    else:
        r = v / w
        x += r * (np.sin(th + dth) - np.sin(th))
        y -= r * (np.cos(th + dth) - np.cos(th))
    return np.array([x, y, _wrap(th + dth)])


def dead_reckon(
    wheel_speeds: ArrayLike,
    dt: float | ArrayLike,
    *,
    start: ArrayLike = (0.0, 0.0, 0.0),
    drive: DriveSpec = DriveSpec(),
) -> NDArray[np.float64]:
    """Poses from a sequence of wheel commands, each held for its step (odometry).

    Parameters
    ----------
    wheel_speeds : (N, 2) float array
        ``(omega_l, omega_r)`` per step, rad/s.
    dt : float or (N,) float array
        Duration of each step, seconds.
    start : (3,) float array
        Pose before the first step, ``(x, y, theta)``.
    drive : DriveSpec

    Returns
    -------
    (N + 1, 3) float array
        The start pose followed by the pose after each step.

    Raises
    ------
    ValueError
        If ``wheel_speeds`` is not (N, 2) or ``dt`` has the wrong length.

    Examples
    --------
    >>> dead_reckon([[4.0, 4.0], [4.0, 4.0]], 0.5)[-1].round(6).tolist()
    [0.2, 0.0, 0.0]
    """
    w = np.asarray(wheel_speeds, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] != 2:
        raise ConfigError(f"wheel_speeds: expected shape (N, 2), got {w.shape}")
    steps = np.broadcast_to(np.asarray(dt, dtype=np.float64), (w.shape[0],))
    out = np.empty((w.shape[0] + 1, 3))
    out[0] = np.asarray(start, dtype=np.float64)
    for i in range(w.shape[0]):
        out[i + 1] = integrate_pose(out[i], w[i, 0], w[i, 1], float(steps[i]), drive=drive)
    return out


def _wrap(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = float(np.mod(angle + np.pi, 2.0 * np.pi) - np.pi)
    return np.pi if a == -np.pi else a
