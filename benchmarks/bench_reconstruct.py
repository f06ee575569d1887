"""Accuracy and speed of stripe -> 3-D points -> local map on rendered obstacle scenes.

usage: python benchmarks/bench_reconstruct.py [--scenes N] [--speed-frames N] [--plot PNG]
                                              [--json OUT.json] [--no-hd]

Accuracy (issue 4): the paper-like rig (VGA, f = 600 px, d = 6 cm, alpha = 5 deg, camera 0.25 m
above the floor), obstacle scenes within 2 m, the true rig, renderer defaults (quality mode)
with speckle off and with the default speckle. Per configuration: median and 95th percentile of
|z - z_true| / z_true, per range bin the RMS depth error against the theory z^2 sigma_v / (f d)
with sigma_v the measured stripe-centre error in that bin, the share of stripe-visible columns
that get a point, and RMS(error / sigma_z) (is the reported sigma_z honest?). The renderer's
sensor has what lasercal's camera model lacks on purpose (a radial ripple, optionally a sensor
tilt): the "sensor undone" lines first map the detected pixels back through the renderer's own
projection (public ``Renderer.project``, two fixed-point steps), to separate that model error
from the rest.

Speed: frames per second of detection + triangulation + local map on VGA frames already in
memory, one thread (cv2.setNumThreads(1), BLAS threads 1), for the default, fast and paper
presets and the straightforward numpy version (numpy stripe engine, exact triangulate() and
frame_map() per call), and on 1280x720 frames. Every figure searches only the image rectangle
where the sheet can appear (``plane_region``, as ``FramePipeline`` does), except
``fast_whole_frame``, the fast preset on the whole frame.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from lasercal.camera import Camera  # noqa: E402
from lasercal.frames import Mount, T_world_robot  # noqa: E402
from lasercal.laser_plane import LaserPlane  # noqa: E402
from lasercal.sensing.localmap import frame_map  # noqa: E402
from lasercal.sensing.pipeline import FramePipeline  # noqa: E402
from lasercal.sim.render import Renderer  # noqa: E402
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser  # noqa: E402
from lasercal.rig import Rig  # noqa: E402
from lasercal.scene import Box, Cylinder, Wall, World  # noqa: E402
from lasercal.sensing.stripe import StripeConfig, detect_stripe  # noqa: E402
from lasercal.sensing.triangulate import plane_region, triangulate  # noqa: E402

F, D, TILT_DEG, H = 600.0, 0.06, 5.0, 0.25
BINS = ((0.3, 0.5), (0.5, 1.0), (1.0, 2.0))


def paper_rig(width: int = 640, height: int = 480, f: float = F) -> Rig:
    return Rig(camera=Camera.ideal(width, height, f),
               laser=LaserPlane.from_tilt_baseline(np.deg2rad(TILT_DEG), D),
               mount=Mount(height_m=H))


def scenes() -> list[tuple[World, tuple[float, float, float]]]:
    """Obstacle scenes within 2 m (robot pose in the world for each)."""
    return [
        (World(boxes=(Box(center=(0.40, 0.10), size=(0.10, 0.25, 0.3), yaw=0.0, albedo=0.7),),
               cylinders=(Cylinder(center=(0.75, -0.25), radius=0.08, height=0.5, albedo=0.6),),
               walls=(Wall(start=(1.6, -2.0), end=(1.6, 2.0), height=0.5, albedo=0.5),)),
         (0.0, 0.0, 0.0)),
        (World(boxes=(Box(center=(0.55, -0.2), size=(0.2, 0.3, 0.3), yaw=0.4, albedo=0.8),
                      Box(center=(1.1, 0.35), size=(0.3, 0.5, 0.4), yaw=-0.2, albedo=0.5)),
               walls=(Wall(start=(1.9, -2.0), end=(1.7, 2.0), height=0.5, albedo=0.6),)),
         (0.0, 0.0, 0.0)),
        (World(cylinders=(Cylinder(center=(0.36, -0.05), radius=0.05, height=0.4, albedo=0.7),
                          Cylinder(center=(0.9, 0.3), radius=0.12, height=0.6, albedo=0.4),
                          Cylinder(center=(1.4, -0.4), radius=0.15, height=0.6, albedo=0.6)),
               walls=(Wall(start=(1.95, -2.0), end=(1.95, 2.0), height=0.5, albedo=0.35),)),
         (0.0, 0.0, 0.0)),
        (World(boxes=(Box(center=(1.3, 0.1), size=(0.2, 0.6, 0.4), yaw=0.6, albedo=0.6),),
               walls=(Wall(start=(0.5, 1.0), end=(1.8, -0.6), height=0.5, albedo=0.5),
                      Wall(start=(0.3, -0.5), end=(0.6, -0.9), height=0.5, albedo=0.7))),
         (0.2, 0.1, 0.1)),
    ]


def _match(det_uv: np.ndarray, true_uv: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Pair each detection with the nearest true centre of its column (within 2 px)."""
    col_t = np.rint(true_uv[:, axis]).astype(int)
    order = np.argsort(col_t, kind="stable")
    col_s = col_t[order]
    pairs_d, pairs_t = [], []
    other = 1 - axis
    for i, c in enumerate(np.rint(det_uv[:, axis]).astype(int)):
        lo, hi = np.searchsorted(col_s, c), np.searchsorted(col_s, c, side="right")
        if lo == hi:
            continue
        cand = order[lo:hi]
        j = cand[np.argmin(np.abs(true_uv[cand, other] - det_uv[i, other]))]
        if abs(true_uv[j, other] - det_uv[i, other]) < 2.0:
            pairs_d.append(i)
            pairs_t.append(j)
    return np.array(pairs_d, dtype=int), np.array(pairs_t, dtype=int)


