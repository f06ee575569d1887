"""Renderer speed (frames/s, quality and fast mode) and a comparison of its look with real images.

    python benchmarks/bench_render.py                 # speed table
    python benchmarks/bench_render.py --compare-real  # also measure ../shared/data and renders
    python benchmarks/bench_render.py --json out.json

Speed is CPU time on one core (OpenCV and BLAS limited to one thread), reported as the median
and the best of the timed frames: on a shared machine the best frame is the fairer figure of
what the code costs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lasercal.camera import Camera  # noqa: E402
from lasercal.sim.datasets import random_board_poses  # noqa: E402
from lasercal.frames import Mount, T_world_robot  # noqa: E402
from lasercal.sim.render import Renderer  # noqa: E402
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser  # noqa: E402
from lasercal.scene import Box, Checkerboard, Cylinder, Wall, World  # noqa: E402

DATA = ROOT.parent / "shared" / "data"


def sim_world() -> World:
    """Floor, three cylinders, two boxes and a wall: the closed-loop simulation's kind of scene."""
    return World(
        boxes=(Box((2.0, 0.6), (0.4, 0.3, 0.5), 0.4), Box((3.0, -0.5), (0.3, 0.3, 0.3), 0.0)),
        cylinders=(Cylinder((1.5, -0.3), 0.15, 0.6), Cylinder((2.5, 0.1), 0.2, 0.4),
                   Cylinder((3.5, 0.8), 0.1, 0.8)),
        walls=(Wall((4.5, -3.0), (4.5, 3.0), 1.0),))


def _time_frames(fn, n: int) -> list[float]:
    fn(0)  # warm-up (ray cache)
    out = []
    for i in range(n):
        c0 = time.process_time()
        fn(i + 1)
        out.append(time.process_time() - c0)
    return out


def bench_speed(n_fast: int, n_quality: int) -> list[dict]:
    cv2.setNumThreads(1)
    cam = Camera.ideal(640, 480, f=600.0, dist=[-0.2, 0.05, 0, 0, 0])
    laser, world, mount = paper_laser(), sim_world(), Mount(height_m=0.25)

    def pose(i: int) -> np.ndarray:  # the robot drives forward and turns a little
        return T_world_robot(0.02 * i, 0.005 * i, 0.01 * np.sin(0.3 * i)) @ mount.T_robot_cam

    rows = []
    fast = Renderer(cam, config=DEFAULT_RENDER.fast())
    for truth in (True, False):
        t = _time_frames(lambda i, tr=truth: fast.world_view(laser, world, pose(i), rng=i,
                                                              stripe_truth=tr), n_fast)
        rows.append({"case": f"world VGA fast{'' if truth else ' (no stripe truth)'}",
                     "frames": n_fast, "median_ms": 1e3 * float(np.median(t)),
                     "best_ms": 1e3 * min(t)})
    quality = Renderer(cam)
    t = _time_frames(lambda i: quality.world_view(laser, world, pose(i), rng=i), n_quality)
    rows.append({"case": "world VGA quality", "frames": n_quality,
                 "median_ms": 1e3 * float(np.median(t)), "best_ms": 1e3 * min(t)})
    board = Checkerboard()
    poses = random_board_poses(cam, board, n_quality + 1, rng=0)
    t = _time_frames(lambda i: quality.board_view(laser, board, poses[i], rng=i), n_quality)
    rows.append({"case": "board VGA quality (laser on)", "frames": n_quality,
                 "median_ms": 1e3 * float(np.median(t)), "best_ms": 1e3 * min(t)})
    for r in rows:
        r["fps_median"] = 1e3 / r["median_ms"]
        r["fps_best"] = 1e3 / r["best_ms"]
    return rows


# ---- look: the same measurements on real and rendered laser off/on pairs ----------------------


