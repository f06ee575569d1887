"""``lasercal navigate``: replay recorded laser frames through the navigation policy."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["navigate"]


def navigate(
    frames: Annotated[list[str], typer.Argument(
        help="Laser images in order: files, folders, quoted globs or video files.")],
    calib: Annotated[Path, typer.Option(
        "--calib", exists=True, dir_okay=False, help="Rig file from lasercal calibrate.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("nav"),
    fps: Annotated[float, typer.Option(min=0.1, help="Frame rate of the recording, Hz.")
    ] = 30.0,
    preset: Annotated[str, typer.Option(help="Stripe detector: default, fast, paper or steger.")
    ] = "default",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print nothing but errors.")
    ] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Per frame: obstacles, decision and wheel commands; the dead-reckoned path; birdseye.png.

    Example: lasercal navigate 'run/*.png' --calib rig.yaml -o nav/
    """
    from lasercal.cli._common import console, die, emit_json, report_warnings
    from lasercal.errors import LasercalError
    from lasercal.io import rigfile
    from lasercal.nav.replay import replay_sequence
    from lasercal.sensing.images import iter_images

    silent = quiet or json_out
    try:
        rig = rigfile.load_rig(calib)
        if rig.laser is None:
            raise LasercalError(f"{calib}: the rig has no laser plane (camera only); run "
                                "lasercal calibrate --stripes ... to calibrate the laser first")
        with report_warnings(quiet=silent):
            items = ((it.name, it.image) for it in iter_images(frames))
            result = replay_sequence(items, rig, fps=fps, stripe_preset=preset)
        if not result.frames:
            raise LasercalError("no readable frame among the inputs")
        out.mkdir(parents=True, exist_ok=True)
        files = _write(out, result)
    except (LasercalError, ValueError, OSError) as err:
        die(err)
    counts: dict[str, int] = {}
    for f in result.frames:
        counts[f.decision.kind.value] = counts.get(f.decision.kind.value, 0) + 1
    summary = {"frames": len(result.frames), "skipped": [list(s) for s in result.skipped],
               "decisions": counts, "final_pose": [round(float(v), 4) for v in result.poses[-1]],
               "files": files}
    if json_out:
        emit_json(summary)
    elif not quiet:
        console.print(f"{len(result.frames)} frames: "
                      + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
                      + f"; wrote {', '.join(files)} to {out}")


def _write(out: Path, result: object) -> list[str]:
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lasercal.io.atomic import atomic_path, atomic_write_text
    from lasercal.nav.replay import commands_csv
    from lasercal.plots.nav import plot_birdseye

    atomic_write_text(out / "commands.csv", commands_csv(result))  # type: ignore[arg-type]
    poses = result.poses  # type: ignore[attr-defined]
    atomic_write_text(out / "trajectory.csv", "step,x,y,theta\n" + "".join(
        f"{i},{p[0]:.5f},{p[1]:.5f},{p[2]:.5f}\n" for i, p in enumerate(poses)))
    lines = [json.dumps({"frame": i, "name": f.name, "obstacles": list(f.obstacles),
                         "target_robot": f.target_robot, **f.decision.as_dict(),
                         "omega_l": f.command.omega_l, "omega_r": f.command.omega_r})
             for i, f in enumerate(result.frames)]  # type: ignore[attr-defined]
    atomic_write_text(out / "decisions.jsonl", "\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(7, 5))
    plot_birdseye(ax, poses, decisions=[f.decision.kind.value for f in result.frames],
                  points_world=result.points_world)  # type: ignore[attr-defined]
    ax.set_title("dead-reckoned path from the commands")
    with atomic_path(out / "birdseye.png") as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return ["commands.csv", "trajectory.csv", "decisions.jsonl", "birdseye.png"]
