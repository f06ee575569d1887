"""Replay of a recorded sequence through the navigation stage (``lasercal navigate``).

Each frame goes image -> stripe -> triangulation -> local map -> target -> policy -> control; the
commands are dead-reckoned into a trajectory, since a recording has no ground truth.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError
from lasercal.nav.control import ControlConfig, WheelCommand
from lasercal.nav.kinematics import DriveSpec, integrate_pose
from lasercal.nav.policy import NavDecision, PolicyConfig, PolicyState, decide, wheel_command
from lasercal.nav.target import TargetConfig, detect_target
from lasercal.rig import Rig

__all__ = ["ReplayFrame", "ReplayResult", "commands_csv", "replay_sequence"]


@dataclass(frozen=True)
class ReplayFrame:
    """One replayed frame: what was seen, decided and commanded.

    Parameters
    ----------
    name : str
        The frame's file (or video frame) name.
    t : float
        Time of the frame, seconds (index / fps).
    n_stripe : int
        Stripe centres detected.
    obstacles : tuple of dict
        The frame's obstacles (``Obstacle.to_dict()``), robot frame.
    decision : NavDecision
    command : WheelCommand
    target_robot : (2,) tuple or None
        The target's floor position if seen.
    """

    name: str
    t: float
    n_stripe: int
    obstacles: tuple[dict[str, Any], ...]
    decision: NavDecision
    command: WheelCommand
    target_robot: tuple[float, float] | None


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """A replayed sequence: per-frame records and the dead-reckoned trajectory.

    Parameters
    ----------
    frames : tuple of ReplayFrame
    poses : (N + 1, 3) float array
        Dead-reckoned ``(x, y, theta)`` from the commands (start at the origin), frame W.
    points_world : (M, 2) float array
        Obstacle points of every frame placed with the dead-reckoned pose, frame W.
    skipped : tuple of (name, reason)
        Unreadable frames.
    """

    frames: tuple[ReplayFrame, ...]
    poses: NDArray[np.float64]
    points_world: NDArray[np.float64]
    skipped: tuple[tuple[str, str], ...]


def replay_sequence(
    images: Iterable[tuple[str, NDArray[np.uint8] | None]],
    rig: Rig,
    *,
    fps: float = 30.0,
    stripe_preset: str = "default",
    policy: PolicyConfig | None = None,
    control: ControlConfig | None = None,
    drive: DriveSpec | None = None,
    target: TargetConfig | None = None,
) -> ReplayResult:
    """Run the navigation pipeline over recorded frames, as the robot would have (open loop).

    Each frame: stripe (:func:`lasercal.sensing.stripe.detect_stripe`) -> triangulation -> local
    map -> target -> :func:`decide` -> :func:`wheel_command`; the commands are integrated with the
    kinematics (eq 19, corrected) at ``1 / fps`` per frame for the dead-reckoned trajectory.
    The recorded robot did not necessarily follow these commands: the trajectory is what the
    policy would have driven, not where the camera was.

    Parameters
    ----------
    images : iterable of (name, image or None)
        RGB frames in order; None for an unreadable frame (skipped, no command).
    rig : Rig
        With a laser plane.
    fps : float
        Frame rate, Hz.
    stripe_preset : str
        Stripe detector preset.
    policy, control, drive, target : configs, optional

    Returns
    -------
    ReplayResult

    Raises
    ------
    LasercalError
        If the rig has no laser plane.
    ValueError
        If ``fps`` is not positive.
    """
    from lasercal.sensing.localmap import LocalMapper
    from lasercal.sensing.stripe import StripeConfig, detect_stripe
    from lasercal.sensing.triangulate import Triangulator

    if not fps > 0:
        raise ConfigError(f"fps: expected a positive frame rate, got {fps}")
    policy = PolicyConfig() if policy is None else policy
    control = ControlConfig() if control is None else control
    drive = DriveSpec() if drive is None else drive
    target = TargetConfig() if target is None else target
    tri, mapper = Triangulator(rig), LocalMapper(rig)
    cfg = StripeConfig.preset(stripe_preset)  # type: ignore[arg-type]
    state, pose = PolicyState(), np.zeros(3)
    frames, poses, pts, skipped = [], [pose], [], []
    for name, image in images:
        if image is None:
            skipped.append((name, "unreadable"))
            continue
        det = detect_stripe(image, config=cfg)
        fm = mapper(tri(det.uv, sigma_px=det.sigma_px), det.uv)
        seen = detect_target(image, rig.camera, mount=rig.mount, config=target)
        goal = None if seen is None else seen.position_robot
        dec, state = decide(fm, goal, state, odom_pose=pose, config=policy)
        cmd = wheel_command(dec, config=policy, control=control)
        obst = fm.points_robot[~fm.point_floor, :2]
        c, s = np.cos(pose[2]), np.sin(pose[2])
        pts.append(pose[:2] + obst @ np.array([[c, s], [-s, c]]))
        frames.append(ReplayFrame(name, len(frames) / fps, len(det.uv),
                                  tuple(o.to_dict() for o in fm.obstacles), dec, cmd, goal))
        pose = integrate_pose(pose, cmd.omega_l, cmd.omega_r, 1.0 / fps, drive=drive)
        poses.append(pose)
    return ReplayResult(tuple(frames), np.array(poses),
                        np.concatenate(pts) if pts else np.zeros((0, 2)), tuple(skipped))


def commands_csv(result: ReplayResult) -> str:
    """``commands.csv`` of a replay: one row per frame.

    Parameters
    ----------
    result : ReplayResult

    Returns
    -------
    str
        Columns ``frame,name,t,decision,omega_l,omega_r,n_stripe,n_obstacles,d_l_bar,d_r_bar,
        d_p,d_m,x,y,theta,reason`` (pose after the command, metres and radians).
    """
    head = ("frame,name,t,decision,omega_l,omega_r,n_stripe,n_obstacles,d_l_bar,d_r_bar,d_p,d_m,"
            "x,y,theta,reason")
    rows = [head]
    for i, f in enumerate(result.frames):
        d, p = f.decision, result.poses[i + 1]
        q = [f"{v:.4f}" if np.isfinite(v) else "" for v in (d.d_l_bar, d.d_r_bar, d.d_p, d.d_m)]
        name = f.name.replace('"', "'")
        rows.append(f'{i},"{name}",{f.t:.4f},{d.kind.value},{f.command.omega_l:.4f},'
                    f"{f.command.omega_r:.4f},{f.n_stripe},{len(f.obstacles)},{','.join(q)},"
                    f'{p[0]:.4f},{p[1]:.4f},{p[2]:.4f},"{d.reason}"')
    return "\n".join(rows) + "\n"
