"""``lasercal reconstruct``: stripe images or video -> 3-D points, local maps, fused map, grid."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from lasercal.cli._options import (
    CropOption,
    ForceOption,
    JsonOption,
    MaxMegapixelsOption,
    OrientationOption,
    PresetOption,
    QuietOption,
    StrictOption,
    TwinOffOption,
    TwinOnOption,
)

__all__ = ["reconstruct"]


def reconstruct(
    inputs: Annotated[list[str], typer.Argument(
        help="Laser images: files, folders, quoted globs ('run/*.png') or video files.")],
    calib: Annotated[Path, typer.Option(
        "--calib", exists=True, dir_okay=False, help="Rig file from lasercal calibrate.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("recon"),
    poses: Annotated[Path | None, typer.Option(
        exists=True, dir_okay=False, help="Robot poses, CSV frame,t,x,y,theta (frame = input "
        "order). Without: every frame at the identity pose (a static sensor).")] = None,
    preset: PresetOption = "default",
    orientation: OrientationOption = None,
    crop: CropOption = True,
    max_megapixels: MaxMegapixelsOption = 50.0,
    twin_on: TwinOnOption = None,
    twin_off: TwinOffOption = None,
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
    from lasercal.cli._options import check_strict, frame_inputs, refuse_no_frame
    from lasercal.io import rigfile
    from lasercal.io.outdir import output_folder
    from lasercal.io.poses import read_poses
    from lasercal.sensing.reconstruct import ReconstructConfig, write_reconstruction
    from lasercal.sensing.reconstruct import reconstruct as run

    silent = quiet or json_out
    items = frame_inputs(inputs, twin_on=twin_on, twin_off=twin_off,
                         max_megapixels=max_megapixels)
    config = ReconstructConfig(preset=preset, orientation=orientation, crop_to_plane=crop)
    rig = rigfile.load_laser_rig(calib)
    pose_table = None if poses is None else read_poses(poses)
    with report_warnings(quiet=silent) as messages, \
            output_folder(out, command="reconstruct", force=force) as tmp:
        frames = progress(items, total=None, label="reconstruct", quiet=silent)
        rec = run(frames, rig, poses=pose_table, config=config)
        refuse_no_frame(len(rec.frames), rec.n_skipped,
                        next((f.error for f in rec.frames if f.error), None))
        files = [out / f.relative_to(tmp) for f in write_reconstruction(tmp, rec)]
    summary = rec.summary() | {"out": str(out), "files": [str(f) for f in files],
                               "warnings": messages}
    if json_out:
        emit_json(summary)
    elif not quiet:
        _table(summary)
    check_strict(strict, rec.n_skipped, len(rec.frames))


def _table(summary: dict[str, Any]) -> None:
    from rich.table import Table

    from lasercal.cli._common import console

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
                 ("output", summary["out"])):
        t.add_row(k, str(v))
    console.print(t)