def _visible_columns(view) -> np.ndarray:
    """Columns whose true stripe centre is lit (the renderer's ``lit`` truth within 1 px).

    ``stripe_uv_true`` also holds crossings too dim to see (the floor 2.17 m out meets the sheet
    at 5 deg grazing incidence and receives almost no laser light).
    """
    uv = view.stripe_uv_true
    h, w = view.lit.shape
    u = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
    v = np.rint(uv[:, 1]).astype(int)
    lit = np.zeros(len(uv), dtype=bool)
    for dv in (-1, 0, 1):
        lit |= view.lit[np.clip(v + dv, 0, h - 1), u]
    return np.unique(u[lit])


def render_views(rig: Rig, config, n_scenes: int, seed: int) -> list:
    renderer = Renderer(rig.camera, config=config)
    views = []
    for k, (world, pose) in enumerate(scenes()[:n_scenes]):
        T = T_world_robot(*pose) @ rig.mount.T_robot_cam
        views.append(renderer.world_view(paper_laser(), world, T, rng=seed + k))
    return views


def _sensor_to_model(renderer: Renderer, uv: np.ndarray) -> np.ndarray:
    """Undo the renderer's unmodelled sensor warp: model pixel whose sensor image is ``uv``."""
    cam = renderer.camera
    model = uv.copy()
    for _ in range(2):                               # the warp is sub-pixel and smooth
        sensor, ok = renderer.project(cam.rays(model))
        model[ok] -= sensor[ok] - uv[ok]
    return model


def accuracy(rig: Rig, views: list, config, *, true_sensor: bool,
             preset: str = "default") -> dict:
    pipe = FramePipeline(rig, preset=preset)
    renderer = Renderer(rig.camera, config=config) if true_sensor else None
    z_t, err, sig, dv, n_vis, n_got, per_scene = [], [], [], [], 0, 0, []
    for view in views:
        det = detect_stripe(view.image, config=pipe.stripe_config, region=pipe.region)
        uv = det.uv
        if renderer is not None and len(uv):
            uv = _sensor_to_model(renderer, uv)
        tri = pipe.triangulator(uv, sigma_px=det.sigma_px, orientation=det.orientation)
        i_d, i_t = _match(det.uv, view.stripe_uv_true)
        ok = tri.valid[i_d]
        i_d, i_t = i_d[ok], i_t[ok]
        z_t.append(view.stripe_p_cam_true[i_t, 2])
        err.append(tri.p_cam[i_d, 2] - view.stripe_p_cam_true[i_t, 2])
        sig.append(tri.sigma_z[i_d])
        dv.append(det.uv[i_d, 1] - view.stripe_uv_true[i_t, 1])
        vis_cols = _visible_columns(view)
        got_cols = np.unique(np.rint(det.uv[tri.valid, 0]).astype(int))
        n_vis += vis_cols.size
        n_got += np.intersect1d(vis_cols, got_cols).size
        per_scene.append(100.0 * np.intersect1d(vis_cols, got_cols).size / max(vis_cols.size, 1))
    z_t, err, sig, dv = (np.concatenate(a) for a in (z_t, err, sig, dv))
    within = z_t <= 2.0
    rel = np.abs(err[within]) / z_t[within]
    out = {"n_points": int(within.sum()), "median_rel_pct": 100 * float(np.median(rel)),
           "p95_rel_pct": 100 * float(np.percentile(rel, 95)),
           "coverage_pct": 100.0 * n_got / max(n_vis, 1), "coverage_per_scene_pct": per_scene,
           "rms_err_over_sigma": float(np.sqrt(np.mean((err[within] / sig[within]) ** 2))),
           "bins": []}
    for lo, hi in BINS:
        m = (z_t >= lo) & (z_t < hi)
        if not m.any():
            out["bins"].append({"range_m": [lo, hi], "n": 0})
            continue
        sigma_v = float(np.sqrt(np.mean(dv[m] ** 2)))
        theory = np.sqrt(np.mean((z_t[m] ** 2 * sigma_v / (F * D)) ** 2))
        rms = float(np.sqrt(np.mean(err[m] ** 2)))
        # the same theory with each point's own measured centre error instead of one sigma_v
        # per bin (sigma_v grows with range inside a bin, and z^2 weights the far end)
        per_point = float(np.sqrt(np.mean((z_t[m] ** 2 * dv[m] / (F * D)) ** 2)))
        out["bins"].append({"range_m": [lo, hi], "n": int(m.sum()), "sigma_v_px": sigma_v,
                            "rms_mm": 1e3 * rms, "theory_mm": 1e3 * float(theory),
                            "ratio": rms / float(theory), "ratio_per_point": rms / per_point,
                            "rms_err_over_sigma": float(np.sqrt(np.mean((err[m] / sig[m]) ** 2)))})
    out["_arrays"] = (z_t, err, dv)
    return out


