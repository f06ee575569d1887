# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 1. Calibrating the camera and the laser plane
#
# This notebook calibrates the rig of the bundled data set `calib_data/` (rendered by
# `lasercal render calib_data/spec.yaml`, so the true rig is known) and checks every figure
# the calibration reports against that truth:
#
# 1. **Intrinsics** from 20 checkerboard views: pinhole + Brown-Conrady distortion (the
#    paper's eq 15 assumes an undistorted, centred pinhole; lasercal calibrates the real lens).
# 2. **The laser plane** `n . p = k` (paper eq 11-14, corrected in `docs/paper-errata.md`:
#    `y = d + z tan(alpha)` for a sheet tilted by `alpha` at baseline `d`, plus a roll)
#    from 10 laser-off/on pairs of the board: stripe points are back-projected onto the board
#    plane of each pose and a plane is fitted to all of them.
#
# Everything here uses the public API; `lasercal calibrate` runs the same code.

# %%
# %matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lasercal

DATA = Path(lasercal.__file__).resolve().parents[1] / "calib_data"
plt.rcParams["figure.dpi"] = 80
print("lasercal", lasercal.__version__, "data in", DATA)

# %% [markdown]
# ## The data and its truth
#
# The renderer writes the true camera, board poses and laser plane beside the images
# (`truth.json` / `truth.npz`, read with `lasercal.sim.datasets.load_dataset_truth`). The truth
# is only used for checking; the calibration sees the images alone.

# %%
from lasercal import Checkerboard
from lasercal.sim.datasets import load_dataset_truth

truth_cb = load_dataset_truth(DATA / "checkerboard")
truth_st = load_dataset_truth(DATA / "stripes")
board = Checkerboard(**truth_cb["board"])
K_true = np.array(truth_cb["camera"]["K"])
dist_true = np.array(truth_cb["camera"]["dist"])
print("board:", board.cols, "x", board.rows, "inner corners,", board.square_m * 1e3, "mm squares")
print("true K:\n", K_true, "\ntrue dist:", dist_true)
print("true laser plane:", {k: truth_st["laser_plane"][k]
                            for k in ("tilt_deg", "baseline_m", "roll_deg")})

# %% [markdown]
# ## Run the calibration
#
# `lasercal.run_calibration` detects the board in every view, fits the intrinsics (with
# outlier rejection), then detects the stripe in each on/off pair and fits the plane.
# `cache=None` keeps it from writing a corner cache into the data folder. The library reports
# problems as `LasercalWarning`s; we collect them to read them below.

# %%
import time
import warnings

from lasercal import run_calibration

t0 = time.perf_counter()
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    run = run_calibration(board=board, checkerboard=DATA / "checkerboard",
                          stripes=DATA / "stripes", cache=None, rng=0)
print(f"calibrated in {time.perf_counter() - t0:.1f} s")
intr, laser = run.intrinsics, run.laser
print("views used:", len(intr.view_names), "of", run.summary["camera"]["n_images"])
print("skipped:", run.summary["camera"]["skipped_images"])
for w in caught:
    print("WARNING:", w.message)

# %% [markdown]
# ## Intrinsics against the truth
#
# The reported standard deviations are the sampling error from corner noise (the
# covariance of the fit). If they are honest, `error / std` is of order 1. A bias well
# beyond that would come from what the lens model cannot represent: the renderer adds a
# small radial ripple (0.05 px) that no 5-term model absorbs, the data's floor of about
# 0.035 px RMS.

# %%
cam = intr.camera
est = dict(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, k1=cam.dist[0], k2=cam.dist[1],
           p1=cam.dist[2], p2=cam.dist[3])
tru = dict(fx=K_true[0, 0], fy=K_true[1, 1], cx=K_true[0, 2], cy=K_true[1, 2],
           k1=dist_true[0], k2=dist_true[1], p1=dist_true[2], p2=dist_true[3])
std = run.summary["camera"]["std"]
print(f"{'param':>6} {'estimate':>12} {'truth':>12} {'error':>11} {'std':>10} {'err/std':>8}")
for k in est:
    e = est[k] - tru[k]
    print(f"{k:>6} {est[k]:12.5f} {tru[k]:12.5f} {e:11.5f} {std[k]:10.5f} {e / std[k]:8.2f}")
print(f"\nRMS reprojection error {intr.rms_px:.4f} px over {len(intr.view_names)} views")
print(f"cross-validation: calibrations on the even and the odd views differ by "
      f"{intr.cross_validation_px:.4f} px (expected from the corner noise: "
      f"{intr.cross_validation_expected_px:.4f} px)")
print(f"systematic residual pattern {intr.pattern_px:.4f} px (ratio {intr.pattern_ratio:.2f})")