def stripe_stats(on: np.ndarray, off: np.ndarray) -> dict:
    """Stripe width, levels and noise of an RGB laser-on / laser-off pair (uint8)."""
    on_f, off_f = on.astype(float), off.astype(float)
    diff = on_f[..., 0] - off_f[..., 0]
    vertical = np.median(diff.max(axis=1)) > np.median(diff.max(axis=0))
    d = diff.T if vertical else diff
    on_r = on_f[..., 0].T if vertical else on_f[..., 0]
    peak_i, peak = np.argmax(d, axis=0), d.max(axis=0)
    good = np.flatnonzero(peak > 40)
    widths, core = [], []
    for c in good:
        above = d[:, c] >= peak[c] / 2
        lo = hi = peak_i[c]
        while lo > 0 and above[lo - 1]:
            lo -= 1
        while hi < len(above) - 1 and above[hi + 1]:
            hi += 1
        widths.append(hi - lo + 1)
        core.append(on_r[peak_i[c], c])
    gray = off_f.mean(axis=2).astype(np.float32)
    smooth = cv2.GaussianBlur(gray, (0, 0), 2.0)
    lap = np.abs(cv2.Laplacian(smooth, cv2.CV_32F))
    flat = lap < np.percentile(lap, 30)
    hp = (gray - smooth)[flat]
    return {"orientation": "vertical" if vertical else "horizontal", "scanlines": int(good.size),
            "fwhm_px": float(np.median(widths)) if widths else float("nan"),
            "core_r": float(np.median(core)) if core else float("nan"),
            "core_saturated": float(np.mean(np.array(core) >= 250)) if core else float("nan"),
            "peak_on_minus_off": float(np.median(peak[good])) if good.size else float("nan"),
            "background": float(np.median(gray)),
            "noise_flat_dn": float(1.4826 * np.median(np.abs(hp - np.median(hp))))}


def compare_real() -> list[dict]:
    rows = []
    pairs = [(DATA / f"laser_range_finder/sample{i}-b.jpg",
              DATA / f"laser_range_finder/sample{i}-a.jpg") for i in range(1, 11)]
    pairs.append((DATA / "horus_laser/laser.png", DATA / "horus_laser/laser_background.png"))
    for on_p, off_p in pairs:
        if not on_p.exists():
            continue
        on, off = (cv2.imread(str(p))[..., ::-1] for p in (on_p, off_p))
        scale = 640 / max(on.shape[:2])  # widths quoted at the VGA scale too
        st = stripe_stats(on, off)
        rows.append({"image": f"{on_p.parent.name}/{on_p.name}", "size": f"{on.shape[1]}x"
                     f"{on.shape[0]}", "fwhm_px_vga": st["fwhm_px"] * scale, **st})
    cam = Camera.ideal(640, 480, f=600.0)
    renderer = Renderer(cam)
    T = Mount(height_m=0.25).T_robot_cam
    for dist, alb in ((0.6, 0.6), (1.0, 0.6), (1.5, 0.35)):
        world = World(walls=(Wall((dist, -3.0), (dist, 3.0), 2.0, alb),))
        on = renderer.world_view(paper_laser(), world, T, rng=1).image
        off = renderer.world_view(paper_laser().off(), world, T, rng=2).image
        st = stripe_stats(on, off)
        rows.append({"image": f"render: wall at {dist} m, albedo {alb}", "size": "640x480",
                     "fwhm_px_vga": st["fwhm_px"], **st})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast-frames", type=int, default=60)
    ap.add_argument("--quality-frames", type=int, default=3)
    ap.add_argument("--compare-real", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    out: dict = {"speed": bench_speed(args.fast_frames, args.quality_frames)}
    print(f"{'case':38s} {'frames':>6s} {'median ms':>10s} {'best ms':>8s} {'fps med':>8s} "
          f"{'fps best':>8s}")
    for r in out["speed"]:
        print(f"{r['case']:38s} {r['frames']:6d} {r['median_ms']:10.1f} {r['best_ms']:8.1f} "
              f"{r['fps_median']:8.1f} {r['fps_best']:8.1f}")
    if args.compare_real:
        out["look"] = compare_real()
        print(f"\n{'image':40s} {'fwhm px':>7s} {'@VGA':>5s} {'core R':>6s} {'sat':>5s} "
              f"{'on-off':>6s} {'bg':>5s} {'noise':>5s}")
        for r in out["look"]:
            print(f"{r['image']:40s} {r['fwhm_px']:7.1f} {r['fwhm_px_vga']:5.1f} "
                  f"{r['core_r']:6.0f} {r['core_saturated']:5.2f} {r['peak_on_minus_off']:6.0f} "
                  f"{r['background']:5.0f} {r['noise_flat_dn']:5.2f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
