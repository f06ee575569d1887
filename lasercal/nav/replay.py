"""Replay of a recorded sequence through the navigation stage (``lasercal navigate``).

Each frame goes image -> :class:`lasercal.sensing.pipeline.FramePipeline` (stripe, laser-off twin
subtracted where one is given; triangulation; local map: the path ``lasercal reconstruct`` takes)
-> target -> policy -> control. The robot's pose, which places the obstacle and target memory
in the world, is the recorded one when poses are given (a pose file, a bag's odometry), else the
policy's own commands dead-reckoned. With ``out_dir`` (:class:`ReplayWriter`) the per-frame
files are streamed as frames finish and memory does not grow with the number of frames.
:class:`CommandComparer` compares the policy's commands with the ones the robot was recorded
receiving (a bag's ``cmd_vel``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple, TextIO

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, LasercalError, PoseFileError
from lasercal.frames import robot_to_world_xy
from lasercal.io.atomic import atomic_path
from lasercal.io.pointcloud import PointsPlyWriter, VoxelMap
from lasercal.io.poses import Poses
from lasercal.nav.control import ControlConfig, WheelCommand
from lasercal.nav.kinematics import DriveSpec, body_velocity, integrate_pose
from lasercal.nav.policy import NavDecision, PolicyConfig, PolicyState, decide, wheel_command
from lasercal.nav.target import TargetConfig, detect_target
from lasercal.rig import Rig
from lasercal.sensing.pipeline import FramePipeline, FrameResult, PointCollector
from lasercal.sensing.reconstruct import PoseTrail
from lasercal.sensing.stripe.color import ColorChoice

if TYPE_CHECKING:
    from lasercal.sensing.reconstruct import FrameInput
    from lasercal.sensing.triangulate import Triangulated

__all__ = ["CommandComparer", "CommandComparison", "ReplayFrame", "ReplayResult", "ReplayWriter",
           "commands_csv", "replay_sequence"]

_OBSTACLE_CELL_M = 0.02   # the obstacle points of the plot: one mean per cell of the grid's size
_COMMANDS_HEAD = ("frame,name,t,decision,omega_l,omega_r,n_stripe,n_obstacles,d_l_bar,d_r_bar,"
                  "d_p,d_m,x,y,theta,reason")


@dataclass(frozen=True)
class ReplayFrame:
    """One replayed frame: what was seen, decided and commanded.

    Parameters
    ----------
    name : str
        The frame's file (or video frame) name.
    t : float
        Time of the frame, seconds: since the first frame by the frames' capture times
        (:attr:`FrameInput.time_s`), else index / fps.
    n_stripe : int
        Stripe centres detected.
    n_points : int
        Valid 3-D points among them.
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
    n_points: int
    obstacles: tuple[dict[str, Any], ...]
    decision: NavDecision
    command: WheelCommand
    target_robot: tuple[float, float] | None


