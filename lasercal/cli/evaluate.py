"""``lasercal evaluate``: planners over many worlds and seeds, in parallel on Dask, resumable."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from lasercal.cli._options import JsonOption, LaserFanOption, QuietOption

if TYPE_CHECKING:
    from lasercal.sim.evaluate import EvalWorld

__all__ = ["evaluate"]


def evaluate(
    worlds: Annotated[list[str], typer.Argument(
        help="World YAML files (lasercal world import makes them from Gazebo worlds), or "
        "names of bundled worlds (paper_fig11).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (reopened to resume).")],
    planner: Annotated[str, typer.Option(
        help="Comma-separated planners of the simulator: table1, dwa, ...")] = "table1,dwa",
    sensor: Annotated[str, typer.Option(
        help="pipeline (render + full image pipeline) or truth (exact laser ray cast).")
    ] = "pipeline",
    seeds: Annotated[int, typer.Option(min=1, help="Seeds per world and planner: 0..N-1.")] = 1,
    time_limit: Annotated[float, typer.Option(
        min=0.1, max=3600.0, help="Simulated seconds per run (BARN: 100).")] = 60.0,
    frame_scale: Annotated[float, typer.Option(
        min=0.05, max=4.0, help="Scale of the rig's image size (0.5: 640x480 -> 320x240).")
    ] = 0.5,
    success_radius: Annotated[float | None, typer.Option(
        min=0.0, help="Success when the robot's centre comes this close to the goal, metres "
        "(BARN: 1). Default: the simulator's arrival at the target.")] = None,
    calib: Annotated[Path | None, typer.Option(
        "--calib", exists=True, dir_okay=False,
        help="Rig file for every world. Default: each world's 'rig', else the built-in paper "
        "rig.")] = None,
    laser_fan: LaserFanOption = 70.0,
    scheduler: Annotated[str | None, typer.Option(
        help="Dask scheduler address (tcp://HOST:8786). Default: a local cluster.")] = None,
    workers: Annotated[int | None, typer.Option(
        min=1, help="Worker processes of the local cluster. Default: one per CPU.")] = None,
    quiet: QuietOption = False,
    json_out: JsonOption = False,
) -> None:
    """Run every (world, planner, seed); append each to runs.csv as it finishes; summarise.

    Writes runs.csv, settings.json, summary.json (success, collision and timeout per planner
    with 95 % Wilson intervals), outcomes.png and time_vs_difficulty.png. The same command run
    again skips the runs runs.csv already holds (resume after Ctrl-C).

    Example: lasercal evaluate barn/world_*.yaml --planner table1,dwa --sensor truth
    --seeds 3 --time-limit 100 --success-radius 1 -o eval/
    """
    from contextlib import closing

    from lasercal.cli._common import console, emit_json, progress, report_warnings
    from lasercal.errors import ConfigError
    from lasercal.sim.eval_folder import append_run, open_evaluation, write_evaluation_report
    from lasercal.sim.evaluate import evaluate_runs, plan_runs, planner_configs

    if workers is not None and scheduler is not None:
        raise ConfigError("--workers: only for the local cluster; a --scheduler brings its own")
    if sensor not in ("pipeline", "truth"):
        raise ConfigError(f"--sensor: expected pipeline or truth, got {sensor!r}")
    configs = planner_configs([p.strip() for p in planner.split(",") if p.strip()],
                              time_limit_s=time_limit, frame_scale=frame_scale,
                              laser_fan_deg=laser_fan)
    scenes, digests = _load_worlds(worlds, calib)
    runs = plan_runs(scenes, configs, range(seeds), sensor)
    settings = {"format_version": 1, "time_limit_s": time_limit, "frame_scale": frame_scale,
                "laser_fan_deg": laser_fan, "success_radius_m": success_radius,
                "worlds": digests}
    done = {r.run: r for r in open_evaluation(out, settings)}
    todo = [r for r in runs if r not in done]
    if not quiet and not json_out:
        where = scheduler or f"a local cluster of {workers or _cpus()} workers"
        console.print(f"{len(runs)} runs: {len(runs) - len(todo)} already in {out / 'runs.csv'}, "
                      f"{len(todo)} to run on {where}", soft_wrap=True)
    with report_warnings(quiet=quiet or json_out), \
            closing(evaluate_runs(scenes, todo, configs, success_radius_m=success_radius,
                                  client=scheduler, n_workers=workers)) as stream:
        for record in progress(stream, total=len(todo), label="evaluate",
                               quiet=quiet or json_out):
            append_run(out, record)
            done[record.run] = record
    summary = write_evaluation_report(out, [done[r] for r in runs], scenes, settings)
    if json_out:
        emit_json(summary)
    elif not quiet:
        _print_table(summary["planners"], sensor, out)


def _cpus() -> int:
    import os

    return os.cpu_count() or 1


def _load_worlds(names: list[str], calib: Path | None) -> tuple[list[EvalWorld], dict[str, str]]:
    """The worlds under their file stems, checked, and a digest of each with its rig."""
    import hashlib

    from lasercal.errors import ConfigError, LasercalError
    from lasercal.io import rigfile
    from lasercal.io.worldfile import dump_world, load_world
    from lasercal.sim.collision import footprint_collides
    from lasercal.sim.evaluate import EvalWorld
    from lasercal.sim.worlds import bundled_worlds, world_path

    scenes, digests = [], {}
    for name in names:
        path = Path(name)
        if not path.exists() and name.removesuffix(".yaml") in bundled_worlds():
            path = world_path(name)
        if path.suffix.lower() in (".world", ".sdf"):
            raise LasercalError(f"{name}: a Gazebo world; import it first with lasercal world "
                                "import (it needs the start, goal and robot size)")
        if not path.is_file():
            raise LasercalError(f"{name}: no such world file (bundled worlds: "
                                f"{', '.join(bundled_worlds())})")
        world = load_world(path)
        if world.target is None:
            raise LasercalError(f"{path}: the world has no target; evaluate needs a goal")
        hit = footprint_collides(world, world.robot.start, world.robot)
        if hit is not None:
            raise LasercalError(f"{path}: the robot's start overlaps {hit}")
        rig_file = calib if calib is not None else (Path(world.rig) if world.rig else None)
        rig = rigfile.load_rig(rig_file) if rig_file is not None else None
        stem = path.stem
        if stem in digests:
            raise ConfigError(f"{name}: another world is also named '{stem}' (runs are keyed "
                              "by file stem); rename one")
        text = dump_world(world) + (rig_file.read_text(encoding="utf-8") if rig_file else "")
        digests[stem] = hashlib.sha256(text.encode()).hexdigest()[:16]
        scenes.append(EvalWorld(stem, world, rig))
    return scenes, digests


def _print_table(planners: dict[str, Any], sensor: str, out: Path) -> None:
    from lasercal.cli._common import console

    def cell(p: dict[str, Any], k: str) -> str:
        lo, hi = p["intervals"][k]
        return f"{p['rates'][k]:5.0%} [{lo:.0%}-{hi:.0%}]"

    lines = [f"\nsensor {sensor}; rates with 95 % Wilson intervals; time over the successes",
             f"{'planner':10s} {'runs':>5s}  {'success':17s} {'collision':17s} {'timeout':17s} "
             f"{'time s':>7s} {'BARN':>6s}"]
    for name, p in planners.items():
        t = "-" if p["mean_time_s"] is None else f"{p['mean_time_s']:.1f}"
        barn = "-" if p["mean_barn_metric"] is None else f"{p['mean_barn_metric']:.3f}"
        lines.append(f"{name:10s} {p['n']:5d}  {cell(p, 'success'):17s} "
                     f"{cell(p, 'collision'):17s} {cell(p, 'timeout'):17s} {t:>7s} {barn:>6s}")
    lines.append(f"wrote runs.csv, summary.json, outcomes.png, time_vs_difficulty.png to {out}")
    console.print("\n".join(lines), soft_wrap=True)
