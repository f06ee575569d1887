"""Navigation benchmark: the paper's Fig. 11 world jittered, and seeded BARN-style random worlds.

Runs the Table 1 policy and the reference planners on the same sensor, side by side: ``dwa``,
DWA under a global planner with recovery (as ROS's move_base), and ``dwa-local``, DWA alone.
Prints success / collision / timeout rates, mean time to the target and path length over the
straight-line distance (successful runs only).

    python benchmarks/bench_nav.py                       # everything through the images
    python benchmarks/bench_nav.py --random-sensor truth  # random worlds on the exact scan
    python benchmarks/bench_nav.py --frame-scale 1 --planners table1 --json out.json  # VGA

By default every frame is rendered (fast mode) and runs the full image pipeline of ``lasercal
reconstruct``, for the jittered Fig. 11 copies and the random worlds alike: about 15 ms per
320x240 frame, about 25 minutes on two cores for both planners. ``--random-sensor truth``
replaces the random worlds' images by the exact laser ray cast, which feeds the same FrameMap
to the same planners, in a few minutes.

All planners keep obstacle returns in the odometry frame: ``dwa`` in Table 1's memory (kept
up to 6 m instead of 4 m, for its global map, every return instead of those seen within 2 m,
and for 30 s and 4 m of motion instead of Table 1's 100 s and 16 m, ``lasercal.nav.dwa``),
``dwa-local`` in its own over the same 30 s and 1.5 m; ``--planners
table1,dwa,dwa-local,dwa-short`` adds DWA alone with a shorter memory (90 frames = 3 s, 1.2 m,
every 4th column). Failed runs are listed under each table with what they hit.

Each run is one :func:`lasercal.sim.evaluate.run_one` (the code of ``lasercal evaluate``), seeded
by its world's index, and the runs are spread over a Dask ``LocalCluster`` of ``--jobs``
workers.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace

import numpy as np

from lasercal.io.worldfile import load_world
from lasercal.nav.reference import DWAConfig
from lasercal.scene import Cylinder, Target, World
from lasercal.sim.evaluate import EvalRun, EvalWorld, evaluate_runs, planner_configs
from lasercal.sim.random_worlds import random_world
from lasercal.sim.worlds import world_path


def jitter(world: World, rng: np.random.Generator, amount: float) -> World:
    """Every object moved at random by up to ``amount`` metres."""
    def move(xy):
        r, a = amount * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        return (xy[0] + r * np.cos(a), xy[1] + r * np.sin(a))

    cyl = tuple(Cylinder(move(c.center), c.radius, c.height, c.albedo) for c in world.cylinders)
    tgt = world.target
    tgt = replace(tgt, position=move(tgt.position)) if isinstance(tgt, Target) else tgt
    return replace(world, cylinders=cyl, target=tgt)


# "dwa-short": DWA with a 3 s / 1.2 m / every-4th-column memory
SHORT_MEMORY = DWAConfig(memory_frames=90, memory_range_m=1.2, memory_stride=4)


def sim_configs(labels, args):
    """Planner label -> SimConfig; ``dwa-short`` is ``dwa-local`` with :data:`SHORT_MEMORY`."""
    out = {}
    for label in labels:
        name = "dwa-local" if label == "dwa-short" else label
        cfg = planner_configs([name], time_limit_s=args.time_limit,
                              frame_scale=args.frame_scale)[name]
        out[label] = replace(cfg, dwa=SHORT_MEMORY) if label == "dwa-short" else cfg
    return out


def run_sets(sets, planners, args):
    """Every (set, world, planner) on one Dask cluster; rows per set and planner, world order.

    ``sets`` maps a set name to ``(worlds, sensor)``; world ``i`` of a set runs with seed ``i``.
    """
    worlds = [EvalWorld(f"{name}-{i}", w) for name, (ws, _) in sets.items()
              for i, w in enumerate(ws)]
    runs = [EvalRun(f"{name}-{i}", p, i, sensor) for name, (ws, sensor) in sets.items()
            for p in planners for i in range(len(ws))]
    rows = {name: {p: [None] * len(ws) for p in planners} for name, (ws, _) in sets.items()}
    for rec in evaluate_runs(worlds, runs, sim_configs(planners, args), n_workers=args.jobs):
        name, i = rec.run.world.rsplit("-", 1)
        rows[name][rec.run.planner][int(i)] = {
            "world": int(i), "outcome": rec.sim_outcome, "time_s": rec.time_s,
            "path_ratio": rec.path_length_m / rec.straight_line_m, "stages": list(rec.stages),
            "wall_s": rec.wall_s, "hit": rec.hit}
    return rows


def summary(rows):
    n = len(rows)
    ok = [r for r in rows if r["outcome"] == "reached"]
    rate = {k: sum(r["outcome"] == k for r in rows) / n
            for k in ("reached", "collision", "timeout", "stopped_short")}
    return {"n": n, **rate,
            "time_s": float(np.mean([r["time_s"] for r in ok])) if ok else float("nan"),
            "path_ratio": float(np.mean([r["path_ratio"] for r in ok])) if ok else float("nan"),
            "wall_s": float(sum(r["wall_s"] for r in rows))}


def table(title, results):
    print(f"\n{title}")
    print(f"{'planner':9s} {'n':>3s} {'success':>8s} {'collide':>8s} {'timeout':>8s} "
          f"{'short':>6s} {'time s':>7s} {'path/L':>7s} {'wall s':>7s}")
    for name, s in results.items():
        print(f"{name:9s} {s['n']:3d} {s['reached']:8.0%} {s['collision']:8.0%} "
              f"{s['timeout']:8.0%} {s['stopped_short']:6.0%} {s['time_s']:7.1f} "
              f"{s['path_ratio']:7.2f} {s['wall_s']:7.0f}")


def failures(rows_by_planner):
    """List the runs that did not reach the target, with how they ended."""
    for name, rows in rows_by_planner.items():
        bad = [r for r in rows if r["outcome"] != "reached"]
        if bad:
            print(f"  {name} failures: " + "; ".join(
                f"#{r['world']} {r['outcome']}" + (f" ({r['hit']})" if r["hit"] else "")
                for r in bad))


def paper_stages(rows):
    """Runs that reach the target through the paper's stages: avoid left, avoid right, target."""
    def ok(stages):
        try:
            i = stages.index("avoid_right", stages.index("avoid_left"))
        except ValueError:
            return False
        return "go_to_target" in stages[i:]

    return sum(r["outcome"] == "reached" and ok(r["stages"]) for r in rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=10, help="jittered Fig. 11 copies")
    ap.add_argument("--jitter", type=float, default=0.1, help="max object move, metres")
    ap.add_argument("--worlds", type=int, default=50, help="random worlds")
    ap.add_argument("--sensor", default="pipeline", choices=("pipeline", "truth"),
                    help="sensor for the Fig. 11 copies")
    ap.add_argument("--random-sensor", default="pipeline", choices=("pipeline", "truth"),
                    help="sensor for the random worlds")
    ap.add_argument("--planners", default="table1,dwa,dwa-local",
                    help="comma-separated: table1, dwa, dwa-local, dwa-short (dwa-local with a "
                    "3 s memory)")
    ap.add_argument("--frame-scale", type=float, default=0.5, help="0.5: 320x240 frames")
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="Dask worker processes (default: one per CPU)")
    ap.add_argument("--json", default=None, help="write all rows and summaries here")
    args = ap.parse_args()
    planners = args.planners.split(",")
    rng = np.random.default_rng(args.seed)
    base = load_world(world_path("paper_fig11"))
    fig11 = [jitter(base, rng, args.jitter) for _ in range(args.copies)]
    fields = [random_world(args.seed * 1000 + i) for i in range(args.worlds)]
    sets = {name: (worlds, sensor) for name, worlds, sensor in (
        ("fig11", fig11, args.sensor), ("random", fields, args.random_sensor)) if worlds}
    rows = run_sets(sets, planners, args)
    out = {"args": vars(args), "fig11": {}, "random": {}}
    for name, (worlds, sensor) in sets.items():
        for planner in planners:
            out[name][planner] = {"summary": summary(rows[name][planner]),
                                  "rows": rows[name][planner]}
        table(f"{name}: {len(worlds)} worlds, sensor={sensor}, "
              f"frame_scale={args.frame_scale}, limit {args.time_limit:.0f} s",
              {p: out[name][p]["summary"] for p in planners})
        failures({p: out[name][p]["rows"] for p in planners})
        if name == "fig11" and "table1" in planners:
            print(f"  table1 through the paper's stages (avoid left, avoid right, target): "
                  f"{paper_stages(out[name]['table1']['rows'])} of {len(worlds)}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