class _Kept(NamedTuple):
    """What a replay without ``out_dir`` keeps in memory."""

    frames: tuple[ReplayFrame, ...]
    poses: NDArray[np.float64]
    points_world: NDArray[np.float64]
    p_cam: NDArray[np.float64]
    uv: NDArray[np.float64]
    frame: NDArray[np.int32]
    sigma_z: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """A replayed sequence: counts, the robot's path, and (in memory) per-frame records.

    Parameters
    ----------
    n_frames : int
        Frames replayed (skipped ones not counted).
    decision_counts : dict of str to int
        Frames per decision kind.
    final_pose : (3,) float array
        Dead-reckoned ``(x, y, theta)`` after the last command; with recorded poses, the last
        frame's pose; frame W.
    path : (K, 3) float array
        The start pose (the origin), then the pose after each command; with recorded poses,
        the pose of each frame (:class:`lasercal.sensing.reconstruct.PoseTrail`: all of them up
        to 4095 frames, evenly thinned beyond), frame W.
    path_decisions : tuple of str
        The decision kind behind each pose of ``path`` after the origin (recorded poses: behind
        each pose).
    obstacle_map : (M, 2) float array
        Obstacle points of every frame placed with the frame's pose, one mean point per 2 cm
        cell (memory grows with the ground the path covers, not with the frames), frame W.
    skipped : tuple of (name, reason)
        Unreadable frames.
    laser_color : ColorChoice or None
        The laser colour the stripe was detected as, and why (None: no frame was read).
    out_dir : Path or None
        The folder the per-frame files were streamed into (:class:`ReplayWriter`); None: the
        records are held here (:attr:`frames`, :attr:`poses`, :attr:`points_world`,
        :attr:`p_cam`, ...).
    poses_recorded : bool
        Whether the poses were recorded ones (``poses`` given) rather than dead-reckoned.
    """

    n_frames: int
    decision_counts: dict[str, int]
    final_pose: NDArray[np.float64]
    path: NDArray[np.float64]
    path_decisions: tuple[str, ...]
    obstacle_map: NDArray[np.float64]
    skipped: tuple[tuple[str, str], ...]
    laser_color: ColorChoice | None = None
    out_dir: Path | None = None
    poses_recorded: bool = False
    _kept: _Kept | None = field(default=None, repr=False)

    @property
    def frames(self) -> tuple[ReplayFrame, ...]:
        """Every replayed frame's record (a replay without ``out_dir``)."""
        return self._held().frames

    @property
    def poses(self) -> NDArray[np.float64]:
        """(N + 1, 3) dead-reckoned ``(x, y, theta)``, the origin first, frame W (in memory).

        With recorded poses, (N, 3): the pose of each frame.
        """
        return self._held().poses

    @property
    def points_world(self) -> NDArray[np.float64]:
        """(M, 2) every frame's obstacle points, placed with its pose, frame W (in memory)."""
        return self._held().points_world

    @property
    def p_cam(self) -> NDArray[np.float64]:
        """(K, 3) every frame's valid stripe points, metres, frame C (in memory)."""
        return self._held().p_cam

    @property
    def uv(self) -> NDArray[np.float64]:
        """(K, 2) their pixels (in memory)."""
        return self._held().uv

    @property
    def frame(self) -> NDArray[np.int32]:
        """(K,) their frame, the index into :attr:`frames` (in memory)."""
        return self._held().frame

    @property
    def sigma_z(self) -> NDArray[np.float64]:
        """(K,) their depth standard deviations, metres (in memory)."""
        return self._held().sigma_z

    def _held(self) -> _Kept:
        if self._kept is None:
            raise ConfigError(f"replay: the per-frame records and points were streamed to "
                              f"{self.out_dir} (commands.csv, decisions.jsonl, trajectory.csv, "
                              "points.ply); read them from there, or replay without out_dir")
        return self._kept


class ReplayWriter:
    """``commands.csv``, ``trajectory.csv``, ``decisions.jsonl`` and ``points.ply``, per frame.

    Each file is written beside its final name and renamed into place by :meth:`close` (or at
    the end of a ``with`` block); an exception inside the block removes them all. The files are
    byte-identical to those written from a replay held in memory (:func:`commands_csv`).

    Parameters
    ----------
    out_dir : path-like
        Created if missing.
    poses_recorded : bool
        The poses are recorded ones: ``trajectory.csv`` has a row per frame (step = frame) and
        no origin row, and ``commands.csv``'s ``x, y, theta`` are the frame's pose. Otherwise
        (dead reckoning) the origin is step 0 and each frame adds the pose after its command.

    Raises
    ------
    LasercalError
        If the folder cannot be created or written.
    """

    def __init__(self, out_dir: str | os.PathLike[str], *, poses_recorded: bool = False) -> None:
        self.out_dir = Path(out_dir)
        self._step0 = 0 if poses_recorded else 1
        self._stack = ExitStack()
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self._points = self._stack.enter_context(PointsPlyWriter(self.out_dir / "points.ply"))
            self._commands, self._trajectory, self._decisions = (
                self._text(name) for name in ("commands.csv", "trajectory.csv", "decisions.jsonl"))
        except OSError as err:
            self._stack.close()
            raise LasercalError(f"{self.out_dir}: cannot write ({err.strerror})") from err
        self._commands.write(_COMMANDS_HEAD + "\n")
        self._trajectory.write("step,x,y,theta\n")
        if not poses_recorded:
            self._trajectory.write(_trajectory_row(0, np.zeros(3)))

    def _text(self, name: str) -> TextIO:
        tmp = self._stack.enter_context(atomic_path(self.out_dir / name))
        return self._stack.enter_context(open(tmp, "w", encoding="utf-8"))

    def add_frame(self, i: int, frame: ReplayFrame, pose: NDArray[np.float64],
                  tri: Triangulated) -> None:
        """Append frame ``i``: its row, trajectory step, decision line and valid points.

        ``pose`` is the pose after the frame's command (dead reckoning) or the frame's recorded
        pose (``poses_recorded``).
        """
        self._commands.write(_command_row(i, frame, pose))
        self._trajectory.write(_trajectory_row(i + self._step0, pose))
        self._decisions.write(_decision_line(i, frame))
        ok = tri.valid
        self._points.add(tri.p_cam[ok], tri.uv[ok], np.full(int(ok.sum()), tri.frame, np.int32),
                         tri.sigma_z[ok])

    def close(self) -> None:
        """Finish every file: they are in place, whole."""
        self._stack.close()

    def __enter__(self) -> ReplayWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is None:
            self.close()
        else:
            self._stack.__exit__(kind, err, tb)


