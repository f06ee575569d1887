"""``lasercal simulate``: a closed loop in a world file, rendered frames through the pipeline."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, cast

import typer

from lasercal.cli._options import ForceOption, JsonOption, LaserFanOption, QuietOption

__all__ = ["simulate"]


def simulate(
    world: Annotated[str, typer.Argument(
        help="World YAML file, or the name of a bundled world (paper_fig11).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("sim"),
    calib: Annotated[Path | None, typer.Option(
        "--calib", exists=True, dir_okay=False,
        help="Rig file. Default: the world's 'rig', else the built-in paper rig.")] = None,
    planner: Annotated[str, typer.Option(
        help="table1 (the paper's policy), dwa (DWA under a global planner, as ROS move_base) "
        "or dwa-local (DWA alone).")] = "table1",
    sensor: Annotated[str, typer.Option(
        help="pipeline (render + full image pipeline) or truth (exact laser ray cast).")
    ] = "pipeline",
    frame_scale: Annotated[float, typer.Option(
        min=0.05, max=4.0, help="Scale of the rig's image size (0.5: 640x480 -> 320x240).")
    ] = 0.5,
    time_limit: Annotated[float, typer.Option(
        min=0.1, max=3600.0, help="Simulated seconds (at most an hour).")] = 60.0,
    seed: Annotated[int, typer.Option(help="Seed of render noise and wheel slip.")] = 0,
    slip: Annotated[float, typer.Option(
        min=0.0, max=1.0, help="Relative wheel-speed noise.")] = 0.0,
    laser_fan: LaserFanOption = 70.0,
    frames: Annotated[bool, typer.Option(
        "--frames", metavar="",
        help="Also save rendered frames (frames/*.png) and frames.mp4.")] = False,
    frame_every: Annotated[int, typer.Option(min=1, help="With --frames: keep every n-th.")
    ] = 3,
    force: ForceOption = False,
    quiet: QuietOption = False,
    json_out: JsonOption = False,
) -> None:
    """Drive the robot to the target; write trajectory.csv, events.jsonl and trajectory.png.

    Example: lasercal simulate paper_fig11 -o sim/ --frames
    """
    from lasercal.cli._common import console, emit_json
    from lasercal.errors import LasercalError
    from lasercal.io import rigfile
    from lasercal.io.outdir import output_folder
    from lasercal.io.worldfile import load_world
    from lasercal.sim import loop as sim
    from lasercal.sim.outputs import sim_summary, write_sim_outputs
    from lasercal.sim.worlds import bundled_worlds, world_path

    path = Path(world)
    if not path.exists() and world.removesuffix(".yaml") in bundled_worlds():
        path = world_path(world)
    if not path.is_file():
        raise LasercalError(f"{world}: no such world file (bundled worlds: "
                            f"{', '.join(bundled_worlds())})")
    scene = load_world(path)
    rig_file = calib if calib is not None else (
        path.parent / scene.rig if scene.rig is not None else None)
    rig = rigfile.load_rig(rig_file) if rig_file is not None else None
    # SimConfig checks planner and sensor against its Literal choices
    config = sim.for_robot(sim.SimConfig(
        planner=cast(Any, planner), sensor=cast(Any, sensor), frame_scale=frame_scale,
        time_limit_s=time_limit, rng=seed, wheel_slip=slip, laser_fan_deg=laser_fan,
        keep_frames=frame_every if frames else 0), scene.robot)
    with output_folder(out, command="simulate", force=force) as tmp:
        result = sim.simulate(scene, rig, config=config)
        files = write_sim_outputs(tmp, result, frames=frames)
    summary = {**sim_summary(result), "world": str(path), "files": files}
    if json_out:
        emit_json(summary)
    elif not quiet:
        # from the result, not the summary's 3-decimal figures: the plot's title rounds the same
        console.print(f"{summary['outcome']} after {result.time_s:.1f} s, path "
                      f"{result.path_length_m:.2f} m; stages: "
                      f"{' -> '.join(summary['stages'])}; wrote {len(files)} files to {out}")
