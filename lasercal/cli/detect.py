"""``lasercal detect``: the laser stripe of images or video, no rig needed -> centres, overlays."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from lasercal.cli._options import (
    ColorOption,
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
    TopicOption,
    TwinOffOption,
    TwinOnOption,
    TwinsOption,
)

__all__ = ["detect"]


def detect(
    inputs: Annotated[list[str], typer.Argument(
        help="Laser images: files, folders, quoted globs ('run/*.png') or video files.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("detect"),
    preset: PresetOption = "default",
    orientation: OrientationOption = None,
    color: ColorOption = "auto",
    overlay_every: Annotated[int, typer.Option(
        min=1, help="Write the overlay of every N-th frame only (long videos).")] = 1,
    max_megapixels: MaxMegapixelsOption = 50.0,
    topic: TopicOption = None,
    start: StartOption = 0,
    stop: StopOption = None,
    every: EveryOption = 1,
    twin_on: TwinOnOption = None,
    twin_off: TwinOffOption = None,
    twins: TwinsOption = True,
    force: ForceOption = False,
    quiet: QuietOption = False,
    json_out: JsonOption = False,
) -> None:
    """Find the laser stripe in every frame and write centres.csv, overlays/ and summary.json.

    No rig file is needed: use it to check the detector (preset, orientation, colour) on your
    own images before calibrating. The output folder is replaced as a whole, and only by a run
    that read at least one frame. Exit codes: 0 done; 2 error (the folder is left as it was).

    Example: lasercal detect 'run/*.png' -o detect/ --color green
    """
    from lasercal.cli._common import emit_json, progress, report_warnings
    from lasercal.cli._options import frame_inputs, refuse_no_frame, twin_suffixes
    from lasercal.io.outdir import output_folder
    from lasercal.sensing.detect_run import write_detection

    silent = quiet or json_out
    twin = twin_suffixes(twin_on, twin_off, twins=twins)
    with report_warnings(quiet=silent) as messages, \
            output_folder(out, command="detect", force=force) as tmp:
        stream = frame_inputs(inputs, twin=twin, max_megapixels=max_megapixels,
                              select=FrameSelection(topic, start, stop, every))
        frames = progress(stream, total=None, label="detect", quiet=silent)
        run, written = write_detection(tmp, frames, preset=preset, orientation=orientation,
                                       color=color, overlay_every=overlay_every,
                                       twins=stream.plan)
        refuse_no_frame(len(run.frames), run.n_skipped, run.first_error)
        files = [out / f.relative_to(tmp) for f in written]
    summary = run.summary() | {"out": str(out), "files": [str(f) for f in files],
                               "warnings": messages}
    if json_out:
        emit_json(summary)
    elif not quiet:
        _table(summary, stream.describe())


def _table(summary: dict[str, Any], twins: str) -> None:
    from rich.table import Table

    from lasercal.cli._common import color_text, console

    stats = summary["found_per_frame"]
    fraction = summary["scanline_fraction"]
    t = Table(title="lasercal detect", show_header=False)
    t.add_column("what")
    t.add_column("value", justify="right")
    for k, v in (("frames", summary["frames"]), ("skipped (unreadable)", summary["skipped"]),
                 ("frames with a stripe", summary["frames_with_stripe"]),
                 ("median scanlines found", "-" if stats is None else f"{stats['median']:g}"),
                 ("scanlines found", "-" if fraction is None else f"{100 * fraction:.1f} %"),
                 ("detector", f"{summary['preset']}, {summary['orientation']}"),
                 ("laser colour", color_text(summary["laser_color"])),
                 ("laser-off twins", twins),
                 ("output", summary["out"])):
        t.add_row(k, str(v))
    console.print(t)
