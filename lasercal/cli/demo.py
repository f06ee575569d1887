"""``lasercal demo``: the whole pipeline on the bundled calib_data/, scored on its truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lasercal.cli._options import ForceOption, QuietOption

from lasercal.cli._common import console, emit_json, progress, report_warnings

__all__ = ["demo"]


def demo(
    out: Annotated[Path, typer.Argument(help="Folder for everything the demo writes.")] = Path(
        "demo_out"),
    data: Annotated[Path | None, typer.Option(
        exists=True, file_okay=False, help="A data folder laid out like calib_data/ "
        "(default: the bundled one).")] = None,
    force: ForceOption = False,
    quiet: QuietOption = False,
    json_out: Annotated[bool, typer.Option(
        "--json", metavar="", help="Print the figures as JSON.")] = False,
) -> None:
    """Calibrate camera and laser, reconstruct the sequence, and drive the paper's world.

    Runs on the bundled calib_data/ (rendered by lasercal, so every figure is compared with
    its truth) and writes rig.yaml, calibration/, reconstruct/ and simulate/ into OUT.

    Example: lasercal demo demo_out
    """
    from lasercal.calib.intrinsics import COVERAGE_WARNING
    from lasercal.demo import run_demo

    quiet = quiet or json_out

    def bar(items, *, total, label):  # the library asks for progress(items, total=, label=)
        return progress(items, total=total, label=label, quiet=quiet)

    with report_warnings(quiet=quiet) as warned:
        result = run_demo(data, out, progress=bar, force=force)
    if json_out:
        emit_json({**result.summary, "warnings": warned,
                   "files": {k: str(v) for k, v in result.files.items()}})
        return
    if quiet:
        return
    from rich.table import Table

    table = Table(title="lasercal demo on calib_data/ (rendered: truth known)")
    for col in ("stage", "figure", "lasercal", "truth / target"):
        table.add_column(col)
    for row in result.rows:
        table.add_row(*row)
    console.print(table)
    for name, path in result.files.items():
        console.print(f"  {name:12s} {path}")
    if data is None and any(COVERAGE_WARNING in w for w in warned):
        console.print("note: the coverage warnings above are the bundled data's, not your "
                      "machine's: its board views leave the image corners out, as many first "
                      "captures do, and lasercal says so as it would of yours")
