"""Whether a change to the closed loop leaves its trajectories as they were, bit for bit.

Runs :func:`lasercal.sim.loop.simulate` on 36 fixed cases and hashes each run's poses,
odometry, wheel commands, obstacle counts, decisions and reasons:

- the paper's Fig. 11 world and random worlds 0-2 (``lasercal.sim.random_worlds``), 15 s;
- BARN worlds 35, 185 and 275 (``../shared/data/barn_sample``, BARN's start and goal, a
  Jackal-sized robot, as ``bench_loop_profile.py`` imports them), 25 s;
- both sensors and the three planners (random worlds: Table 1 only through the image
  pipeline, the slowest sensor).

::

    python benchmarks/bench_loop_trajectories.py --before HEAD     # this code against HEAD's
    python benchmarks/bench_loop_trajectories.py --json now.json   # the hashes alone

With ``--before REV`` (a git revision, or a folder holding a ``lasercal`` package) the same
cases run on that code in a subprocess; every case that differs is printed and the exit code is
1. A speed-up that keeps every hash is one that changes no trajectory. A run whose poses,
commands, counts and decisions are the same but whose reasons are worded otherwise is listed
apart and does not fail the check. About 3 minutes on one core of this machine, and as long
again with ``--before``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_loop_profile import SHARED_DATA, barn_world, run_other_code  # noqa: E402

from lasercal.io.worldfile import load_world  # noqa: E402
from lasercal.sim import loop  # noqa: E402
from lasercal.sim.random_worlds import random_world  # noqa: E402
from lasercal.sim.worlds import world_path  # noqa: E402

PLANNERS = ("table1", "dwa", "dwa-local")


def worlds():
    """The fixed worlds by name (BARN's only where the shared data is)."""
    out = {"fig11": load_world(world_path("paper_fig11"))}
    out.update({f"rand{i}": random_world(i) for i in range(3)})
    if (SHARED_DATA / "barn_sample").is_dir():
        out.update({f"barn{n}": barn_world(n) for n in (35, 185, 275)})
    return out


def fingerprint(result, *, reasons: bool = True) -> str:
    """A run's hash: every recorded state, command, count and decision, and the reasons' words."""
    h = hashlib.sha256()
    for a in (result.poses, result.odom, result.commands, result.n_obstacles):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update("|".join(result.decisions).encode())
    if reasons:
        h.update("|".join(result.reasons).encode())
    return h.hexdigest()


def run_cases() -> dict[str, dict]:
    """Every case's hash, outcome and steps, with the code this process imports."""
    out = {}
    for name, world in worlds().items():
        for sensor in ("truth", "pipeline"):
            for planner in PLANNERS:
                if sensor == "pipeline" and name.startswith("rand") and planner != "table1":
                    continue
                limit = 25.0 if name.startswith("barn") else 15.0
                cfg = loop.SimConfig(planner=planner, sensor=sensor, frame_scale=0.5,
                                     time_limit_s=limit, rng=0)
                res = loop.simulate(world, config=loop.for_robot(cfg, world.robot))
                out[f"{name}/{sensor}/{planner}"] = {
                    "hash": fingerprint(res), "motion": fingerprint(res, reasons=False),
                    "outcome": res.outcome, "steps": len(res.decisions)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", metavar="REV_OR_DIR",
                    help="also run the code of a git revision or a folder, and compare")
    ap.add_argument("--json", type=Path, help="write the hashes as JSON (no comparison)")
    args = ap.parse_args()
    before = run_other_code(args.before, __file__, []) if args.before else None
    now = run_cases()
    if args.json:
        args.json.write_text(json.dumps(now, indent=1))
        return 0
    if before is None:
        for key, r in now.items():
            print(f"{key:28s} {r['outcome']:10s} {r['steps']:5d} {r['hash'][:16]}")
        return 0
    differ = [k for k in now if before.get(k, {}).get("motion") != now[k]["motion"]]
    worded = [k for k in now if k not in differ and before[k]["hash"] != now[k]["hash"]]
    for key in differ:
        b = before.get(key, {})
        print(f"differs: {key}: {b.get('outcome')} in {b.get('steps')} steps before, "
              f"{now[key]['outcome']} in {now[key]['steps']} now")
    for key in worded:
        print(f"same motion, other reasons' words: {key}")
    print(f"{len(now) - len(differ) - len(worded)} of {len(now)} runs identical to "
          f"{args.before}'s, {len(worded)} more in all but the reasons' words")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
