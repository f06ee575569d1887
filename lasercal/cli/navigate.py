"""``lasercal navigate``: replay recorded laser frames through the navigation policy."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TextIO

import typer

from lasercal.cli._options import (
    CameraInfoOption,
    ColorOption,
    CropOption,
    DeviceOption,
    EveryOption,
    FrameSelection,
    ForceOption,
    JsonOption,
    MaxMegapixelsOption,
    OrientationOption,
    PresetOption,
    QuietOption,
    StartOption,
    StopOption,
    StrictOption,
    TopicOption,
    TwinModeOption,
    TwinOffOption,
    TwinOnOption,
    TwinsOption,
    TwinTopicOption,
    require_inputs,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from lasercal.cli._options import FrameStream
    from lasercal.io.bag_in import Twists
    from lasercal.io.bag_out import NavRecorder
    from lasercal.io.poses import Poses
    from lasercal.nav.control import WheelCommand
    from lasercal.nav.replay import CommandComparer, ReplayResult
    from lasercal.nav.table1 import NavDecision
    from lasercal.rig import Rig
    from lasercal.sensing.pipeline import FrameResult

__all__ = ["navigate"]

_COMPARE_FILE = "cmd_vel_compare.csv"


def navigate(
    frames: Annotated[list[str] | None, typer.Argument(
        callback=require_inputs,
        help="Laser images in order: files, folders, quoted globs, video files, or one ROS bag "
        "or MCAP file (none with --device).")] = None,
    *,
    calib: Annotated[Path, typer.Option(
        "--calib", exists=True, dir_okay=False, help="Rig file from lasercal calibrate.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("nav"),
    fps: Annotated[float | None, typer.Option(
        min=0.1, help="Frame rate of image files and videos, Hz (default: a lone video's own "
        "rate, else 30; a bag's frames are timed by their stamps, a camera's as they "
        "arrive).")] = None,
    poses: Annotated[Path | None, typer.Option(
        exists=True, dir_okay=False, help="The robot's recorded poses, CSV frame,t,x,y,theta "
        "(frame = input order): they place the obstacle and target memory instead of "
        "dead-reckoning the policy's own commands.")] = None,
    odom_topic: Annotated[str | None, typer.Option(
        help="nav_msgs/Odometry topic of a bag input: the recorded poses, interpolated at the "
        "frame times (instead of --poses).")] = None,
    cmd_vel_topic: Annotated[str | None, typer.Option(
        help="geometry_msgs/Twist or TwistStamped topic of a bag input with the commands the "
        "robot received, compared with the policy's frame by frame (cmd_vel_compare.csv). "
        "Default: the bag's only Twist topic, or /cmd_vel among several.")] = None,
    cmd_tol_v: Annotated[float, typer.Option(
        min=1e-6, help="Speed difference beyond which a frame's command counts as differing, "
        "m/s.")] = 0.05,
    cmd_tol_omega: Annotated[float, typer.Option(
        min=1e-6, help="Turn-rate difference beyond which a frame's command counts as "
        "differing, rad/s.")] = 0.1,
    bag_out: Annotated[Path | None, typer.Option(
        dir_okay=False, help="Also write a ROS 2 bag (FILE.mcap): per frame PointCloud2, "
        "LaserScan, /tf, the policy's Twist on /cmd_vel and its decision on "
        "/lasercal/decisions, the occupancy grid at the end, /tf_static (docs/ros.md).")
    ] = None,
    camera_info_topic: CameraInfoOption = None,
    device: DeviceOption = None,
    preset: PresetOption = "default",
    orientation: OrientationOption = None,
    color: ColorOption = "auto",
    crop: CropOption = True,
    max_megapixels: MaxMegapixelsOption = 50.0,
    topic: TopicOption = None,
    start: StartOption = 0,
    stop: StopOption = None,
    every: EveryOption = 1,
    twin_topic: TwinTopicOption = None,
    twin: TwinModeOption = None,
    twin_on: TwinOnOption = None,
    twin_off: TwinOffOption = None,
    twins: TwinsOption = True,
    force: ForceOption = False,
    strict: StrictOption = False,
    quiet: QuietOption = False,
    json_out: JsonOption = False,
) -> None:
    """Per frame: points, obstacles, decision and wheel commands; the robot's path; plot.

    The output folder is replaced as a whole, and only by a run that read at least one frame.
    Exit codes: 0 done (skipped frames are counted in the summary); 2 error (the folder is
    left as it was); 3 with --strict, when frames were skipped (the outputs are written).

    Example: lasercal navigate run.mcap --calib rig.yaml -o nav/ --odom-topic /odom
    """
    from lasercal.cli._common import report_warnings
    from lasercal.cli._options import (
        check_bag_camera,
        check_strict,
        frame_inputs,
        recorded_poses,
        refuse_no_frame,
        twin_suffixes,
    )
    from lasercal.io import rigfile
    from lasercal.io.outdir import output_folder

    silent = quiet or json_out
    names = twin_suffixes(twin_on, twin_off, twins=twins)
    rig = rigfile.load_laser_rig(calib)
    inputs = list(frames or [])
    select = FrameSelection(topic, start, stop, every, twin_topic, twin)
    pose_table, pose_source = recorded_poses(inputs, poses, odom_topic, select)
    with report_warnings(quiet=silent) as messages, \
            output_folder(out, command="navigate", force=force) as tmp:
        stream = frame_inputs(inputs, twin=names, max_megapixels=max_megapixels,
                              select=select, device=device)
        camera_info = check_bag_camera(stream, camera_info_topic, rig.camera)
        rate = _frame_rate(fps, stream)
        # with --every N the frames replayed are N frames of the recording apart
        run = _NavRun(stream, pose_table, rate[0] / every, cmd_tol=(cmd_tol_v, cmd_tol_omega))
        with ExitStack() as stack:
            compare = run.open_compare(stack, cmd_vel_topic, tmp)
            record = run.open_bag(stack, bag_out, rig)
            stack.enter_context(stream.stop_on_interrupt())
            result = _replay(run, rig, tmp, preset=preset, orientation=orientation,
                             color=color, crop=crop, pose_source=pose_source)
            n_skipped = len(result.skipped)
            n_all = result.n_frames + n_skipped
            refuse_no_frame(n_all, n_skipped, result.skipped[0][1] if result.skipped else None)
            if record is not None:
                record.finish()
            files = _write(tmp, result) + ([_COMPARE_FILE] if compare is not None else [])
    summary = _summary(result, stream, files, pose_source, run, camera_info, bag_out, messages)
    summary["frame_rate"] = {"hz": round(rate[0], 6), "from": rate[1]}
    _report(summary, stream.describe(), out, quiet=quiet, json_out=json_out)
    check_strict(strict, n_skipped, n_all)


def _frame_rate(fps: float | None, stream: FrameStream) -> tuple[float, str]:
    """The recording's frame rate and where it came from: --fps, a lone video's own, 30 Hz."""
    from lasercal.sensing.images import VIDEO_SUFFIXES, video_frame_rate

    if fps is not None:
        return fps, "--fps"
    files = [on for on, _ in stream.plan.frames]
    if len(files) == 1 and files[0].suffix.lower() in VIDEO_SUFFIXES:
        rate = video_frame_rate(files[0])
        if rate is not None:
            return rate, str(files[0])
    return 30.0, "default"


def _replay(run: _NavRun, rig: Rig, out: Path, *, preset: str, orientation: str | None,
            color: str, crop: bool, pose_source: str | None) -> ReplayResult:
    from lasercal.nav.replay import replay_sequence

    return replay_sequence(run.stream, rig, fps=run.fps, preset=preset, orientation=orientation,
                           color=color, crop_to_plane=crop, poses=run.poses,
                           poses_source=pose_source or "poses", out_dir=out,
                           on_frame=run.on_frame)


class _NavRun:
    """The run's per-frame extras: frame times, the cmd_vel comparison, the output bag."""

    def __init__(self, stream: FrameStream, poses: Poses | None, fps: float, *,
                 cmd_tol: tuple[float, float]) -> None:
        self.stream, self.poses, self.fps, self.cmd_tol = stream, poses, fps, cmd_tol
        self.hooks: list[Callable[..., None]] = []
        self.compare_topic: str | None = None
        self.comparer: CommandComparer | None = None
        self._twists: Twists | None = None
        self._table: TextIO | None = None

    def stamp(self, index: int) -> float:
        """Replayed frame ``index``'s time: the source's, the pose file's, else index / rate."""
        import numpy as np

        t = self.stream.stamp_s
        if t is not None and np.isfinite(t):
            return float(t)
        if self.poses is not None:
            hit = np.flatnonzero(self.poses.frame == self.stream.position)
            if hit.size:
                return float(self.poses.t[hit[0]])
        return index / self.fps

    def open_compare(self, stack: ExitStack, requested: str | None,
                     out: Path) -> CommandComparer | None:
        """Start comparing with the bag's recorded commands (None: none to compare with)."""
        from lasercal.errors import ConfigError
        from lasercal.io.bag_in import bag_topics, choose_twist_topic, read_twists
        from lasercal.nav.replay import CommandComparer

        bag = self.stream.bag
        if bag is None:
            if requested is not None:
                raise ConfigError(f"--cmd-vel-topic {requested}: the input is not a ROS bag or "
                                  "MCAP file")
            return None
        topic = choose_twist_topic(bag_topics(bag), requested, bag=bag)
        if topic is None:
            return None
        self._twists = read_twists(bag, topic)
        self.compare_topic = topic
        self.comparer = CommandComparer(v_tol_mps=self.cmd_tol[0],
                                        omega_tol_rad_s=self.cmd_tol[1])
        self._table = stack.enter_context(open(out / _COMPARE_FILE, "w", encoding="utf-8"))
        self._table.write(CommandComparer.header + "\n")
        self.hooks.append(self._compare)
        return self.comparer

    def _compare(self, i: int, item: Any, result: FrameResult, command: WheelCommand,
                 decision: NavDecision, pose: tuple[float, float, float]) -> None:
        from lasercal.io.bag_in import twist_at

        assert self.comparer is not None and self._twists is not None
        assert self._table is not None
        t = self.stamp(i)
        v, omega = twist_at([t], self._twists)
        self._table.write(self.comparer.add(i, item.name, t, command, float(v[0]),
                                            float(omega[0])))

    def open_bag(self, stack: ExitStack, path: Path | None, rig: Rig) -> NavRecorder | None:
        """Start ``--bag-out`` (None without it); frames from odometry or dead reckoning."""
        if path is None:
            return None
        from lasercal.io.bag_out import BagLayout, BagWriter, NavRecorder

        # dead reckoning and recorded odometry alike are continuous, drifting: REP-105's odom
        writer = stack.enter_context(BagWriter(path, mount=rig.mount,
                                               layout=BagLayout(world_frame="odom")))
        record = NavRecorder(writer, clock=self.stamp, mount=rig.mount)
        self.hooks.append(record)
        return record

    def on_frame(self, *args: Any) -> None:
        """The replay's ``on_frame``: every hook, in the order they were opened."""
        for hook in self.hooks:
            hook(*args)


