"""Where a closed-loop frame's time goes: render, pipeline, ray cast, policy, memory, collision.

Runs :func:`lasercal.sim.loop.simulate` at 320x240 (frame scale 0.5) in the paper's Fig. 11
world and in BARN worlds (imported from ``../shared/data/barn_sample`` with BARN's start, goal
and a Jackal-sized robot, given here as options), on both sensors, and times the stages of
every frame by wrapping the functions the loop calls (one clock pair per call, a few
microseconds each):

- ``render``: :meth:`Renderer.world_view` (the pipeline sensor's image);
- ``pipeline``: :class:`FramePipeline`, stripe detection and triangulation;
- ``local map``: :class:`LocalMapper`, the frame's obstacles and scan (both sensors);
- ``target``: the marker detector on the image;
- ``ray cast``: the truth sensor's laser and visibility rays (:class:`RayCaster`, or
  ``cast_rays`` in code before it), its target check included;
- ``policy``: the planner's step (Table 1's ``decide`` and ``wheel_command``, or DWA's), less
  its memory;
- ``memory``: the obstacle memory update (``update_memory`` / ``remember_points``);
- ``collision``: the footprint check;
- ``other``: the rest of the loop (kinematics, bookkeeping, target reached).

    python benchmarks/bench_loop_profile.py                  # Fig. 11 + ten BARN worlds, 10 s
    python benchmarks/bench_loop_profile.py --quick          # Fig. 11 + BARN 35, 3 s
    python benchmarks/bench_loop_profile.py --quick --before HEAD     # and the code of HEAD
    python benchmarks/bench_loop_profile.py --worlds barn35 --time-limit 30 --planners dwa

Times are CPU time of this process (one core; OpenCV and BLAS held to one thread), so a busy
machine inflates them less than wall time, which is printed beside them. ``--before REV`` (a
git revision, exported with ``git archive``, or a folder holding a ``lasercal`` package) runs
the same runs on that code in a subprocess and prints its figures, the speed-up, and whether
the issue's targets are met: through the image pipeline at least 10 times faster than real
time at 30 Hz in the BARN worlds (3.33 ms a frame), on the exact ray cast at least 100 times
(0.33 ms a frame).

``--floor`` runs each run a second time with its sensor's costliest stage made free: the
render's views (pipeline) or the ray casts' results (truth) of the first run are played back,
so the same trajectory (checked) costs only the rest of the loop. That floor is what a frame
would cost if that stage took no time at all, for instance compiled: a target below it cannot
be met by speeding up that stage alone.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402

import lasercal.sim.loop as loop  # noqa: E402
import lasercal.sim.render as render  # noqa: E402
import lasercal.sim.sensors as sensors  # noqa: E402
from lasercal.io.sdf import (  # noqa: E402
    ROBOT_PRESETS,
    read_reference_path,
    read_sdf_world,
    robot_from_size,
)
from lasercal.io.worldfile import load_world  # noqa: E402
from lasercal.sensing.localmap import LocalMapper  # noqa: E402
from lasercal.sensing.pipeline import FramePipeline  # noqa: E402
from lasercal.sim.worlds import world_path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"
BARN_WORLDS = (5, 35, 65, 95, 125, 155, 185, 215, 245, 275)
RATE_HZ = 30.0
TARGET_MS = {"pipeline": 1e3 / RATE_HZ / 10, "truth": 1e3 / RATE_HZ / 100}

STAGES = ("render", "pipeline", "local map", "target", "ray cast", "policy", "memory",
          "collision")
TOTALS: dict[str, float] = defaultdict(float)
_ACTIVE: list[str] = []


class Tape:
    """The results of the taped calls of one run, recorded and then played back in order."""

    def __init__(self):
        self.mode, self.results, self.next = None, [], 0

    def start(self, mode):
        """``"record"`` (a fresh tape), ``"replay"`` (from its start) or None (pass through)."""
        if mode == "record":
            self.results = []
        self.mode, self.next = mode, 0


TAPE = Tape()


def taped(fn):
    """``fn`` whose results :data:`TAPE` records, or plays back instead of calling it."""
    @functools.wraps(fn)
    def run(*args, **kwargs):
        if TAPE.mode == "replay":
            TAPE.next += 1
            return TAPE.results[TAPE.next - 1]
        out = fn(*args, **kwargs)
        if TAPE.mode == "record":
            TAPE.results.append(out)
        return out
    return run


def timed(stage, fn):
    """``fn`` whose CPU time is added to ``stage`` (less the time of timed calls inside it)."""
    @functools.wraps(fn)
    def run(*args, **kwargs):
        if _ACTIVE and _ACTIVE[-1] == stage:  # a stage's own recursion: count once
            return fn(*args, **kwargs)
        _ACTIVE.append(stage)
        t0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            dt = time.process_time() - t0
            _ACTIVE.pop()
            TOTALS[stage] += dt
            if _ACTIVE:
                TOTALS[_ACTIVE[-1]] -= dt  # nested: the outer stage's own time excludes it
    return run


def instrument():
    """Wrap what the loop calls, where it looks the names up (whichever the code has)."""
    render.Renderer.world_view = timed("render", taped(render.Renderer.world_view))
    FramePipeline.__call__ = timed("pipeline", FramePipeline.__call__)
    LocalMapper.__call__ = timed("local map", LocalMapper.__call__)
    sensors.detect_target = timed("target", sensors.detect_target)
    if hasattr(render, "RayCaster"):
        render.RayCaster.__call__ = timed("ray cast", taped(render.RayCaster.__call__))
    if hasattr(sensors, "cast_rays"):  # the code before RayCaster
        sensors.cast_rays = timed("ray cast", sensors.cast_rays)
    for name in ("decide", "wheel_command", "dwa_planner_step", "dwa_command"):
        if hasattr(loop, name):
            setattr(loop, name, timed("policy", getattr(loop, name)))
    if hasattr(loop, "remember_points"):
        loop.remember_points = timed("memory", loop.remember_points)
    for module in ("lasercal.nav.policy", "lasercal.nav.dwa"):
        mod = sys.modules.get(module)
        if mod is not None and hasattr(mod, "update_memory"):
            mod.update_memory = timed("memory", mod.update_memory)
    for name in ("robot_collides", "footprint_collides"):   # whichever the code has
        if hasattr(loop, name):
            setattr(loop, name, timed("collision", getattr(loop, name)))
    checker = getattr(sys.modules["lasercal.sim.collision"], "FootprintChecker", None)
    if checker is not None:  # the per-run checker of newer code
        checker.__call__ = timed("collision", checker.__call__)


def barn_world(n):
    """BARN world ``n`` with BARN's start (-2.25, 3) facing +y, goal 10 m ahead, a Jackal."""
    folder = SHARED_DATA / "barn_sample"
    robot = robot_from_size(*ROBOT_PRESETS["jackal"], start=(-2.25, 3.0, 1.5708))
    path = read_reference_path(folder / f"path_{n}.npy", cells=(0.15, -4.575, 5.075))
    return read_sdf_world(folder / f"world_{n}.world", robot=robot, goal=(-2.25, 13.0),
                          reference_path=path).world