# %% [markdown]
# The parameters are correlated (a principal point shift trades against a rotation of the
# board poses), so the error that matters is how far apart the estimated and true models put
# each pixel's ray. `projection_difference` measures that over the pixels the views cover.

# %%
from lasercal import Camera
from lasercal.calib.intrinsics import observed_pixels, projection_difference

cam_true = Camera(K_true, dist_true, cam.width, cam.height, "truth")
uv = observed_pixels(intr.corners_uv, cam.width, cam.height)
diff = projection_difference(cam_true, cam, uv)
diff_rot = projection_difference(cam_true, cam, uv, fit_rotation=True)
print(f"estimated vs true model over {len(uv)} observed pixels: RMS {np.sqrt(np.mean(diff**2)):.3f}"
      f" px, max {diff.max():.3f} px; after the best rotation RMS "
      f"{np.sqrt(np.mean(diff_rot**2)):.3f} px")

# %% [markdown]
# ## The evidence, as pictures
#
# Per-view error shows a bad view at a glance; the residual vectors show a pattern the model
# misses (random here); the coverage map shows where the distortion is extrapolated, which is
# what the corner warning above is about.

# %%
from lasercal.plots.calibration import plot_coverage, plot_per_view_error, plot_residuals

fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
plot_per_view_error(axes[0], intr)
plot_residuals(axes[1], intr)
plot_coverage(axes[2], intr)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## The laser plane against the truth
#
# Tilt `alpha`, baseline `d` and roll are the plane's parameters in the paper's terms
# (eq 11-14). The reported std comes from the image-space fit; the jackknife over poses is
# an independent check of it.

# %%
plane = laser.plane
q = laser.quality
lp = truth_st["laser_plane"]
rows = [("tilt (deg)", np.degrees(plane.tilt), lp["tilt_deg"], q.std.tilt_deg,
         q.jackknife_std.tilt_deg),
        ("baseline (mm)", 1e3 * plane.baseline, 1e3 * lp["baseline_m"],
         1e3 * q.std.baseline_m, 1e3 * q.jackknife_std.baseline_m),
        ("roll (deg)", np.degrees(plane.roll), lp["roll_deg"], q.std.roll_deg,
         q.jackknife_std.roll_deg)]
print(f"{'':>14} {'estimate':>10} {'truth':>10} {'error':>9} {'std':>8} {'jackknife':>9}")
for name, e, t, s, j in rows:
    print(f"{name:>14} {e:10.4f} {t:10.4f} {e - t:9.4f} {s:8.4f} {j:9.4f}")
print(f"\n{laser.n_poses_used} poses, {q.n_points} stripe points, depth "
      f"{q.depth_range_m[0]:.2f}-{q.depth_range_m[1]:.2f} m")
print(f"points off the plane: RMS {q.rms_mm:.3f} mm, max {q.max_mm:.3f} mm; "
      f"stripe residual RMS {q.rms_px:.3f} px")
print(f"leave-one-pose-out miss: RMS {q.loo_miss_px:.3f} px ({q.loo_miss_mm:.3f} mm), "
      f"worst {q.loo_max_px:.3f} px")
print("laser warnings:", list(q.warnings) or "none")

# %% [markdown]
# The leave-one-pose-out miss is the check a user without truth has: each pose's stripe is
# predicted from a plane fitted to the other poses. A miss of a fraction of a pixel, similar
# for all poses, says no single pose (a bent board, a wrong detection) drives the fit.

# %%
from lasercal.plots.laser import plot_loo_miss, plot_stripe_residuals

fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
plot_loo_miss(axes[0], laser)
axes[0].set_xticks(axes[0].get_xticks(), [Path(p.file).name for p in q.per_pose],
                   rotation=60, ha="right", fontsize=7)
plot_stripe_residuals(axes[1], laser)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## What the calibration error costs in depth
#
# The true stripe centres of the calibration poses (from the renderer), triangulated with
# the calibrated rig (ray-plane intersection, eq 15-18 in their corrected form), against
# their true 3-D points: the depth error due to calibration alone, before any detection noise.

# %%
from lasercal.sensing.triangulate import triangulate

tri = triangulate(truth_st["stripe_uv"], run.rig)
z_true = truth_st["stripe_p_cam"][:, 2]
ok = tri.valid
rel = (tri.p_cam[ok, 2] - z_true[ok]) / z_true[ok]
print(f"{ok.sum()} true stripe points at {z_true.min():.2f}-{z_true.max():.2f} m: depth error "
      f"median {1e2 * np.median(np.abs(rel)):.3f} %, "
      f"RMS {1e2 * np.sqrt(np.mean(rel**2)):.3f} %")

# %% [markdown]
# `run.rig` is what `lasercal calibrate` writes as `rig.yaml` (`lasercal.io.rigfile.save_rig`);
# notebook 3 reconstructs the bundled sequence with such a rig.