_ReplayHook = Callable[[int, "FrameInput", FrameResult, WheelCommand, NavDecision,
                        tuple[float, float, float]], None]


def replay_sequence(
    frames: Iterable[FrameInput],
    rig: Rig,
    *,
    fps: float = 30.0,
    preset: str = "default",
    orientation: str | None = None,
    color: str = "auto",
    crop_to_plane: bool = True,
    policy: PolicyConfig | None = None,
    control: ControlConfig | None = None,
    drive: DriveSpec | None = None,
    target: TargetConfig | None = None,
    poses: Poses | None = None,
    poses_source: str = "poses",
    out_dir: str | os.PathLike[str] | None = None,
    on_frame: _ReplayHook | None = None,
) -> ReplayResult:
    """Run the navigation pipeline over recorded frames, as the robot would have (open loop).

    Each frame: :class:`lasercal.sensing.pipeline.FramePipeline` (stripe -> triangulation ->
    local map, as ``lasercal reconstruct``) -> target -> :func:`decide` -> :func:`wheel_command`.
    The pose the frame was seen from, which places its obstacles and target in the policy's
    memory, is the recorded one when ``poses`` are given; without them the commands are
    integrated with the kinematics (eq 19, corrected), each held until the next frame: by the
    frames' capture times where the source gives them (:attr:`FrameInput.time_s`: a bag's
    stamps, a live source's arrival times; frames dropped or not selected lengthen the
    interval), else ``1 / fps`` per frame. The recorded robot did not necessarily follow these
    commands, so a dead-reckoned trajectory is what the policy would have driven, not where the
    camera was: on a real recording, give the poses.

    Parameters
    ----------
    frames : iterable of FrameInput
        In order (:func:`lasercal.sensing.reconstruct.iter_frames`), with optional laser-off
        twins; a frame without an image is skipped (no command).
    rig : Rig
        With a laser plane.
    fps : float
        Rate of the frames given, Hz, for frames without a capture time.
    preset, orientation, color, crop_to_plane
        The stripe search (:class:`lasercal.sensing.pipeline.FramePipeline`).
    policy, control, drive, target : configs, optional
    poses : Poses, optional
        The robot's recorded pose per input frame, frame W (``frame`` = position in
        ``frames``, skipped frames included, as :func:`lasercal.sensing.reconstruct.reconstruct`
        matches them): they replace dead reckoning. None: dead-reckon the commands.
    poses_source : str
        What the poses came from, for messages (``poses.csv``, ``run.bag /odom``).
    out_dir : path-like, optional
        Stream ``commands.csv``, ``trajectory.csv``, ``decisions.jsonl`` and ``points.ply`` into
        this folder as frames finish (:class:`ReplayWriter`): memory stays independent of the
        number of frames, and the result holds no per-frame records. None: keep them in memory.
    on_frame : callable, optional
        ``on_frame(index, item, result, command, decision, pose)``, called once per replayed
        frame, before the next frame is taken from ``frames``:
        ``index`` the frame's index among the replayed frames (the ``frame`` column of
        ``commands.csv``), ``item`` its :class:`FrameInput`, ``result`` the
        :class:`lasercal.sensing.pipeline.FrameResult`, ``command`` the :class:`WheelCommand`,
        ``decision`` the :class:`NavDecision`, ``pose`` the robot pose ``(x, y, theta)`` the
        frame was seen from (before its command; the recorded one with ``poses``), frame W. A
        dead-reckoned frame's records are out once the next frame has come (the interval its
        command held). An exception it raises ends the replay (the streamed files are removed).

    Returns
    -------
    ReplayResult

    Raises
    ------
    LasercalError
        If the rig has no laser plane, or ``out_dir`` cannot be written.
    ConfigError
        If ``fps`` is not positive, or for an unknown preset or orientation.
    InputImageError
        If a frame's size differs from the rig's camera.
    PoseFileError
        If ``poses`` has no pose for a replayed frame.
    """
    if not fps > 0:
        raise ConfigError(f"fps: expected a positive frame rate, got {fps}")
    pipe = FramePipeline(rig, preset=preset, orientation=orientation, color=color,
                         crop_to_plane=crop_to_plane)
    run = _Run(rig, policy=policy, control=control, drive=drive, target=target,
               keep=out_dir is None, recorded=poses is not None, fps=fps)
    sink = (ReplayWriter(out_dir, poses_recorded=poses is not None) if out_dir is not None
            else None)
    with ExitStack() as stack:
        if sink is not None:
            stack.enter_context(sink)
        run.sink = sink
        for k, item in enumerate(frames):
            if item.image is None:
                run.skipped.append((item.name, item.error or "unreadable"))
                continue
            if poses is not None:
                run.pose = _recorded_pose(poses, k, item.name, poses_source)
            run.drive_until(item.time_s)
            i, pose = run.n_frames, tuple(float(v) for v in run.pose)
            result = pipe(item.image, off=item.off, frame=i, name=item.name)
            record = run.step(item, result)
            if on_frame is not None:
                on_frame(i, item, result, record.command, record.decision,
                         (pose[0], pose[1], pose[2]))
        run.drive_until(None)
    pipe.finish()
    return run.result(pipe.color, None if out_dir is None else Path(out_dir))


