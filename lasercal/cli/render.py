"""``lasercal render``: a seeded, deterministic data set (images + truth) from a spec file."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import typer

from lasercal.cli._options import ForceOption, JsonOption, QuietOption

__all__ = ["render"]


def render(
    spec: Annotated[Path, typer.Argument(exists=True, dir_okay=False,
                                         help="Data-set spec (YAML), e.g. calib_data/spec.yaml.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("rendered"),
    force: ForceOption = False,
    quiet: QuietOption = False,
    json: JsonOption = False,
) -> None:
    """Render checkerboard views, laser off/on pairs and a robot's sequence, with their truth.

    The output folder is replaced as a whole (a spec file inside it is kept).

    Example: lasercal render calib_data/spec.yaml -o calib_data --force
    """
    from lasercal.cli._common import console, emit_json, progress, report_warnings
    from lasercal.io.outdir import output_folder
    from lasercal.sim.datasets import load_dataset_spec, render_dataset

    parsed = load_dataset_spec(spec)
    total = parsed.n_views + parsed.n_stripe_poses + parsed.n_frames
    ticks = iter(progress(range(total), total=total, label="rendering", quiet=quiet or json))
    # rendering into the spec's own folder (calib_data/) keeps the spec in the new folder
    spec_abs, out_abs = spec.resolve(), out.resolve()
    keep = [spec_abs.relative_to(out_abs).as_posix()] if spec_abs.is_relative_to(out_abs) else []
    with report_warnings(quiet=quiet) as warned, \
            output_folder(out, command="render", force=force, keep=keep) as tmp:
        summary = render_dataset(parsed, tmp, on_image=lambda: _advance(ticks))
    for _ in ticks:  # close the progress bar
        pass
    result = {"out": str(out), "checkerboard_views": summary.n_views,
              "stripe_pairs": summary.n_stripe_pairs, "sequence_frames": summary.n_frames,
              "files": len(summary.files), "megabytes": round(summary.bytes_written / 1e6, 2),
              "warnings": warned}
    if json:
        emit_json(result)
    elif not quiet:
        console.print(f"wrote {result['files']} files ({result['megabytes']} MB) to {out}: "
                      f"{summary.n_views} checkerboard views, {summary.n_stripe_pairs} laser "
                      f"off/on pairs, {summary.n_frames} sequence frames, truth in each folder")


def _advance(ticks: Iterator[int]) -> None:
    next(ticks, None)
