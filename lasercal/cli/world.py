"""``lasercal world``: Gazebo SDF worlds as lasercal world files; seeded benchmark worlds."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from lasercal.cli._common import Command, Group, handle_errors
from lasercal.cli._options import ForceOption, JsonOption, QuietOption
from lasercal.errors import ConfigError

if TYPE_CHECKING:
    from lasercal.scene import RobotSpec

__all__ = ["world_app"]

world_app = typer.Typer(name="world", no_args_is_help=True, cls=Group,
                        help="World files: import Gazebo worlds, generate benchmark worlds.")


def import_world(
    source: Annotated[Path, typer.Argument(
        exists=True, dir_okay=False, help="Gazebo SDF world (.world or .sdf).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="World YAML file to write.")],
    start: Annotated[str | None, typer.Option(
        help="Robot start x,y,yaw in metres and radians, frame of the SDF world. "
        "Default: 0,0,0.")] = None,
    goal: Annotated[str | None, typer.Option(
        help="Goal x,y in metres: where the target marker stands. Default: no target.")] = None,
    robot: Annotated[str | None, typer.Option(
        help="Robot size preset: jackal (0.43 m wide, 0.508 m long).")] = None,
    robot_width: Annotated[float | None, typer.Option(
        min=0.01, help="Robot width, metres (with --robot-length).")] = None,
    robot_length: Annotated[float | None, typer.Option(
        min=0.01, help="Robot length, metres (with --robot-width).")] = None,
    path: Annotated[Path | None, typer.Option(
        "--path", exists=True, dir_okay=False,
        help="Reference path (.npy, or .csv of x,y rows), for BARN's metric in evaluate.")
    ] = None,
    path_cells: Annotated[str | None, typer.Option(
        help="The reference path is in grid cells: SCALE,X0,Y0 gives x' = SCALE*x + X0, "
        "y' = SCALE*y + Y0 in metres (BARN: 0.15,-4.575,5.075). Default: metres.")] = None,
    quiet: QuietOption = False,
    json_out: JsonOption = False,
) -> None:
    """Read a Gazebo world's static cylinders and boxes into a world YAML file.

    Models lasercal cannot represent (meshes, spheres, includes, moving or tilted models) are
    skipped and named in one warning. The robot keeps its rectangle (the simulator checks
    collisions on it) and the circle through its corners (the planners keep that clear).

    Example (a BARN world: start facing +y, goal 10 m ahead):
    lasercal world import world_5.world -o world_5.yaml --start=-2.25,3,1.5708
    --goal=-2.25,13 --robot jackal --path path_5.npy --path-cells=0.15,-4.575,5.075
    """
    from lasercal.cli._common import console, emit_json, report_warnings
    from lasercal.io.atomic import atomic_write_text
    from lasercal.io.sdf import read_reference_path, read_sdf_world
    from lasercal.io.worldfile import dump_world

    start_pose = _numbers(start, 3, "--start") if start is not None else (0.0, 0.0, 0.0)
    goal_xy = _numbers(goal, 2, "--goal") if goal is not None else None
    cells = _numbers(path_cells, 3, "--path-cells") if path_cells is not None else None
    if cells is not None and path is None:
        raise ConfigError("--path-cells: give the reference path with --path")
    spec = _robot(robot, robot_width, robot_length, (start_pose[0], start_pose[1],
                                                     start_pose[2]))
    ref = read_reference_path(path, cells=(cells[0], cells[1], cells[2]) if cells else None) \
        if path is not None else ()
    with report_warnings(quiet=quiet or json_out) as warned:
        result = read_sdf_world(source, robot=spec, goal=(goal_xy[0], goal_xy[1])
                                if goal_xy else None, reference_path=ref)
    header = f"# imported from {source.name} by lasercal world import\n"
    atomic_write_text(out, header + dump_world(result.world))
    w = result.world
    summary = {"source": str(source), "out": str(out), "cylinders": len(w.cylinders),
               "boxes": len(w.boxes), "models": result.n_models, "skipped": list(result.skipped),
               "start": list(w.robot.start), "goal": list(w.target.position) if w.target else None,
               "footprint_radius_m": w.robot.footprint_radius_m, "width_m": w.robot.width_m,
               "length_m": w.robot.length_m, "reference_path_points": len(w.reference_path),
               "warnings": warned}
    if json_out:
        emit_json(summary)
    elif not quiet:
        console.print(f"wrote {out}: {len(w.cylinders)} cylinders, {len(w.boxes)} boxes from "
                      f"{result.n_models} models ({len(result.skipped)} skipped); goal "
                      f"{summary['goal'] or 'none'}; robot footprint radius "
                      f"{w.robot.footprint_radius_m:.3f} m; reference path "
                      f"{len(w.reference_path)} points", soft_wrap=True)


world_app.command("import", cls=Command)(handle_errors(import_world))


def generate_worlds(
    out: Annotated[Path, typer.Argument(help="Output folder of world YAML files.")],
    kind: Annotated[Literal["barn-like", "random"], typer.Option(
        help="barn-like: BARN's corridor and a field of posts grown by a cellular automaton, "
        "a Jackal, 10 m to the goal; random: bench_nav.py's random worlds (cylinders, boxes, "
        "walls).")] = "barn-like",
    count: Annotated[int, typer.Option(min=1, max=1000, help="Worlds to write.")] = 50,
    seed: Annotated[int, typer.Option(
        min=0, help="World k is generated from seed 1000 * SEED + k, as bench_nav.py's random "
        "worlds.")] = 0,
    force: ForceOption = False,
    quiet: QuietOption = False,
    json_out: JsonOption = False,
) -> None:
    """Write seeded benchmark worlds for lasercal evaluate, each named by its own seed.

    World k of --seed S is world_{1000 S + k}.yaml (world_1000.yaml .. for --seed 1), so the
    folders of several seeds can be evaluated together. The same kind, count and seed write
    the same worlds. barn-like worlds carry a reference path, for BARN's metric; run them as
    BARN's: --time-limit 100 --success-radius 1.

    Example: lasercal world generate barn_like/ --count 50 --seed 1
    """
    from lasercal.cli._common import console, emit_json, progress
    from lasercal.io.outdir import output_folder
    from lasercal.io.worldfile import dump_world
    from lasercal.sim.random_worlds import barn_like_world, random_world

    make = barn_like_world if kind == "barn-like" else random_world
    seeds = [1000 * seed + k for k in range(count)]
    # the folder is moved into place whole once every file is written, or not at all
    with output_folder(out, command="world generate", force=force) as tmp:
        for k, s in enumerate(progress(seeds, total=count, label=f"{kind} worlds",
                                       quiet=quiet or json_out)):
            header = (f"# lasercal world generate --kind {kind} --seed {seed}: world {k}, "
                      f"seed {s}\n")
            (tmp / _world_name(s)).write_text(header + dump_world(make(s)))
    summary = {"out": str(out), "kind": kind, "count": count, "seed": seed,
               "seeds": [seeds[0], seeds[-1]]}
    if json_out:
        emit_json(summary)
    elif not quiet:
        console.print(f"wrote {count} {kind} worlds to {out} ({_world_name(seeds[0])} .. "
                      f"{_world_name(seeds[-1])})", soft_wrap=True)


def _world_name(seed: int) -> str:
    return f"world_{seed:04d}.yaml"


world_app.command("generate", cls=Command)(handle_errors(generate_worlds))


def _numbers(text: str, size: int, option: str) -> tuple[float, ...]:
    """``size`` comma-separated finite numbers, else a one-line error naming the option."""
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != size or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"{option}: {text!r}, expected {size} comma-separated numbers")
    return vals


def _robot(preset: str | None, width: float | None, length: float | None,
           start: tuple[float, float, float]) -> RobotSpec:
    from lasercal.io.sdf import ROBOT_PRESETS, robot_from_size
    from lasercal.scene import RobotSpec

    if preset is not None and (width is not None or length is not None):
        raise ConfigError("--robot: give a preset or --robot-width/--robot-length, not both")
    if preset is not None:
        if preset not in ROBOT_PRESETS:
            raise ConfigError(f"--robot: unknown preset {preset!r} (known: "
                                f"{', '.join(sorted(ROBOT_PRESETS))})")
        return robot_from_size(*ROBOT_PRESETS[preset], start=start)
    if (width is None) != (length is None):
        raise ConfigError("--robot-width and --robot-length go together")
    if width is not None and length is not None:
        return robot_from_size(width, length, start=start)
    return RobotSpec(start=start)