def _fps(fn, frames: list, min_time: float = 1.0, repeats: int = 5) -> float:
    """Frames per second of one thread, from process CPU time: the best of ``repeats`` passes.

    CPU time (``time.process_time``) and the best pass, not wall time and the mean: the machine
    is shared, and other processes only ever slow a pass down (descheduling shows in wall
    time, not in CPU time). Single-threaded work, so CPU time is the compute time.
    """
    fn(frames[0])                                   # warm up (lazy tables, caches)
    best = np.inf
    for _ in range(repeats):
        n, t0 = 0, time.process_time()
        while True:
            for fr in frames:
                fn(fr)
            n += len(frames)
            dt = time.process_time() - t0
            if dt >= min_time / repeats:
                break
        best = min(best, dt / n)
    return 1.0 / best


def speed(rig: Rig, images: list, *, min_time: float) -> dict:
    res = {}
    for preset in ("default", "fast", "paper"):
        pipe = FramePipeline(rig, preset=preset)
        res[preset] = _fps(lambda im, p=pipe: p(im), images, min_time)
    # the same without the crop to where the sheet can appear (plane_region): the whole frame
    pipe = FramePipeline(rig, preset="fast", crop_to_plane=False)
    res["fast_whole_frame"] = _fps(lambda im, p=pipe: p(im), images, min_time)
    np_cfg = replace(StripeConfig.preset("default"), engine="numpy")
    region = plane_region(rig)  # the same search area as the presets: a ratio of implementations

    def straightforward(im):
        det = detect_stripe(im, config=np_cfg, region=region)
        tri = triangulate(det.uv, rig, sigma_px=det.sigma_px, orientation=det.orientation)
        return frame_map(tri, det.uv, rig)

    res["numpy"] = _fps(straightforward, images, min_time)
    # my part alone: triangulation + local map per frame, on the fast preset's detections
    pipe = FramePipeline(rig, preset="fast")
    dets = [detect_stripe(im, config=pipe.stripe_config) for im in images]
    mapper = pipe.mapper("horizontal")

    def tri_map(det):
        return mapper(pipe.triangulator(det.uv, sigma_px=det.sigma_px,
                                        orientation=det.orientation))

    res["tri_map_us"] = 1e6 / _fps(tri_map, dets, min_time)
    # decoding, timed separately: PNG and JPEG (quality 95) from memory, BGR -> RGB as load_image
    for ext, params in ((".png", []), (".jpg", [cv2.IMWRITE_JPEG_QUALITY, 95])):
        bufs = [cv2.imencode(ext, im[:, :, ::-1], params)[1] for im in images]
        res[f"decode{ext}_fps"] = _fps(
            lambda b: np.ascontiguousarray(cv2.imdecode(b, cv2.IMREAD_COLOR)[:, :, ::-1]),
            bufs, min_time)
    return res


