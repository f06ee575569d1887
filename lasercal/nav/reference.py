"""A reference reactive planner on the same sensor: the dynamic window approach (DWA).

Fox, Burgard and Thrun (1997): sample speed pairs ``(v, omega)`` reachable within one control
period (the dynamic window), roll each out as an arc over a short horizon against the obstacle
points of this frame's scan, drop those that could not brake before the nearest contact, and pick
the best weighted sum of heading toward the goal, clearance and speed. DWA is the usual baseline
of the BARN benchmark (about 85 % success there with a full 2-D lidar).

Here it sees exactly what the Table 1 policy sees: the stripe's per-column scan of one frame
(``FrameMap.scan_*``). Obstacle returns are points; a column without any return is danger, not
free space (``docs/paper-errata.md``), so it becomes a point at ``blind_range_m``. Beyond the
camera's field of view (56 deg) there is no information, so, like the Table 1 policy, DWA is
given a short memory of the scan's obstacle points in the odometry frame
(:func:`remember_points`, the horizon of :class:`lasercal.nav.memory.MemoryConfig`):
without it, it clips obstacles it has just turned away from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.frames import wrap_angle
from lasercal.nav.control import WheelCommand, saturate
from lasercal.nav.kinematics import DriveSpec, wheel_speeds
from lasercal.sensing.localmap import FrameMap

__all__ = ["DWAConfig", "DWAResult", "arc_command", "dwa_command", "remember_points",
           "scan_points"]


@dataclass(frozen=True)
class DWAConfig:
    """Tunables of the dynamic window approach.

    Parameters
    ----------
    max_speed_m_s, max_turn_rad_s : float
        Limits of the forward speed and turn rate (also capped by the wheel limit).
    accel_m_s2, turn_accel_rad_s2 : float
        Reachable change per second: the dynamic window is these times ``period_s``.
    period_s : float
        Control period, seconds (30 Hz).
    horizon_s : float
        Roll-out horizon of each arc, seconds.
    n_v, n_omega : int
        Samples across the window.
    robot_radius_m, margin_m : float
        Footprint radius and extra clearance kept from every point.
    w_heading, w_clearance, w_speed : float
        Weights of the three normalised scores.
    blind_range_m : float
        Range given to a scan column without return.
    point_stride : int
        Use every ``point_stride``-th scan point (the scan is far denser than the arcs need).
    d_s, arrive_tolerance_m : float
        Stop ``d_s`` short of the goal; arrived within ``d_s + arrive_tolerance_m``.
    memory_frames, memory_range_m, memory_stride : int, float, int
        Obstacle memory of the closed loop (:func:`remember_points`): frames a return is kept,
        the range beyond which it is dropped, every ``memory_stride``-th scan point. The
        horizon of ``dwa`` (:class:`lasercal.nav.dwa.DWAPlannerConfig`), 30 s: the Table 1
        policy keeps returns longer for its retrace (:class:`lasercal.nav.memory.MemoryConfig`),
        and DWA alone, kept as long, reached 60 % of the BARN sample against 70 %.
    """

    max_speed_m_s: float = 0.4
    max_turn_rad_s: float = 1.5
    accel_m_s2: float = 1.0
    turn_accel_rad_s2: float = 4.0
    period_s: float = 1.0 / 30.0
    horizon_s: float = 2.0
    n_v: int = 7
    n_omega: int = 21
    robot_radius_m: float = 0.2
    margin_m: float = 0.05
    w_heading: float = 0.6
    w_clearance: float = 1.0
    w_speed: float = 0.5
    blind_range_m: float = 0.4
    point_stride: int = 4
    d_s: float = 0.3
    arrive_tolerance_m: float = 0.05
    memory_frames: int = 900
    memory_range_m: float = 1.5
    memory_stride: int = 1


@dataclass(frozen=True)
class DWAResult:
    """The chosen command and why.

    Parameters
    ----------
    command : WheelCommand
    v_m_s, omega_rad_s : float
        The chosen body speeds.
    arrived : bool
    n_admissible : int
        Sampled arcs that can brake before any contact (0: the robot turns in place).
    clearance_m : float
        Clearance of the chosen arc over the horizon, metres (inf without points).
    """

    command: WheelCommand
    v_m_s: float
    omega_rad_s: float
    arrived: bool
    n_admissible: int
    clearance_m: float


def scan_points(frame_map: FrameMap, *, blind_range_m: float = 0.4,
                blind: bool = True) -> NDArray[np.float64]:
    """Obstacle points of a frame's scan in the robot frame (x, y), metres.

    Parameters
    ----------
    frame_map : lasercal.sensing.localmap.FrameMap
    blind_range_m : float
        Range given to columns without any return.
    blind : bool
        Columns without a return are danger (True) or unknown, left out (False).

    Returns
    -------
    (M, 2) float array
        Obstacle returns and, with ``blind``, blind columns; floor returns are free space and
        left out.
    """
    b = np.asarray(frame_map.scan_bearing_rad, dtype=np.float64)
    r = np.asarray(frame_map.scan_range_m, dtype=np.float64)
    hit = np.asarray(frame_map.scan_hit, dtype=bool)
    obst = hit & ~np.asarray(frame_map.scan_floor, dtype=bool)
    r = np.where(hit, r, blind_range_m)
    keep = obst | ~hit if blind else obst
    return np.column_stack([r[keep] * np.cos(b[keep]), r[keep] * np.sin(b[keep])])


def remember_points(
    memory_xy: NDArray[np.float64],
    memory_age: NDArray[np.int_],
    frame_map: FrameMap | None,
    pose: ArrayLike,
    *,
    frames: int = 90,
    range_m: float = 1.2,
    stride: int = 4,
    cell_m: float = 0.05,
) -> tuple[NDArray[np.float64], NDArray[np.int_]]:
    """Age and prune remembered obstacle points, then add this frame's (odometry frame).

    Parameters
    ----------
    memory_xy : (M, 2) float array
        Remembered points, odometry frame, metres.
    memory_age : (M,) int array
        Frames since each was seen.
    frame_map : FrameMap or None
    pose : (3,) float array
        Odometry pose ``(x, y, theta)`` of this frame.
    frames, range_m, stride : int, float, int
        Forget after ``frames`` frames or beyond ``range_m``; keep every ``stride``-th point.
    cell_m : float
        Keep one point (the freshest) per square cell of this side, metres.

    Returns
    -------
    memory_xy, memory_age : the updated memory
    """
    p = np.asarray(pose, dtype=np.float64)
    age = np.asarray(memory_age) + 1
    xy = np.asarray(memory_xy, dtype=np.float64).reshape(-1, 2)
    keep = (age < frames) & (np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1]) < range_m)
    xy, age = xy[keep], age[keep]
    if frame_map is None:
        return xy, age
    hit = np.asarray(frame_map.scan_hit, bool)
    obst = hit & ~np.asarray(frame_map.scan_floor, bool)
    b = np.asarray(frame_map.scan_bearing_rad, float)[obst][::max(1, stride)]
    r = np.asarray(frame_map.scan_range_m, float)[obst][::max(1, stride)]
    a = p[2] + b
    new = np.column_stack([p[0] + r * np.cos(a), p[1] + r * np.sin(a)])
    xy = np.concatenate([new, xy])
    age = np.concatenate([np.zeros(len(new), age.dtype), age])
    # one point per 5 cm cell, the freshest: the arcs need no more, and the cost stays bounded
    _, first = np.unique(np.floor(xy / cell_m).astype(np.int64), axis=0, return_index=True)
    first.sort()
    return xy[first], age[first]


def _rollouts(v: NDArray[np.float64], w: NDArray[np.float64], horizon: float,
              n_t: int) -> NDArray[np.float64]:
    """Arc positions (S, T, 2) of each (v, w) sample over the horizon, exact."""
    t = np.linspace(horizon / n_t, horizon, n_t)
    th = w[:, None] * t[None, :]
    small = np.abs(w) < 1e-6
    w_safe = np.where(small, 1.0, w)[:, None]
    x = np.where(small[:, None], v[:, None] * t, v[:, None] * np.sin(th) / w_safe)
    y = np.where(small[:, None], 0.0, v[:, None] * (1 - np.cos(th)) / w_safe)
    return np.stack([x, y], axis=-1)


def dwa_command(
    frame_map: FrameMap | None,
    goal_robot: ArrayLike | None,
    current: tuple[float, float] = (0.0, 0.0),
    *,
    memory_robot: ArrayLike | None = None,
    drive: DriveSpec | None = None,
    blind: bool = True,
    config: DWAConfig = DWAConfig(),
) -> DWAResult:
    """One step of the dynamic window approach on this frame's stripe scan.

    Parameters
    ----------
    frame_map : lasercal.sensing.localmap.FrameMap or None
        None (no stripe at all): the robot stops and turns in place.
    goal_robot : (2,) float array or None
        Goal in the robot frame; None keeps the heading (a goal 3 m straight ahead).
    current : (2,) tuple
        Current ``(v, omega)``, m/s and rad/s (the window is centred on it).
    memory_robot : (M, 2) float array, optional
        Remembered obstacle points in the robot frame (:func:`remember_points`, moved into the
        robot frame), added to this frame's.
    drive : DriveSpec, optional
        Converts ``(v, omega)`` to wheel speeds and limits them (``DriveSpec()`` by default).
    blind : bool
        Scan columns without a return are obstacles at ``config.blind_range_m`` (True), or
        unknown and left out (False: the caller judged the stripe present, as
        :func:`lasercal.nav.policy.stripe_missing` does).
    config : DWAConfig

    Returns
    -------
    DWAResult

    Examples
    --------
    >>> res = dwa_command(None, [2.0, 0.0])
    >>> res.v_m_s, res.n_admissible
    (0.0, 0)
    """
    drive = DriveSpec() if drive is None else drive
    goal = np.array([3.0, 0.0]) if goal_robot is None else np.asarray(goal_robot, float).ravel()
    if np.hypot(*goal) <= config.d_s + config.arrive_tolerance_m:
        return DWAResult(WheelCommand(0.0, 0.0), 0.0, 0.0, True, 0, float("inf"))
    if frame_map is None:
        return _command(0.0, config.max_turn_rad_s * 0.5 * np.sign(goal[1] or 1.0), drive, 0,
                        float("inf"))
    pts = scan_points(frame_map, blind_range_m=config.blind_range_m,
                      blind=blind)[::max(1, config.point_stride)]
    if memory_robot is not None:
        pts = np.concatenate([pts, np.asarray(memory_robot, dtype=np.float64).reshape(-1, 2)])
    v_max = min(config.max_speed_m_s, drive.wheel_radius_m * drive.max_wheel_speed_rad_s)
    dv, dw = config.accel_m_s2 * config.period_s, config.turn_accel_rad_s2 * config.period_s
    vs = np.linspace(max(0.0, current[0] - dv), min(v_max, current[0] + dv), config.n_v)
    ws = np.linspace(max(-config.max_turn_rad_s, current[1] - dw),
                     min(config.max_turn_rad_s, current[1] + dw), config.n_omega)
    V, W = (a.ravel() for a in np.meshgrid(vs, ws))
    n_t = 20
    path = _rollouts(V, W, config.horizon_s, n_t)
    clear = _clearance(path, pts, config.robot_radius_m + config.margin_m)
    travel = V * config.horizon_s
    # Admissible: can stop within the free travel along the arc at the given deceleration.
    free = np.clip(clear.along - config.margin_m, 0, None)
    admissible = V <= np.sqrt(2.0 * config.accel_m_s2 * free)
    if not np.any(admissible):
        return _command(0.0, config.max_turn_rad_s * 0.5 * np.sign(goal[1] or 1.0), drive, 0,
                        float(np.max(clear.min_clear)))
    end = path[:, -1, :]
    end_th = W * config.horizon_s
    bearing = np.arctan2(goal[1] - end[:, 1], goal[0] - end[:, 0]) - end_th
    heading = 1.0 - np.abs(wrap_angle(bearing)) / np.pi
    # Fox et al.'s "dist": free travel along the arc before contact (1 for a free arc).
    reach = max(v_max * config.horizon_s, 1e-9)
    clearance = np.where(np.isfinite(clear.along), np.minimum(clear.along / reach, 1.0), 1.0)
    clearance[V < 1e-3] = 0.0   # standing still proves nothing (else it is a local optimum)
    speed = travel / max(v_max * config.horizon_s, 1e-9)
    score = (config.w_heading * heading + config.w_clearance * clearance
             + config.w_speed * speed)
    score[~admissible] = -np.inf
    i = int(np.argmax(score))
    return _command(float(V[i]), float(W[i]), drive, int(admissible.sum()),
                    float(clear.min_clear[i]))


@dataclass(frozen=True)
class _Clearance:
    min_clear: NDArray[np.float64]   # (S,) smallest distance minus radius over the arc
    along: NDArray[np.float64]       # (S,) arc length travelled before the first contact


def _clearance(path: NDArray[np.float64], pts: NDArray[np.float64], radius: float) -> _Clearance:
    n_s, n_t, _ = path.shape
    if pts.shape[0] == 0:
        inf = np.full(n_s, np.inf)
        return _Clearance(inf, inf)
    # per coordinate, and the square root after the minimum: the same numbers, 8 times faster
    dx = path[:, :, None, 0] - pts[None, None, :, 0]
    dy = path[:, :, None, 1] - pts[None, None, :, 1]
    d = np.sqrt((dx * dx + dy * dy).min(-1)) - radius
    seg = np.linalg.norm(np.diff(path, axis=1, prepend=np.zeros((n_s, 1, 2))), axis=-1)
    s = np.cumsum(seg, axis=1)
    hit = d <= 0
    first = np.where(hit.any(1), hit.argmax(1), n_t - 1)
    # free travel: up to the last sample before contact (conservative by one sample)
    before = np.where(first > 0, s[np.arange(n_s), np.maximum(first - 1, 0)], 0.0)
    along = np.where(hit.any(1), before, np.inf)
    return _Clearance(d.min(1), along)


def arc_command(v_m_s: float, omega_rad_s: float, *, drive: DriveSpec) -> WheelCommand:
    """Wheel speeds that drive the arc ``(v, omega)``, saturated at the drive's wheel limit.

    Parameters
    ----------
    v_m_s, omega_rad_s : float
        Forward speed (negative: backwards) and turn rate, m/s and rad/s.
    drive : DriveSpec

    Returns
    -------
    WheelCommand
        ``((v - omega s) / b, (v + omega s) / b)``, both scaled down together to the limit.

    Examples
    --------
    >>> arc_command(0.25, 0.0, drive=DriveSpec())
    WheelCommand(omega_l=5.0, omega_r=5.0)
    """
    return saturate(*wheel_speeds(v_m_s, omega_rad_s, drive=drive), drive.max_wheel_speed_rad_s)


def _command(v: float, w: float, drive: DriveSpec, n_adm: int, clearance: float) -> DWAResult:
    return DWAResult(arc_command(v, w, drive=drive), v, w, False, n_adm, clearance)