def load_worlds(names):
    """``fig11`` and ``barnN`` by name (BARN worlds only where the shared data is)."""
    worlds = {}
    for name in names:
        if name == "fig11":
            worlds[name] = load_world(world_path("paper_fig11"))
        elif (SHARED_DATA / "barn_sample").is_dir():
            worlds[name] = barn_world(int(name.removeprefix("barn")))
    return worlds


def profile(world, planner, sensor, time_limit):
    """One run's stage CPU times per frame (ms), its frames, CPU and wall time, outcome."""
    cfg = loop.SimConfig(planner=planner, sensor=sensor, frame_scale=0.5,
                         time_limit_s=time_limit, rng=0)
    robot = world.robot
    cfg = replace(cfg, policy=replace(cfg.policy, robot_width_m=robot.width_m),
                  dwa=replace(cfg.dwa, robot_radius_m=robot.footprint_radius_m))
    TOTALS.clear()
    c0, w0 = time.process_time(), time.perf_counter()
    res = loop.simulate(world, config=cfg)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    n = len(res.decisions)
    per = {s: 1e3 * TOTALS.get(s, 0.0) / n for s in STAGES}
    per["other"] = 1e3 * cpu / n - sum(per.values())
    return {"stages": per, "frames": n, "cpu_ms": 1e3 * cpu / n, "wall_ms": 1e3 * wall / n,
            "outcome": res.outcome, "poses": hashlib.sha1(res.poses.tobytes()).hexdigest()}


def run_all(args):
    """Every (world, sensor, planner) run of the arguments, in this process."""
    cv2.setNumThreads(1)
    instrument()
    rows = []
    for wname, world in load_worlds(args.worlds.split(",")).items():
        for sensor in args.sensors.split(","):
            for planner in args.planners.split(","):
                TAPE.start("record" if args.floor else None)
                r = profile(world, planner, sensor, args.time_limit)
                if args.floor:
                    TAPE.start("replay")
                    f = profile(world, planner, sensor, args.time_limit)
                    TAPE.start(None)
                    if f["poses"] != r["poses"]:
                        sys.exit(f"{wname} {sensor} {planner}: the played-back run drove "
                                 "another trajectory")
                    r["floor_ms"] = f["cpu_ms"]
                rows.append({"world": wname, "cylinders": len(world.cylinders),
                             "sensor": sensor, "planner": planner, **r})
                if not args.json:
                    print_row(rows[-1])
    return rows


def print_header(title, time_limit):
    cols = (*STAGES, "other")
    print(f"{title}: CPU ms per frame at 320x240, {time_limit:g} s simulated at most")
    print(f"{'world':8s} {'cyl':>4s} {'sensor':8s} {'planner':7s} {'frames':>6s} "
          + " ".join(f"{c:>9s}" for c in cols)
          + f" {'total':>7s} {'x real':>6s} {'wall':>7s}  outcome", flush=True)