def _plot(path: str, results: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from lasercal.plots.localmap import plot_error_vs_range

    fig = Figure(figsize=(5.5 * len(results), 4.5), dpi=100)
    axes = fig.subplots(1, len(results))
    for ax, (name, r) in zip(np.atleast_1d(axes), results.items(), strict=True):
        z_t, err, dv = r["_arrays"]
        sv = np.full_like(z_t, np.nan)
        for b, (lo, hi) in zip(r["bins"], BINS, strict=True):
            if b["n"]:
                sv[(z_t >= lo) & (z_t < hi)] = b["sigma_v_px"]
        theory = z_t**2 * sv / (F * D)
        plot_error_vs_range(ax, z_t, err, theory=theory, label=name)
        ax.set_title(name)
    fig.tight_layout()
    fig.savefig(path)


def _print_accuracy(name: str, r: dict) -> None:
    print(f"\n== accuracy: {name}  ({r['n_points']} points within 2 m)")
    print(f"  median |dz|/z   {r['median_rel_pct']:.3f} %   (target <= 0.15 %)")
    print(f"  95th pct        {r['p95_rel_pct']:.3f} %   (target <= 0.5 %)")
    print(f"  coverage        {r['coverage_pct']:.2f} % of stripe-visible columns (target >= 97)"
          f"; per scene {', '.join(f'{c:.1f}' for c in r['coverage_per_scene_pct'])}")
    print(f"  RMS(err/sigma)  {r['rms_err_over_sigma']:.2f}   (target 0.7-1.5)")
    print("  bin (m)    n    sigma_v px  RMS mm  theory mm  ratio (<= 1.3)  per-point ratio  "
          "RMS(err/sigma)")
    for b in r["bins"]:
        if b["n"] == 0:
            print(f"  {b['range_m']}  no points")
            continue
        lo, hi = b["range_m"]
        print(f"  {lo:.1f}-{hi:.1f}  {b['n']:5d}  {b['sigma_v_px']:.3f}      {b['rms_mm']:6.2f}  "
              f"{b['theory_mm']:6.2f}     {b['ratio']:.2f}            {b['ratio_per_point']:.2f}"
              f"             {b['rms_err_over_sigma']:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=4, help="obstacle scenes (at most 4)")
    ap.add_argument("--speed-time", type=float, default=1.5, help="seconds per speed figure")
    ap.add_argument("--plot", default=None, help="write the error-vs-range PNG here")
    ap.add_argument("--json", default=None, help="write the figures as JSON here")
    ap.add_argument("--no-hd", action="store_true", help="skip the 1280x720 speed run")
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    rig = paper_rig()
    results, views_all = {}, {}
    for name, cfg in (("speckle off", replace(DEFAULT_RENDER, speckle_contrast=0.0)),
                      ("default speckle", DEFAULT_RENDER)):
        t0 = time.perf_counter()
        views = render_views(rig, cfg, args.scenes, args.seed)
        views_all[name] = views
        print(f"rendered {len(views)} VGA views ({name}) in {time.perf_counter() - t0:.1f} s")
        results[name] = accuracy(rig, views, cfg, true_sensor=False)
        results[name + ", sensor undone"] = accuracy(rig, views, cfg, true_sensor=True)
        results[name + ", fast preset"] = accuracy(rig, views, cfg, true_sensor=False,
                                                   preset="fast")
    for name, r in results.items():
        _print_accuracy(name, r)
    images = [v.image for v in views_all["speckle off"] + views_all["default speckle"]]
    sp = speed(rig, images, min_time=args.speed_time)
    print("\n== speed, VGA, 1 thread, CPU time, best of 5 (detection + triangulation + local map)")
    for k in ("default", "fast", "paper", "numpy", "fast_whole_frame"):
        print(f"  {k:16s} {sp[k]:8.0f} frames/s   ({sp[k] / sp['default']:.2f} x default)")
    print(f"  triangulation + local map alone: {sp['tri_map_us']:.0f} us per frame")
    print(f"  decoding alone (not in the figures above): PNG {sp['decode.png_fps']:.0f}, "
          f"JPEG {sp['decode.jpg_fps']:.0f} frames/s")
    out = {"accuracy": {k: {kk: vv for kk, vv in r.items() if kk != "_arrays"}
                        for k, r in results.items()}, "speed_vga": sp}
    if not args.no_hd:
        hd = paper_rig(1280, 720, 1000.0)
        hv = render_views(hd, DEFAULT_RENDER.fast(), 2, args.seed)
        sp_hd = speed(hd, [v.image for v in hv], min_time=args.speed_time)
        print("\n== speed, 1280x720, one thread")
        for k in ("default", "fast", "paper", "numpy", "fast_whole_frame"):
            print(f"  {k:16s} {sp_hd[k]:8.0f} frames/s")
        print(f"  triangulation + local map alone: {sp_hd['tri_map_us']:.0f} us per frame")
        print(f"  decoding alone: PNG {sp_hd['decode.png_fps']:.0f}, "
              f"JPEG {sp_hd['decode.jpg_fps']:.0f} frames/s")
        out["speed_720p"] = sp_hd
    if args.plot:
        _plot(args.plot, {k: results[k] for k in ("speckle off", "speckle off, sensor undone",
                                                  "default speckle")})
        print(f"\nplot: {args.plot}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
