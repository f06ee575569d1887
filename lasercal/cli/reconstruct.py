"""``lasercal reconstruct``: stripe images or video -> 3-D points, local maps, fused map, grid."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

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
    from collections.abc import Iterator

    from lasercal.cli._options import FrameStream
    from lasercal.io.bag_out import FrameRecorder
    from lasercal.io.poses import Poses
    from lasercal.rig import Rig

__all__ = ["reconstruct"]


def reconstruct(
    inputs: Annotated[list[str] | None, typer.Argument(
        callback=require_inputs,
        help="Laser images: files, folders, quoted globs ('run/*.png'), video files, or one "
        "ROS bag or MCAP file (none with --device).")] = None,
    *,
    calib: Annotated[Path, typer.Option(
        "--calib", exists=True, dir_okay=False, help="Rig file from lasercal calibrate.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("recon"),
    poses: Annotated[Path | None, typer.Option(
        exists=True, dir_okay=False, help="Robot poses, CSV frame,t,x,y,theta (frame = input "
        "order). Without: every frame at the identity pose (a static sensor).")] = None,
    odom_topic: Annotated[str | None, typer.Option(
        help="nav_msgs/Odometry topic of a bag input: the robot poses, interpolated at the frame "
        "times (instead of --poses).")] = None,
    bag_out: Annotated[Path | None, typer.Option(
        dir_okay=False, help="Also write a ROS 2 bag (FILE.mcap): per frame PointCloud2 and "
        "LaserScan, /tf poses, the occupancy grid at the end, /tf_static from the rig's mount "
        "(docs/ros.md).")] = None,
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
    """Reconstruct every frame and write points.ply, frames.jsonl, map.ply/.pcd, occupancy, plot.

    The output folder is replaced as a whole, and only by a run that read at least one frame.
    Exit codes: 0 done (skipped frames are counted in the summary); 2 error (the folder is
    left as it was); 3 with --strict, when frames were skipped (the outputs are written).

    Example: lasercal reconstruct 'run/*.png' --calib rig.yaml -o recon/ --poses poses.csv
    """
    from lasercal.cli._common import emit_json, progress, report_warnings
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
    from lasercal.sensing.reconstruct import ReconstructConfig, write_reconstruction
    from lasercal.sensing.reconstruct import reconstruct as run

    silent = quiet or json_out
    names = twin_suffixes(twin_on, twin_off, twins=twins)
    config = ReconstructConfig(preset=preset, orientation=orientation, color=color,
                               crop_to_plane=crop)
    rig = rigfile.load_laser_rig(calib)
    inputs = list(inputs or [])
    select = FrameSelection(topic, start, stop, every, twin_topic, twin)
    pose_table, _ = recorded_poses(inputs, poses, odom_topic, select)
    with report_warnings(quiet=silent) as messages, \
            output_folder(out, command="reconstruct", force=force) as tmp:
        stream = frame_inputs(inputs, twin=names, max_megapixels=max_megapixels,
                              select=select, device=device)
        camera_info = check_bag_camera(stream, camera_info_topic, rig.camera)
        with _bag_recorder(bag_out, rig, stream, pose_table) as record, \
                stream.stop_on_interrupt():
            frames = progress(stream, total=None, label="reconstruct", quiet=silent)
            rec = run(frames, rig, poses=pose_table, config=config, out_dir=tmp,
                      on_frame=record)
            if record is not None:
                record.writer.write_grid(record.last_stamp, rec.occupancy)
            refuse_no_frame(rec.n_frames, rec.n_skipped, rec.first_error)
            files = [out / f.relative_to(tmp) for f in write_reconstruction(tmp, rec)]
    summary = rec.summary() | {"twins": stream.twin_summary(), "out": str(out),
                               "files": [str(f) for f in files], "warnings": messages}
    summary |= {"camera_info": camera_info, "live": stream.live_summary()}
    if json_out:
        emit_json(summary)
    elif not quiet:
        _table(summary, stream.describe())
    check_strict(strict, rec.n_skipped, rec.n_frames)


@contextmanager
def _bag_recorder(path: Path | None, rig: Rig, stream: FrameStream,
                  poses: Poses | None) -> Iterator[FrameRecorder | None]:
    """The ``--bag-out`` writer, its frames stamped by the source's times or the pose file's."""
    if path is None:
        yield None
        return
    from lasercal.io.bag_out import BagLayout, BagWriter, FrameRecorder

    import numpy as np

    # a pose file's times stamp the frames when its rows are the frames 0, 1, 2, ...
    ordered = poses is not None and np.array_equal(poses.frame, np.arange(len(poses.frame)))
    stamps = poses.t if ordered and poses is not None else None

    def clock(index: int) -> float | None:  # the hook runs on the frame the stream gave last
        t = stream.stamp_s
        return float(t) if t is not None and np.isfinite(t) else None

    layout = BagLayout(world_frame="odom") if poses is not None else None
    with BagWriter(path, mount=rig.mount, layout=layout) as writer:
        yield FrameRecorder(writer, stamps=None if stamps is None else list(stamps),
                            clock=clock)


def _table(summary: dict[str, Any], twins: str) -> None:
    from rich.table import Table

    from lasercal.cli._common import color_text, console

    t = Table(title="lasercal reconstruct", show_header=False)
    t.add_column("what")
    t.add_column("value", justify="right")
    mean = summary["mean_time_ms"]
    for k, v in (("frames", summary["frames"]), ("skipped (unreadable)", summary["skipped"]),
                 ("3-D points", summary["points"]),
                 ("obstacles (all frames)", summary["obstacles"]),
                 ("fused map points", summary["map_points"]),
                 ("mean time per frame", "-" if mean is None else f"{mean:.2f} ms"),
                 ("poses", "from file" if summary["poses"] else "identity (none given)"),
                 ("laser-off twins", twins),
                 ("laser colour", color_text(summary["laser_color"])),
                 *_live_rows(summary),
                 ("output", summary["out"])):
        t.add_row(k, str(v))
    console.print(t)


def _live_rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """Rows for a checked camera_info and a live source, when there are."""
    rows = []
    ci = summary.get("camera_info")
    if ci is not None:
        rows.append((f"camera_info {ci['topic']}", f"agrees (within {ci['max_diff_px']:.2f} px)"))
    live = summary.get("live")
    if live is not None:
        rows.append(("frames dropped (live, behind)", str(live["frames_dropped"])))
        if live["interrupted"]:
            rows.append(("ended by", "Ctrl-C"))
    return rows