def _summary(result: ReplayResult, stream: FrameStream, files: list[str],
             pose_source: str | None, run: _NavRun, camera_info: dict[str, Any] | None,
             bag_out: Path | None, messages: list[str]) -> dict[str, Any]:
    compare = None
    if run.comparer is not None:
        compare = {"topic": run.compare_topic, "file": _COMPARE_FILE,
                   **run.comparer.summary().to_json()}
    used_color = None if result.laser_color is None else result.laser_color.to_json()
    return {"frames": result.n_frames, "n_skipped": len(result.skipped),
            "skipped": [list(s) for s in result.skipped], "decisions": result.decision_counts,
            "final_pose": [round(float(v), 4) for v in result.final_pose], "files": files,
            "twins": stream.twin_summary(), "laser_color": used_color,
            "poses": pose_source or "dead reckoning", "cmd_vel": compare,
            "camera_info": camera_info, "live": stream.live_summary(),
            "bag_out": None if bag_out is None else str(bag_out), "warnings": messages}


def _report(summary: dict[str, Any], twins: str, out: Path, *, quiet: bool,
            json_out: bool) -> None:
    from lasercal.cli._common import color_text, console, emit_json

    if json_out:
        emit_json(summary)
        return
    if quiet:
        return
    n_skipped, counts = summary["n_skipped"], summary["decisions"]
    console.print(f"{summary['frames']} frames"
                  + (f" ({n_skipped} skipped, unreadable)" if n_skipped else "") + ": "
                  + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
                  + f"; laser colour {color_text(summary['laser_color'])}"
                  + f"; laser-off twins {twins}"
                  + f"; wrote {', '.join(summary['files'])} to {out}")
    for line in _extra_lines(summary):
        console.print(line, soft_wrap=True)  # one line each, for logs and grep