def _recorded_pose(poses: Poses, k: int, name: str, source: str) -> NDArray[np.float64]:
    try:
        return np.array(poses.at(k), dtype=np.float64)
    except KeyError:
        raise PoseFileError(f"{source}: no pose for input frame {k} ({name}); navigate places "
                            "every frame it replays with its recorded pose") from None


class _Pending(NamedTuple):
    """A dead-reckoned frame whose command is still being driven (until the next frame)."""

    number: int
    record: ReplayFrame
    tri: Triangulated
    pose: NDArray[np.float64]
    time_s: float | None


class _Run:
    """The replay's state over frames: policy state, robot pose, counts, records."""

    def __init__(self, rig: Rig, *, policy: PolicyConfig | None, control: ControlConfig | None,
                 drive: DriveSpec | None, target: TargetConfig | None, keep: bool,
                 recorded: bool = False, fps: float = 30.0) -> None:
        self.rig, self.fps = rig, fps
        self.period_s = 1.0 / fps          # the interval a command holds, the latest seen
        self.policy = PolicyConfig() if policy is None else policy
        self.control = ControlConfig() if control is None else control
        self.drive = DriveSpec() if drive is None else drive
        self.target = TargetConfig() if target is None else target
        self.state, self.pose = PolicyState(), np.zeros(3)
        self.recorded = recorded           # the caller sets self.pose before each step
        self.sink: ReplayWriter | None = None
        self.n_frames = 0
        self.t0: float | None = None
        self.pending: _Pending | None = None
        self.counts: dict[str, int] = {}
        self.trail = PoseTrail()
        self.skipped: list[tuple[str, str]] = []
        self.keep = keep                   # in memory: every record, pose and point as well
        self.frames: list[ReplayFrame] = []
        self.poses: list[NDArray[np.float64]] = []
        if not recorded:                   # dead reckoning starts at the origin
            self.trail.add(self.pose)
            self.poses.append(self.pose)
        self.obstacles = VoxelMap(_OBSTACLE_CELL_M)
        self.obstacle_points: list[NDArray[np.float64]] = []
        self.points = PointCollector()

    def step(self, item: FrameInput, result: FrameResult) -> ReplayFrame:
        """Decide on one frame's map and target and command; record it.

        With recorded poses ``self.pose`` is the frame's and the frame is recorded now; dead
        reckoning records it when :meth:`drive_until` knows where its command led.
        """
        assert item.image is not None, "skipped frames have no step"
        det, tri, fm = result
        seen = detect_target(item.image, self.rig.camera, mount=self.rig.mount,
                             config=self.target)
        goal = None if seen is None else seen.position_robot
        dec, self.state = decide(fm, goal, self.state, odom_pose=self.pose, config=self.policy)
        cmd = wheel_command(dec, config=self.policy, control=self.control,
                            drive=self.drive, period_s=self.period_s)
        world = robot_to_world_xy(self.pose, fm.points_robot[~fm.point_floor, :2])
        self.obstacles.add(np.column_stack([world, np.zeros(len(world))]))
        if item.time_s is not None and self.t0 is None:
            self.t0 = item.time_s
        t = self.n_frames / self.fps if item.time_s is None or self.t0 is None else (
            item.time_s - self.t0)
        record = ReplayFrame(item.name, t, len(det.uv), int(tri.valid.sum()),
                             tuple(o.to_dict() for o in fm.obstacles), dec, cmd, goal)
        self.n_frames += 1
        self.counts[dec.kind.value] = self.counts.get(dec.kind.value, 0) + 1
        if self.keep:
            self.frames.append(record)
            self.obstacle_points.append(world)
            self.points.add(tri)
        if self.recorded:
            self._add(self.n_frames - 1, record, tri, self.pose)
        else:
            self.pending = _Pending(self.n_frames - 1, record, tri, self.pose, item.time_s)
        return record

    def drive_until(self, time_s: float | None) -> None:
        """Dead reckoning: drive the last frame's command until ``time_s`` (None: the end).

        A command holds until the next frame comes: the frames' capture times give that
        interval, frames dropped or left out included; without them frames are ``1 / fps``
        apart. The last command holds as long as the interval before it.
        """
        p = self.pending
        if p is None:
            return
        dt = self.period_s
        if time_s is not None and p.time_s is not None and time_s > p.time_s:
            dt = self.period_s = time_s - p.time_s
        cmd = p.record.command
        self.pose = integrate_pose(p.pose, cmd.omega_l, cmd.omega_r, dt, drive=self.drive)
        self.pending = None
        self._add(p.number, p.record, p.tri, self.pose)

    def _add(self, i: int, record: ReplayFrame, tri: Triangulated,
             pose: NDArray[np.float64]) -> None:
        """Frame ``i``'s pose (after its command, or recorded) on the path and in the files."""
        self.trail.add(pose, record.decision.kind.value)
        if self.keep:
            self.poses.append(pose)
        if self.sink is not None:
            self.sink.add_frame(i, record, pose, tri)

    def result(self, laser_color: ColorChoice | None, out_dir: Path | None) -> ReplayResult:
        kept = None
        if self.keep:
            pts = self.obstacle_points
            kept = _Kept(tuple(self.frames), np.array(self.poses).reshape(-1, 3),
                         np.concatenate(pts) if pts else np.zeros((0, 2)), *self.points.arrays())
        labels = self.trail.labels()
        return ReplayResult(self.n_frames, dict(self.counts), self.pose.copy(),
                            self.trail.poses(), labels if self.recorded else labels[1:],
                            self.obstacles.centroids()[:, :2], tuple(self.skipped), laser_color,
                            out_dir, poses_recorded=self.recorded, _kept=kept)


