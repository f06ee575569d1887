"""Laser-plane calibration against the renderer's truth (issue 5's accuracy targets).

For each seed: 8 board poses at 0.35-0.75 m (``stripe_board_poses``), each rendered laser on and
laser off at ``DEFAULT_RENDER``, calibrated with ``calibrate_laser`` and (a) the true intrinsics,
(b) with ``--e2e`` intrinsics fitted from 12 more rendered board views plus the 8 laser-off views.
Reports the normal's angle error, the offset error, alpha/d/roll errors, the reported sigmas and
RMS(error / sigma) over seeds, the leave-one-out miss, and (e2e) the depth error of points on the
true sheet at 0.5, 1 and 2 m triangulated with the estimated rig.

    python benchmarks/bench_laser.py                      # 10 seeds, true intrinsics
    python benchmarks/bench_laser.py --e2e --json out.json
    python benchmarks/bench_laser.py --case roll --seeds 5    # alpha0 | roll | single | green
    python benchmarks/bench_laser.py --poses 4 8 16 --seeds 6 # how errors shrink with poses
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import replace

import numpy as np

from lasercal.calib.board import detect_board
from lasercal.camera import Camera
from lasercal.errors import LasercalWarning
from lasercal.calib.intrinsics import calibrate_intrinsics
from lasercal.calib.laser import StripeImage, calibrate_laser
from lasercal.calib.stripe_points import stripe_board_poses
from lasercal.laser_plane import LaserPlane
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser
from lasercal.scene import Checkerboard

CASES = {
    "default": {"tilt_deg": 5.0, "baseline_m": 0.06, "roll_deg": 0.0},
    "alpha0": {"tilt_deg": 0.0, "baseline_m": 0.06, "roll_deg": 0.0},
    "roll": {"tilt_deg": 5.0, "baseline_m": 0.06, "roll_deg": 3.0},
    "single": {"tilt_deg": 5.0, "baseline_m": 0.06, "roll_deg": 0.0},
    "green": {"tilt_deg": 5.0, "baseline_m": 0.06, "roll_deg": 0.0},
}


def intrinsics_poses(camera: Camera, board: Checkerboard, n: int, rng: np.random.Generator):
    """Tilted board views spread over the image at 0.4-0.8 m, whole board in view."""
    s = board.square_m
    centre = np.array([(board.cols - 1) * s / 2, (board.rows - 1) * s / 2, 0.0])
    x0, x1, y0, y1 = board.extent_board()
    outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])
    import cv2

    out = []
    while len(out) < n:
        ang = np.deg2rad([rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-20, 20)])
        R = cv2.Rodrigues(ang)[0]
        ray = camera.rays([[rng.uniform(0.2, 0.8) * camera.width,
                            rng.uniform(0.2, 0.8) * camera.height]])[0]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, ray * rng.uniform(0.4, 0.8) - R @ centre
        p = outline @ R.T + T[:3, 3]
        if np.any(p[:, 2] < 0.1):
            continue
        uv = camera.project(p)
        if uv.min() > 5 and uv[:, 0].max() < camera.width - 6 and \
                uv[:, 1].max() < camera.height - 6:
            out.append(T)
    return out


def depth_errors(cam_est: Camera, plane_est: LaserPlane, renderer: Renderer,
                 plane_true: LaserPlane) -> dict[str, float]:
    """RMS relative depth error (%) of points on the true sheet at 0.5, 1, 2 m across the view."""
    out = {}
    n = plane_true.n
    for z in (0.5, 1.0, 2.0):
        x = np.linspace(-0.45, 0.45, 61) * z
        # y on the sheet at depth z: n_x x + n_y y + n_z z = k
        y = (plane_true.k - n[0] * x - n[2] * z) / n[1]
        p = np.column_stack([x, y, np.full_like(x, z)])
        uv, ok = renderer.project(p)
        inside = ok & (uv[:, 0] > 0) & (uv[:, 0] < cam_est.width - 1) & (uv[:, 1] > 0) & (
            uv[:, 1] < cam_est.height - 1)
        q, valid = plane_est.intersect(cam_est.rays(uv[inside]))
        rel = (q[valid, 2] - z) / z
        out[f"depth_rms_pct_{z:g}m"] = float(np.sqrt(np.mean(rel**2)) * 100)
    return out


def run_seed(seed: int, case: str, n_poses: int, e2e: bool) -> dict[str, float]:
    cam = Camera.ideal(640, 480, f=600.0)
    board = Checkerboard()
    rng = np.random.default_rng(seed)
    spec = paper_laser(**CASES[case])
    if case == "green":
        spec = replace(spec, color_rgb=(0.05, 1.0, 0.1))
    renderer = Renderer(cam, config=DEFAULT_RENDER)
    Ts = stripe_board_poses(cam, spec.plane, board, n_poses=n_poses, rng=rng)
    views, offs = [], []
    for i, T in enumerate(Ts):
        on = renderer.board_view(spec, board, T, rng=rng).image
        off = renderer.board_view(spec.off(), board, T, rng=rng).image
        offs.append(off)
        views.append(StripeImage(f"pose{i}", on, None if case == "single" else off))
    out = {"seed": seed}
    cams = {"true": (cam, {})}
    if e2e:
        extra = [renderer.board_view(None, board, T, rng=rng).image
                 for T in intrinsics_poses(cam, board, 12, rng)]
        corners = [d.corners_uv for d in (detect_board(im, board) for im in extra + offs) if d]
        intr = calibrate_intrinsics(corners, board, (cam.width, cam.height))
        cams["e2e"] = (intr.camera, {"intrinsics_cov": intr.cov,
                                     "intrinsics_names": intr.param_names})
        out["e2e_cx_err_px"] = intr.camera.cx - cam.cx
        out["e2e_cy_err_px"] = intr.camera.cy - cam.cy
        out["e2e_fy_err_px"] = intr.camera.fy - cam.fy
    truth = spec.plane
    for label, (c, extra_kw) in cams.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LasercalWarning)
            cal = calibrate_laser(views, c, board, rng=seed, **extra_kw)
        p = cal.plane
        n_est = p.n if p.n[1] < 0 else -p.n
        k_est = p.k if p.n[1] < 0 else -p.k
        n_true = truth.n if truth.n[1] < 0 else -truth.n
        k_true = truth.k if truth.n[1] < 0 else -truth.k
        q = cal.quality
        pre = f"{label}_"
        out[pre + "normal_err_deg"] = float(np.degrees(np.arccos(min(1.0, n_est @ n_true))))
        out[pre + "offset_err_mm"] = float((k_est - k_true) * 1e3)
        out[pre + "tilt_err_deg"] = float(np.degrees(p.tilt - truth.tilt))
        out[pre + "baseline_err_mm"] = float((p.baseline - truth.baseline) * 1e3)
        out[pre + "roll_err_deg"] = float(np.degrees(p.roll - truth.roll))
        out[pre + "roll_deg"] = q.roll_deg
        out[pre + "sig_normal_deg"] = q.std.normal_deg
        out[pre + "sig_tilt_deg"] = q.std.tilt_deg
        out[pre + "sig_baseline_mm"] = q.std.baseline_m * 1e3
        out[pre + "sig_roll_deg"] = q.std.roll_deg
        out[pre + "loo_miss_px"] = q.loo_miss_px
        out[pre + "loo_miss_mm"] = q.loo_miss_mm
        out[pre + "rms_px"] = q.rms_px
        out[pre + "n_poses_used"] = cal.n_poses_used
        out.update({pre + k: v for k, v in depth_errors(c, p, renderer, truth).items()})
    return out


def analytic_seed(seed: int, n_poses: int, noise_px: float) -> dict[str, float]:
    """Analytic projection (no renderer): corners and stripe rows with Gaussian pixel noise."""
    from lasercal.calib.laser import calibrate_laser_observations
    from lasercal.sim.stripe_observations import synthetic_stripe_observations

    cam = Camera(K=np.array([[600.0, 0, 322.0], [0, 600.0, 238.0], [0, 0, 1]]),
                 dist=[-0.2, 0.05, 0, 0, 0], width=640, height=480)
    board = Checkerboard()
    truth = paper_laser().plane
    obs, _ = synthetic_stripe_observations(cam, truth, board, n_poses=n_poses, noise_px=noise_px,
                                           rng=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LasercalWarning)
        cal = calibrate_laser_observations(obs, cam, board, rng=seed)
    p = cal.plane
    n_est = p.n if p.n[1] < 0 else -p.n
    q = cal.quality
    ang = float(np.degrees(np.arccos(min(1.0, n_est @ truth.n))))
    return {"seed": seed, "true_normal_err_deg": ang,
            "true_offset_err_mm": float(((p.k if p.n[1] < 0 else -p.k) - truth.k) * 1e3),
            "true_sig_normal_deg": q.std.normal_deg, "true_loo_miss_px": q.loo_miss_px,
            "true_tilt_err_deg": float(np.degrees(p.tilt - truth.tilt)),
            "true_baseline_err_mm": float((p.baseline - truth.baseline) * 1e3),
            "true_sig_tilt_deg": q.std.tilt_deg,
            "true_sig_baseline_mm": q.std.baseline_m * 1e3}


def summarise(rows: list[dict[str, float]], label: str) -> dict[str, float]:
    pre = f"{label}_"
    a = {k: np.array([r[pre + k] for r in rows]) for k in (
        "normal_err_deg", "offset_err_mm", "tilt_err_deg", "baseline_err_mm", "roll_err_deg",
        "sig_normal_deg", "sig_tilt_deg", "sig_baseline_mm", "sig_roll_deg", "loo_miss_px",
        "loo_miss_mm", "depth_rms_pct_0.5m", "depth_rms_pct_1m", "depth_rms_pct_2m", "rms_px")}
    def z_rms(err: str, sig: str) -> float:
        return float(np.sqrt(np.mean((a[err] / a[sig]) ** 2)))

    return {
        "median_normal_err_deg": float(np.median(a["normal_err_deg"])),
        "median_abs_offset_err_mm": float(np.median(np.abs(a["offset_err_mm"]))),
        "rms_tilt_err_deg": float(np.sqrt(np.mean(a["tilt_err_deg"] ** 2))),
        "rms_baseline_err_mm": float(np.sqrt(np.mean(a["baseline_err_mm"] ** 2))),
        "rms_roll_err_deg": float(np.sqrt(np.mean(a["roll_err_deg"] ** 2))),
        "median_sig_normal_deg": float(np.median(a["sig_normal_deg"])),
        "z_rms_tilt": z_rms("tilt_err_deg", "sig_tilt_deg"),
        "z_rms_baseline": z_rms("baseline_err_mm", "sig_baseline_mm"),
        "z_rms_normal": z_rms("normal_err_deg", "sig_normal_deg"),
        "z_rms_roll": z_rms("roll_err_deg", "sig_roll_deg"),
        "median_loo_miss_px": float(np.median(a["loo_miss_px"])),
        "median_loo_miss_mm": float(np.median(a["loo_miss_mm"])),
        "median_rms_px": float(np.median(a["rms_px"])),
        "max_depth_rms_pct_0.5m": float(np.max(a["depth_rms_pct_0.5m"])),
        "max_depth_rms_pct_1m": float(np.max(a["depth_rms_pct_1m"])),
        "max_depth_rms_pct_2m": float(np.max(a["depth_rms_pct_2m"])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--case", choices=sorted(CASES), default="default")
    ap.add_argument("--poses", type=int, nargs="+", default=[8])
    ap.add_argument("--e2e", action="store_true", help="also fit intrinsics from rendered views")
    ap.add_argument("--json", help="write the per-seed rows and the summary here")
    ap.add_argument("--analytic", type=float, metavar="NOISE_PX",
                    help="no renderer: analytic projection with this pixel noise (fast)")
    args = ap.parse_args()
    if args.analytic is not None:
        for n_poses in args.poses:
            rows = [analytic_seed(s, n_poses, args.analytic)
                    for s in range(args.first_seed, args.first_seed + args.seeds)]
            a = {k: np.array([r[k] for r in rows]) for k in rows[0]}
            z = {k: float(np.sqrt(np.mean((a[f"true_{e}"] / a[f"true_{g}"]) ** 2)))
                 for k, e, g in (("z_normal", "normal_err_deg", "sig_normal_deg"),
                                 ("z_tilt", "tilt_err_deg", "sig_tilt_deg"),
                                 ("z_baseline", "baseline_err_mm", "sig_baseline_mm"))}
            print(f"analytic noise={args.analytic} px poses={n_poses:3d}: median normal err "
                  f"{np.median(a['true_normal_err_deg']):.5f} deg, median |offset err| "
                  f"{np.median(np.abs(a['true_offset_err_mm'])):.4f} mm, median sigma_n "
                  f"{np.median(a['true_sig_normal_deg']):.5f} deg, RMS z {z}")
        return
    report = {"case": args.case, "params": CASES[args.case], "runs": {}}
    for n_poses in args.poses:
        rows = []
        t0 = time.time()
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            rows.append(run_seed(seed, args.case, n_poses, args.e2e))
            r = rows[-1]
            print(f"seed {seed}: normal {r['true_normal_err_deg']:.4f} deg, offset "
                  f"{r['true_offset_err_mm']:+.4f} mm, sigma_n {r['true_sig_normal_deg']:.4f}, "
                  f"loo {r['true_loo_miss_px']:.3f} px", flush=True)
        labels = ["true"] + (["e2e"] if args.e2e else [])
        summ = {lab: summarise(rows, lab) for lab in labels}
        report["runs"][str(n_poses)] = {"rows": rows, "summary": summ}
        print(f"\ncase={args.case} poses={n_poses} seeds={args.seeds} "
              f"({time.time() - t0:.0f} s)")
        for lab in labels:
            print(f"  intrinsics: {lab}")
            for k, v in summ[lab].items():
                print(f"    {k:28s} {v:10.5f}")
        if args.e2e:
            for k in ("e2e_cx_err_px", "e2e_cy_err_px", "e2e_fy_err_px"):
                print(f"    {k:28s} rms {np.sqrt(np.mean([r[k] ** 2 for r in rows])):.4f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