def print_row(r):
    cols = (*STAGES, "other")
    print(f"{r['world']:8s} {r['cylinders']:4d} {r['sensor']:8s} {r['planner']:7s} "
          f"{r['frames']:6d} " + " ".join(f"{r['stages'][c]:9.2f}" for c in cols)
          + f" {r['cpu_ms']:7.2f} {1e3 / RATE_HZ / r['cpu_ms']:6.1f} {r['wall_ms']:7.2f}  "
          f"{r['outcome']}", flush=True)


def print_floors(rows):
    """Each run's frame, its floor (its costliest sensor stage free) and the target."""
    print("\nfloor: CPU ms per frame with the render (pipeline) or the ray cast (truth) free")
    for r in rows:
        t = TARGET_MS[r["sensor"]]
        stage = "render" if r["sensor"] == "pipeline" else "ray cast"
        verdict = ("" if not r["world"].startswith("barn") else
                   f"  target {t:.2f} ms: "
                   + ("within reach" if r["floor_ms"] <= t else f"out of reach by {stage} alone"))
        print(f"{r['world']:8s} {r['sensor']:8s} {r['planner']:7s} {r['cpu_ms']:7.2f} -> "
              f"{r['floor_ms']:6.2f} ({1e3 / RATE_HZ / r['floor_ms']:5.1f}x){verdict}")


def run_before(rev, args):
    """The same runs on the code of a git revision or a folder, in a subprocess."""
    return run_other_code(rev, __file__, ["--worlds", args.worlds, "--sensors", args.sensors,
                                          "--planners", args.planners,
                                          "--time-limit", str(args.time_limit)])


def run_other_code(rev, script, script_args):
    """``script script_args --json OUT`` on the code of a git revision or a folder; OUT read.

    The revision's ``lasercal`` is exported with ``git archive`` and put first on the
    subprocess's ``PYTHONPATH``; a folder holding a ``lasercal`` package is used as it is.
    """
    with tempfile.TemporaryDirectory() as tmp:
        code = Path(rev)
        if not (code / "lasercal" / "__init__.py").is_file():
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "lasercal"],
                                     check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
            code = Path(tmp)
        out = Path(tmp) / "before.json"
        subprocess.run([sys.executable, str(script), *script_args, "--json", str(out)],
                       check=True, env={**os.environ, "PYTHONPATH": str(code)})
        return json.loads(out.read_text())


def print_comparison(before, after):
    """Before and after per run, the speed-up, and the issue's targets met or not."""
    key = {(r["world"], r["sensor"], r["planner"]): r for r in before}
    print("\nbefore -> after, CPU ms per frame (x real time at 30 Hz); target: BARN worlds, "
          "pipeline <= 3.33 ms, truth <= 0.33 ms")
    for r in after:
        b = key.get((r["world"], r["sensor"], r["planner"]))
        if b is None:
            continue
        t = TARGET_MS[r["sensor"]]
        met = ("met" if r["cpu_ms"] <= t else "not met") if r["world"].startswith("barn") else ""
        print(f"{r['world']:8s} {r['sensor']:8s} {r['planner']:7s} {b['cpu_ms']:8.2f} "
              f"({1e3 / RATE_HZ / b['cpu_ms']:5.2f}x) -> {r['cpu_ms']:7.2f} "
              f"({1e3 / RATE_HZ / r['cpu_ms']:5.1f}x)  {b['cpu_ms'] / r['cpu_ms']:5.1f} times "
              f"faster  {met}  [{b['outcome']} / {r['outcome']}]")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default=None,
                    help="comma-separated: fig11, barnN (default: fig11 and ten BARN worlds)")
    ap.add_argument("--planners", default="table1")
    ap.add_argument("--sensors", default="pipeline,truth")
    ap.add_argument("--time-limit", type=float, default=None,
                    help="simulated seconds per run (default 10, --quick 3)")
    ap.add_argument("--quick", action="store_true", help="Fig. 11 and BARN 35, 3 s each")
    ap.add_argument("--before", metavar="REV_OR_DIR",
                    help="also run the code of a git revision or a folder, and compare")
    ap.add_argument("--floor", action="store_true",
                    help="also each run's frame with its render or ray cast free (played back)")
    ap.add_argument("--json", type=Path, help="write the runs as JSON (no table)")
    args = ap.parse_args()
    if args.worlds is None:
        args.worlds = "fig11,barn35" if args.quick else ",".join(
            ["fig11", *(f"barn{n}" for n in BARN_WORLDS)])
    if args.time_limit is None:
        args.time_limit = 3.0 if args.quick else 10.0
    before = run_before(args.before, args) if args.before else None
    if not args.json:
        print_header("this code", args.time_limit)
    after = run_all(args)
    if args.json:
        args.json.write_text(json.dumps(after))
        return
    if args.floor:
        print_floors(after)
    if before is not None:
        print_header(f"before ({args.before})", args.time_limit)
        for r in before:
            print_row(r)
        print_comparison(before, after)


if __name__ == "__main__":
    main()