def _command_row(i: int, f: ReplayFrame, pose_after: NDArray[np.float64]) -> str:
    d, p = f.decision, pose_after
    q = [f"{v:.4f}" if np.isfinite(v) else "" for v in (d.d_l_bar, d.d_r_bar, d.d_p, d.d_m)]
    name = f.name.replace('"', "'")
    return (f'{i},"{name}",{f.t:.4f},{d.kind.value},{f.command.omega_l:.4f},'
            f"{f.command.omega_r:.4f},{f.n_stripe},{len(f.obstacles)},{','.join(q)},"
            f'{p[0]:.4f},{p[1]:.4f},{p[2]:.4f},"{d.reason}"\n')


def _trajectory_row(step: int, p: NDArray[np.float64]) -> str:
    return f"{step},{p[0]:.5f},{p[1]:.5f},{p[2]:.5f}\n"


def _decision_line(i: int, f: ReplayFrame) -> str:
    return json.dumps({"frame": i, "name": f.name, "n_points": f.n_points,
                       "obstacles": list(f.obstacles), "target_robot": f.target_robot,
                       **f.decision.as_dict(), "omega_l": f.command.omega_l,
                       "omega_r": f.command.omega_r}) + "\n"


def commands_csv(result: ReplayResult) -> str:
    """``commands.csv`` of a replay held in memory: one row per frame.

    Parameters
    ----------
    result : ReplayResult
        From :func:`replay_sequence` without ``out_dir`` (with it, :class:`ReplayWriter` wrote
        this file).

    Returns
    -------
    str
        Columns ``frame,name,t,decision,omega_l,omega_r,n_stripe,n_obstacles,d_l_bar,d_r_bar,
        d_p,d_m,x,y,theta,reason`` (pose after the command, or the frame's recorded pose,
        metres and radians).
    """
    after = 0 if result.poses_recorded else 1
    return _COMMANDS_HEAD + "\n" + "".join(
        _command_row(i, f, result.poses[i + after]) for i, f in enumerate(result.frames))


