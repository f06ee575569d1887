"""Stripe detection: accuracy on rendered truth, speed, and the real images in ../shared/data.

    python benchmarks/bench_stripe.py                 # all three parts, a table each
    python benchmarks/bench_stripe.py --scenes 2 --json /tmp/stripe.json
    python benchmarks/bench_stripe.py --parts speed

Accuracy: random obstacle scenes within 2 m seen by the paper's rig (VGA, f = 600 px, baseline
6 cm, tilt 5 deg, camera 25 cm above the floor), rendered in quality mode at the renderer's
defaults with speckle off and with the default speckle. Each detected centre is compared with
the nearest true centre of its column (``RenderedView.stripe_uv_true``); RMS over the points
within 2 px, the fraction beyond 2 px, RMS(error / sigma_px) and the fraction of true columns
found.

Speed: frames per second of :func:`detect_stripe` on frames already in memory, one thread
(``cv2.setNumThreads(1)``), best of several repeats (the machine is shared), VGA and 1280x720;
decoding (``load_image`` of a PNG and a JPEG) timed separately.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from lasercal.camera import Camera
from lasercal.frames import Mount, T_world_robot
from lasercal.sensing.images import load_image, pair_twins
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser
from lasercal.scene import Box, Cylinder, Wall, World
from lasercal.sensing.stripe import StripeConfig, StripeDetection, detect_stripe

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
PRESETS = {
    "default": StripeConfig.preset("default"),
    "fast": StripeConfig.preset("fast"),
    "paper": StripeConfig.preset("paper"),
    "steger": StripeConfig.preset("steger"),
    "numpy": replace(StripeConfig.preset("default"), engine="numpy"),
}


def random_world(rng: np.random.Generator) -> World:
    """Two to four boxes and cylinders 0.35-1.8 m ahead, a wall at 1.6-2.0 m."""
    boxes, cyls = [], []
    for _ in range(int(rng.integers(1, 3))):
        boxes.append(Box((float(rng.uniform(0.4, 1.6)), float(rng.uniform(-0.5, 0.5))),
                         (float(rng.uniform(0.1, 0.3)), float(rng.uniform(0.1, 0.4)), 0.5),
                         yaw=float(rng.uniform(-0.6, 0.6)), albedo=float(rng.uniform(0.3, 0.8))))
    for _ in range(int(rng.integers(1, 3))):
        cyls.append(Cylinder((float(rng.uniform(0.35, 1.5)), float(rng.uniform(-0.5, 0.5))),
                             float(rng.uniform(0.04, 0.12)), albedo=float(rng.uniform(0.3, 0.8))))
    x_wall = float(rng.uniform(1.6, 2.0))
    return World(floor_albedo=float(rng.uniform(0.25, 0.5)), boxes=tuple(boxes),
                 cylinders=tuple(cyls), walls=(Wall((x_wall, -3.0), (x_wall, 3.0)),))


def column_errors(det: StripeDetection, truth_uv: np.ndarray) -> np.ndarray:
    """Signed error of each centre to the nearest true centre in its column (inf if none)."""
    tu = np.round(truth_uv[:, 0]).astype(int)
    order = np.argsort(tu, kind="stable")
    tu, tv = tu[order], truth_uv[order, 1]
    lo = np.searchsorted(tu, det.scanline, "left")
    hi = np.searchsorted(tu, det.scanline, "right")
    err = np.full(len(det), np.inf)
    width = int((hi - lo).max()) if len(det) else 0
    for j in range(width):  # columns hold at most a few true crossings: loop over that count
        has = lo + j < hi
        cand = tv[np.minimum(lo + j, tv.size - 1)] - det.centre
        better = has & (np.abs(cand) < np.abs(err))
        err[better] = cand[better]
    return -err  # detected - true


def accuracy(n_scenes: int, seed: int) -> list[dict]:
    cam = Camera.ideal(640, 480, f=600.0)
    laser = paper_laser()
    T = T_world_robot(0.0, 0.0, 0.0) @ Mount(height_m=0.25).T_robot_cam
    rng = np.random.default_rng(seed)
    worlds = [random_world(rng) for _ in range(n_scenes)]
    rows = []
    for speckle in (0.0, DEFAULT_RENDER.speckle_contrast):
        renderer = Renderer(cam, config=replace(DEFAULT_RENDER, speckle_contrast=speckle))
        errs: dict[str, list] = {k: [] for k in ("default", "fast", "steger")}
        zs: dict[str, list] = {k: [] for k in errs}
        found = {k: 0 for k in errs}
        n_true = 0
        for i, world in enumerate(worlds):
            view = renderer.world_view(laser, world, T, rng=seed + i)
            n_true += np.unique(np.round(view.stripe_uv_true[:, 0])).size
            for name in errs:
                det = detect_stripe(view.image, config=PRESETS[name])
                e = column_errors(det, view.stripe_uv_true)
                errs[name].append(e)
                zs[name].append(e / det.sigma_px)
                found[name] += len(det)
        for name in errs:
            e, z = np.concatenate(errs[name]), np.concatenate(zs[name])
            good = np.abs(e) <= 2.0
            rows.append(dict(preset=name, speckle=speckle, points=int(e.size),
                             rms_px=float(np.sqrt(np.mean(e[good] ** 2))),
                             bias_px=float(np.mean(e[good])),
                             outliers_2px=float(np.mean(~good)),
                             rms_z=float(np.sqrt(np.mean(z[good] ** 2))),
                             coverage=found[name] / max(n_true, 1)))
    return rows


def _fps(fn, image: np.ndarray, budget_s: float = 0.6, repeats: int = 5) -> tuple[float, float]:
    """Frames per second, best of ``repeats``: by wall clock and by this process's CPU time.

    On a shared machine the wall clock also counts time waiting for a core; the CPU time is
    what one frame costs this process (both are one thread).
    """
    fn(image)
    t0 = time.perf_counter()
    fn(image)
    n = max(1, int(budget_s / repeats / max(time.perf_counter() - t0, 1e-5)))
    wall = cpu = np.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            fn(image)
        wall = min(wall, (time.perf_counter() - t0) / n)
        cpu = min(cpu, (time.process_time() - c0) / n)
    return 1.0 / wall, 1.0 / max(cpu, 1e-9)


def speed() -> list[dict]:
    cv2.setNumThreads(1)
    laser = paper_laser()
    T = T_world_robot(0.0, 0.0, 0.0) @ Mount(height_m=0.25).T_robot_cam
    world = random_world(np.random.default_rng(3))
    rows = []
    for w, h, f in ((640, 480, 600.0), (1280, 720, 1200.0)):
        cam = Camera.ideal(w, h, f=f)
        image = Renderer(cam, config=DEFAULT_RENDER.fast()).world_view(laser, world, T,
                                                                      rng=1).image
        fps = {name: _fps(lambda im, c=cfg: detect_stripe(im, config=c), image)
               for name, cfg in PRESETS.items()}
        with tempfile.TemporaryDirectory() as tmp:
            bgr = image[:, :, ::-1]
            for ext in (".png", ".jpg"):
                path = Path(tmp) / f"frame{ext}"
                cv2.imwrite(str(path), bgr)
                fps[f"decode{ext}"] = _fps(lambda _im, p=path: load_image(p), image)
        for clock, j in (("wall", 0), ("cpu", 1)):
            row = {"size": f"{w}x{h}", "clock": clock}
            row.update({f"fps_{k}": v[j] for k, v in fps.items()})
            for name in ("default", "fast", "paper"):
                row[f"{name}/numpy"] = fps[name][j] / fps["numpy"][j]
            rows.append(row)
    return rows


def real_images() -> dict:
    out: dict = {}
    horus = DATA / "horus_laser"
    if (horus / "laser.png").exists():
        on, off = load_image(horus / "laser.png"), load_image(horus / "laser_background.png")
        alone = detect_stripe(on)
        twin = detect_stripe(on, off=off)
        paper = detect_stripe(on, config=PRESETS["paper"])
        _, ia, ib = np.intersect1d(alone.scanline, twin.scanline, return_indices=True)
        agree = float(np.mean(np.abs(alone.centre[ia] - twin.centre[ib]) <= 1.0))
        out["horus"] = dict(rows=on.shape[0], orientation=[alone.orientation, twin.orientation],
                            rows_found_alone=len(alone), rows_found_twin=len(twin),
                            rows_both=int(ia.size), agree_1px=agree,
                            rows_found_paper=len(paper), paper_lines=len(paper.lines))
    lrf = DATA / "laser_range_finder"
    if lrf.exists():
        pairs = pair_twins(sorted(lrf.glob("*.jpg")), on="-b", off="-a")
        per = []
        for p_on, p_off in pairs.pairs:
            on, off = load_image(p_on), load_image(p_off)
            rec = {"image": p_on.name}
            for label, kw in (("twin", {"off": off}), ("alone", {})):
                det = detect_stripe(on, config=replace(PRESETS["default"],
                                                       orientation="horizontal"), **kw)
                rec[f"cols_{label}"] = len(det)
                rec[f"smooth_{label}_px"] = _smoothness(det, on.shape[1])
                rec[f"profile_sigma_{label}_px"] = det.profile_sigma_px
            auto = detect_stripe(on, off=off)
            rec["auto_orientation_twin"] = auto.orientation
            rec["cols_paper"] = len(detect_stripe(on, config=PRESETS["paper"]))
            per.append(rec)
        out["laser_range_finder"] = per
    return out


def _smoothness(det: StripeDetection, width: int) -> float:
    """Median |second difference| of the row profile over columns found with both neighbours."""
    v = np.full(width, np.nan)
    v[det.scanline] = det.centre
    d2 = np.abs(v[2:] - 2 * v[1:-1] + v[:-2])
    return float(np.nanmedian(d2)) if np.isfinite(d2).any() else float("nan")


def _table(rows: list[dict]) -> str:
    keys = list(rows[0])
    fmt = [lambda x: f"{x:.4g}" if isinstance(x, float) else str(x)] * len(keys)
    cells = [[f(r[k]) for f, k in zip(fmt, keys, strict=True)] for r in rows]
    widths = [max(len(k), *(len(c[i]) for c in cells)) for i, k in enumerate(keys)]
    lines = ["  ".join(k.rjust(w) for k, w in zip(keys, widths, strict=True))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(cell, widths, strict=True)) for cell in cells]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=4, help="rendered scenes per speckle setting")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--parts", default="accuracy,speed,real")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args()
    parts = set(args.parts.split(","))
    result: dict = {}
    if "accuracy" in parts:
        result["accuracy"] = accuracy(args.scenes, args.seed)
        print("== accuracy on rendered truth (points within 2 px for rms) ==")
        print(_table(result["accuracy"]))
    if "speed" in parts:
        result["speed"] = speed()
        print("== frames/s, one thread, frames in memory (decode timed separately) ==")
        print(_table(result["speed"]))
    if "real" in parts:
        result["real"] = real_images()
        if "horus" in result["real"]:
            print("== horus_laser/laser.png (vertical stripe) ==")
            print(_table([result["real"]["horus"]]))
        if "laser_range_finder" in result["real"]:
            print("== laser_range_finder pairs (-b on, -a off), horizontal ==")
            print(_table(result["real"]["laser_range_finder"]))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