def _extra_lines(summary: dict[str, Any]) -> list[str]:
    """What a run with recorded poses, cmd_vel, a camera_info, a camera or a bag adds."""
    lines = []
    if summary["poses"] != "dead reckoning":
        lines.append(f"poses: recorded, from {summary['poses']}")
    elif summary["frame_rate"]["from"] not in ("--fps", "default"):
        lines.append(f"poses: dead-reckoned at {summary['frame_rate']['hz']:g} frames/s, the "
                     f"rate of {summary['frame_rate']['from']}")
    c = summary["cmd_vel"]
    if c is not None:
        lines.append(_compare_line(c))
    ci = summary["camera_info"]
    if ci is not None:
        lines.append(f"camera_info {ci['topic']}: agrees with the rig (within "
                     f"{ci['max_diff_px']:.2f} px)")
    live = summary["live"]
    if live is not None:
        lines.append(f"live {live['source']}: {live['frames_delivered']} frames processed, "
                     f"{live['frames_dropped']} dropped (processing behind)"
                     + ("; ended by Ctrl-C" if live["interrupted"] else ""))
    if summary["bag_out"] is not None:
        lines.append(f"bag: {summary['bag_out']}")
    return lines


def _compare_line(c: dict[str, Any]) -> str:
    if not c["frames_compared"]:
        return (f"commands vs {c['topic']}: no frame had a recorded command in force "
                f"({c['frames']} frames)")
    return (f"commands vs {c['topic']} over {c['frames_compared']} of {c['frames']} frames: "
            f"RMS dv {c['rms_dv_mps']:.4f} m/s, domega {c['rms_domega_rad_s']:.4f} rad/s; "
            f"max {c['max_abs_dv_mps']:.4f} m/s, {c['max_abs_domega_rad_s']:.4f} rad/s; "
            f"{100 * c['fraction_beyond']:.1f} % beyond {c['v_tol_mps']:g} m/s or "
            f"{c['omega_tol_rad_s']:g} rad/s")


def _write(out: Path, result: ReplayResult) -> list[str]:
    """The plot; the per-frame files were streamed by ``replay_sequence(out_dir=out)``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lasercal.plots.nav import plot_path

    fig, ax = plt.subplots(figsize=(7, 5))
    plot_path(ax, result.path, decisions=result.path_decisions,
              points_world=result.obstacle_map)
    ax.set_title("recorded path" if result.poses_recorded
                 else "dead-reckoned path from the commands")
    fig.savefig(out / "birdseye.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return ["commands.csv", "trajectory.csv", "decisions.jsonl", "points.ply", "birdseye.png"]