_COMPARE_HEAD = "frame,name,t,v,omega,v_recorded,omega_recorded,dv,domega,beyond"


@dataclass(frozen=True)
class CommandComparison:
    """How the policy's commands differ from the recorded ones, over a replay.

    ``dv = v - v_recorded`` and ``domega = omega - omega_recorded`` per frame that had a
    recorded command in force; the figures are over those frames (None when there were none).

    Attributes
    ----------
    n_frames : int
        Frames compared or not.
    n_compared : int
        Frames with a recorded command.
    rms_dv_mps, rms_domega_rad_s : float or None
        Root mean square differences.
    max_abs_dv_mps, max_abs_domega_rad_s : float or None
        Largest differences.
    n_beyond : int
        Frames where ``|dv| > v_tol_mps`` or ``|domega| > omega_tol_rad_s``.
    v_tol_mps, omega_tol_rad_s : float
        The thresholds.
    """

    n_frames: int
    n_compared: int
    rms_dv_mps: float | None
    rms_domega_rad_s: float | None
    max_abs_dv_mps: float | None
    max_abs_domega_rad_s: float | None
    n_beyond: int
    v_tol_mps: float
    omega_tol_rad_s: float

    @property
    def fraction_beyond(self) -> float | None:
        """``n_beyond / n_compared`` (None without a compared frame)."""
        return self.n_beyond / self.n_compared if self.n_compared else None

    def to_json(self) -> dict[str, Any]:
        """JSON-able view, figures rounded to 1e-6."""
        def num(x: float | None) -> float | None:
            return None if x is None else round(x, 6)

        return {"frames": self.n_frames, "frames_compared": self.n_compared,
                "frames_without_command": self.n_frames - self.n_compared,
                "rms_dv_mps": num(self.rms_dv_mps),
                "rms_domega_rad_s": num(self.rms_domega_rad_s),
                "max_abs_dv_mps": num(self.max_abs_dv_mps),
                "max_abs_domega_rad_s": num(self.max_abs_domega_rad_s),
                "frames_beyond": self.n_beyond, "fraction_beyond": num(self.fraction_beyond),
                "v_tol_mps": self.v_tol_mps, "omega_tol_rad_s": self.omega_tol_rad_s}


class CommandComparer:
    """Compare the policy's commands with recorded ones, frame by frame, in constant memory.

    Each :meth:`add` turns the policy's wheel speeds into ``(v, omega)`` with the drive's
    kinematics (eq 19, corrected) and returns the frame's row of the comparison table;
    :meth:`summary` gives the figures so far.

    Parameters
    ----------
    drive : DriveSpec, optional
        The kinematics the replay used.
    v_tol_mps : float
        A frame whose speeds differ by more than this is counted as beyond.
    omega_tol_rad_s : float
        Likewise for the turn rates.

    Raises
    ------
    ConfigError
        When a threshold is not positive.

    Examples
    --------
    >>> cmp = CommandComparer()
    >>> row = cmp.add(0, "f0", 0.0, WheelCommand(2.0, 2.0), 0.1, 0.0)
    >>> cmp.summary().n_compared, round(cmp.summary().rms_dv_mps, 6)
    (1, 0.0)
    """

    #: Header of the table :meth:`add` writes rows of.
    header = _COMPARE_HEAD

    def __init__(self, *, drive: DriveSpec | None = None, v_tol_mps: float = 0.05,
                 omega_tol_rad_s: float = 0.1) -> None:
        if not (v_tol_mps > 0 and omega_tol_rad_s > 0):
            raise ConfigError(f"v_tol_mps, omega_tol_rad_s: expected > 0, got {v_tol_mps}, "
                              f"{omega_tol_rad_s}")
        self.drive = DriveSpec() if drive is None else drive
        self.v_tol_mps, self.omega_tol_rad_s = float(v_tol_mps), float(omega_tol_rad_s)
        self._n = self._n_compared = self._n_beyond = 0
        self._sum_sq = np.zeros(2)
        self._max_abs = np.zeros(2)

    def add(self, i: int, name: str, t: float, command: WheelCommand, v_recorded: float,
            omega_recorded: float) -> str:
        """Add one frame; return its CSV row (``v_recorded`` NaN: no command recorded).

        Parameters
        ----------
        i : int
            The frame's index (``commands.csv``'s ``frame``).
        name : str
            Its name.
        t : float
            Its time, seconds (the recorded stamp).
        command : WheelCommand
            The policy's command.
        v_recorded, omega_recorded : float
            The command in force on the robot (:func:`lasercal.io.bag_in.twist_at`), m/s and
            rad/s; NaN when none was.

        Returns
        -------
        str
            ``frame,name,t,v,omega,v_recorded,omega_recorded,dv,domega,beyond`` and a newline;
            the recorded and difference columns empty without a recorded command.
        """
        v, omega = (float(x) for x in body_velocity(command.omega_l, command.omega_r,
                                                     drive=self.drive))
        self._n += 1
        label = name.replace('"', "'")
        head = f'{i},"{label}",{t:.6f},{v:.6f},{omega:.6f}'
        if not (np.isfinite(v_recorded) and np.isfinite(omega_recorded)):
            return head + ",,,,,\n"
        d = np.array([v - v_recorded, omega - omega_recorded])
        beyond = bool(abs(d[0]) > self.v_tol_mps or abs(d[1]) > self.omega_tol_rad_s)
        self._n_compared += 1
        self._n_beyond += beyond
        self._sum_sq += d * d
        self._max_abs = np.maximum(self._max_abs, np.abs(d))
        return (f"{head},{v_recorded:.6f},{omega_recorded:.6f},{d[0]:.6f},{d[1]:.6f},"
                f"{int(beyond)}\n")

    def summary(self) -> CommandComparison:
        """The figures over the frames added so far."""
        n = self._n_compared
        rms = np.sqrt(self._sum_sq / n) if n else None
        mx = self._max_abs if n else None
        return CommandComparison(
            self._n, n, None if rms is None else float(rms[0]),
            None if rms is None else float(rms[1]), None if mx is None else float(mx[0]),
            None if mx is None else float(mx[1]), self._n_beyond, self.v_tol_mps,
            self.omega_tol_rad_s)
