"""Generate the example notebooks (``notebooks/*.ipynb``) from the cell sources below.

usage: python notebooks/_build.py [OUTDIR]      (default: this folder)

The notebooks are committed without outputs; edit this file, not the ``.ipynb`` files, and
re-run it. ``tests/test_notebooks.py`` executes every notebook and checks that the committed
files match what this script writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

# Every notebook starts with this cell: where the bundled data lives, independent of the cwd.
SETUP = '''\
%matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lasercal

DATA = Path(lasercal.__file__).resolve().parents[1] / "calib_data"
plt.rcParams["figure.dpi"] = 80
print("lasercal", lasercal.__version__, "data in", DATA)'''


def _cells(spec: list[tuple[str, str]]) -> list:
    out = []
    for kind, src in spec:
        src = src.strip("\n")
        out.append(new_markdown_cell(src) if kind == "md" else new_code_cell(src))
    return out


# --------------------------------------------------------------------------------------------
NB01 = [
    ("md", """
# 1. Calibrating the camera and the laser plane

This notebook calibrates the rig of the bundled data set `calib_data/` (rendered by
`lasercal render calib_data/spec.yaml`, so the true rig is known) and checks every figure
the calibration reports against that truth:

1. **Intrinsics** from 20 checkerboard views: pinhole + Brown-Conrady distortion (the
   paper's eq 15 assumes an undistorted, centred pinhole; lasercal calibrates the real lens).
2. **The laser plane** `n . p = k` (paper eq 11-14, corrected in `paper-notes.md`:
   `y = d + z tan(alpha)` for a sheet tilted by `alpha` at baseline `d`, plus a roll)
   from 10 laser-off/on pairs of the board: stripe points are back-projected onto the board
   plane of each pose and a plane is fitted to all of them.

Everything here uses the public API; `lasercal calibrate` runs the same code."""),
    ("code", SETUP),
    ("md", """
## The data and its truth

The renderer writes the true camera, board poses and laser plane beside the images
(`truth.json` / `truth.npz`, read with `lasercal.sim.datasets.load_dataset_truth`). The truth is only
used for checking; the calibration sees the images alone."""),
    ("code", '''\
from lasercal.sim.datasets import load_dataset_truth
from lasercal.scene import Checkerboard

truth_cb = load_dataset_truth(DATA / "checkerboard")
truth_st = load_dataset_truth(DATA / "stripes")
board = Checkerboard(**truth_cb["board"])
K_true = np.array(truth_cb["camera"]["K"])
dist_true = np.array(truth_cb["camera"]["dist"])
print("board:", board.cols, "x", board.rows, "inner corners,", board.square_m * 1e3, "mm squares")
print("true K:\\n", K_true, "\\ntrue dist:", dist_true)
print("true laser plane:", {k: truth_st["laser_plane"][k]
                            for k in ("tilt_deg", "baseline_m", "roll_deg")})'''),
    ("md", """
## Run the calibration

`lasercal.calib.pipeline.run_calibration` detects the board in every view, fits the intrinsics (with
outlier rejection), then detects the stripe in each on/off pair and fits the plane.
`cache=None` keeps it from writing a corner cache into the data folder. The library reports
problems as `LasercalWarning`s; we collect them to read them below."""),
    ("code", '''\
import time
import warnings

from lasercal.calib import pipeline as calibration

t0 = time.perf_counter()
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    run = calibration.run_calibration(board=board, checkerboard=DATA / "checkerboard",
                          stripes=DATA / "stripes", cache=None, rng=0)
print(f"calibrated in {time.perf_counter() - t0:.1f} s")
intr, laser = run.intrinsics, run.laser
print("views used:", len(intr.view_names), "of", run.summary["camera"]["n_images"])
print("skipped:", run.summary["camera"]["skipped_images"])
for w in caught:
    print("WARNING:", w.message)'''),
    ("md", """
## Intrinsics against the truth

The reported standard deviations are the sampling error from corner noise (the
covariance of the fit). If they are honest, `error / std` is of order 1. A bias well
beyond that would come from what the lens model cannot represent: the renderer adds a
small radial ripple (0.05 px) that no 5-term model absorbs, the data's floor of about
0.035 px RMS."""),
    ("code", '''\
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
print(f"\\nRMS reprojection error {intr.rms_px:.4f} px over {len(intr.view_names)} views")
print(f"cross-validation: calibrations on the even and the odd views differ by "
      f"{intr.cross_validation_px:.4f} px (expected from the corner noise: "
      f"{intr.cross_validation_expected_px:.4f} px)")
print(f"systematic residual pattern {intr.pattern_px:.4f} px (ratio {intr.pattern_ratio:.2f})")'''),
    ("md", """
The parameters are correlated (a principal point shift trades against a rotation of the
board poses), so the error that matters is how far apart the estimated and true models put
each pixel's ray. `projection_difference` measures that over the pixels the views cover."""),
    ("code", '''\
from lasercal.camera import Camera
from lasercal.calib.intrinsics import observed_pixels, projection_difference

cam_true = Camera(K_true, dist_true, cam.width, cam.height, "truth")
uv = observed_pixels(intr.corners_uv, cam.width, cam.height)
diff = projection_difference(cam_true, cam, uv)
diff_rot = projection_difference(cam_true, cam, uv, fit_rotation=True)
print(f"estimated vs true model over {len(uv)} observed pixels: RMS {np.sqrt(np.mean(diff**2)):.3f}"
      f" px, max {diff.max():.3f} px; after the best rotation RMS "
      f"{np.sqrt(np.mean(diff_rot**2)):.3f} px")'''),
    ("md", """
## The evidence, as pictures

Per-view error shows a bad view at a glance; the residual vectors show a pattern the model
misses (random here); the coverage map shows where the distortion is extrapolated, which is
what the corner warning above is about."""),
    ("code", '''\
from lasercal.plots.calibration import plot_coverage, plot_per_view_error, plot_residuals

fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
plot_per_view_error(axes[0], intr)
plot_residuals(axes[1], intr)
plot_coverage(axes[2], intr)
fig.tight_layout()
plt.show()'''),
    ("md", """
## The laser plane against the truth

Tilt `alpha`, baseline `d` and roll are the plane's parameters in the paper's terms
(eq 11-14). The reported std comes from the image-space fit; the jackknife over poses is
an independent check of it."""),
    ("code", '''\
plane = laser.plane
q = laser.quality
lp = truth_st["laser_plane"]
rows = [("tilt (deg)", np.degrees(plane.tilt), lp["tilt_deg"], q["std"]["tilt_deg"],
         q["jackknife_std"]["tilt_deg"]),
        ("baseline (mm)", 1e3 * plane.baseline, 1e3 * lp["baseline_m"],
         1e3 * q["std"]["baseline_m"], 1e3 * q["jackknife_std"]["baseline_m"]),
        ("roll (deg)", np.degrees(plane.roll), lp["roll_deg"], q["std"]["roll_deg"],
         q["jackknife_std"]["roll_deg"])]
print(f"{'':>14} {'estimate':>10} {'truth':>10} {'error':>9} {'std':>8} {'jackknife':>9}")
for name, e, t, s, j in rows:
    print(f"{name:>14} {e:10.4f} {t:10.4f} {e - t:9.4f} {s:8.4f} {j:9.4f}")
print(f"\\n{laser.n_poses_used} poses, {q['n_points']} stripe points, depth "
      f"{q['depth_range_m'][0]:.2f}-{q['depth_range_m'][1]:.2f} m")
print(f"points off the plane: RMS {q['rms_mm']:.3f} mm, max {q['max_mm']:.3f} mm; "
      f"stripe residual RMS {q['rms_px']:.3f} px")
print(f"leave-one-pose-out miss: RMS {q['loo_miss_px']:.3f} px ({q['loo_miss_mm']:.3f} mm), "
      f"worst {q['loo_max_px']:.3f} px")
print("laser warnings:", q["warnings"] or "none")'''),
    ("md", """
The leave-one-pose-out miss is the check a user without truth has: each pose's stripe is
predicted from a plane fitted to the other poses. A miss of a fraction of a pixel, similar
for all poses, says no single pose (a bent board, a wrong detection) drives the fit."""),
    ("code", '''\
from lasercal.plots.laser import plot_loo_miss, plot_stripe_residuals

fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
plot_loo_miss(axes[0], laser)
axes[0].set_xticks(axes[0].get_xticks(), [Path(p["file"]).name for p in q["per_pose"]],
                   rotation=60, ha="right", fontsize=7)
plot_stripe_residuals(axes[1], laser)
fig.tight_layout()
plt.show()'''),
    ("md", """
## What the calibration error costs in depth

The true stripe centres of the calibration poses (from the renderer), triangulated with
the calibrated rig (ray-plane intersection, eq 15-18 in their corrected form), against
their true 3-D points: the depth error due to calibration alone, before any detection noise."""),
    ("code", '''\
from lasercal.sensing.triangulate import triangulate

tri = triangulate(truth_st["stripe_uv"], run.rig)
z_true = truth_st["stripe_p_cam"][:, 2]
ok = tri.valid
rel = (tri.p_cam[ok, 2] - z_true[ok]) / z_true[ok]
print(f"{ok.sum()} true stripe points at {z_true.min():.2f}-{z_true.max():.2f} m: depth error "
      f"median {1e2 * np.median(np.abs(rel)):.3f} %, "
      f"RMS {1e2 * np.sqrt(np.mean(rel**2)):.3f} %")'''),
    ("md", """
`run.rig` is what `lasercal calibrate` writes as `rig.yaml` (`lasercal.io.rigfile.save_rig`);
notebook 3 reconstructs the bundled sequence with such a rig."""),
]

# --------------------------------------------------------------------------------------------
NB02 = [
    ("md", """
# 2. Finding the laser stripe

One sub-pixel stripe centre per scanline is the measurement everything else rests on:
depth error grows as `z^2 sigma_v / (f d)` with the centre's error `sigma_v`.

The paper finds the stripe with a fixed RGB window (eq 1-3) and a Hough transform (eq 4).
On real images the stripe core saturates and the window rejects it (`paper-notes.md`).
lasercal's default (`peak`) scores the laser colour against the other channels, subtracts a
laser-off twin when there is one, and measures the centre of gravity of the profile (or
the half-height crossings of a clipped core), with an uncertainty `sigma_px` per centre.
The renderer's true centres tell us how good each is."""),
    ("code", SETUP),
    ("code", '''\
from lasercal.sim.datasets import load_dataset_truth
from lasercal.sensing.images import load_image
from lasercal.plots.stripe import plot_stripe, plot_stripe_errors
from lasercal.sensing.stripe import StripeConfig, detect_stripe

truth_st = load_dataset_truth(DATA / "stripes")
truth_seq = load_dataset_truth(DATA / "sequence")


def centre_errors(det, truth_uv):
    """Detected minus nearest true centre on the same scanline, px (NaN where no truth)."""
    s_col, c_col = (0, 1) if det.orientation == "horizontal" else (1, 0)
    t_s = np.round(truth_uv[:, s_col]).astype(int)
    err = np.full(len(det), np.nan)
    for j, (s, c) in enumerate(zip(det.scanline, det.centre, strict=True)):
        cand = truth_uv[t_s == s, c_col]
        if cand.size:
            err[j] = (c - cand)[np.argmin(np.abs(c - cand))]
    return err'''),
    ("md", """
## A laser-off/on pair on the calibration board

With the twin, the laser channel's on-off difference has no board texture left under the
stripe, so the black squares do not bias the centre."""),
    ("code", '''\
pose = 3
on = load_image(DATA / "stripes" / f"pose_{pose:02d}_on.png")
off = load_image(DATA / "stripes" / f"pose_{pose:02d}_off.png")
truth_pair = truth_st["stripe_uv"][truth_st["stripe_pose"] == pose]
det_pair = detect_stripe(on, off=off)
det_single = detect_stripe(on)
for name, det in (("with twin", det_pair), ("single frame", det_single)):
    e = centre_errors(det, truth_pair)
    good = np.abs(e) <= 2
    print(f"{name:>12}: {len(det)} of {det.n_scanlines} scanlines, RMS error "
          f"{np.sqrt(np.mean(e[good]**2)):.3f} px, {np.count_nonzero(~good)} beyond 2 px "
          "or without truth, "
          f"RMS(error/sigma) {np.sqrt(np.mean((e[good] / det.sigma_px[good])**2)):.2f}")

fig, axes = plt.subplots(1, 2, figsize=(14, 4.5))
plot_stripe(axes[0], on, det_pair, truth_uv=truth_pair)
axes[0].set_title(f"pose {pose}, laser on minus off")
plot_stripe_errors(axes[1], det_pair, truth_pair)
fig.tight_layout()
plt.show()'''),
    ("md", """
## A frame of the robot sequence

No laser-off twin here (the robot moves), obstacles at several ranges and the floor
stripe far away, faint at grazing incidence. The stripe breaks at depth discontinuities;
`sigma_px` grows where the return is weak."""),
    ("code", '''\
frame = 12
img = load_image(DATA / "sequence" / f"frame_{frame:03d}.png")
truth_frame = truth_seq["stripe_uv"][truth_seq["stripe_frame"] == frame]
det_seq = detect_stripe(img)
fig, axes = plt.subplots(1, 2, figsize=(14, 4.5))
plot_stripe(axes[0], img, det_seq, truth_uv=truth_frame)
axes[0].set_title(f"sequence frame {frame}")
plot_stripe_errors(axes[1], det_seq, truth_frame)
fig.tight_layout()
plt.show()'''),
    ("md", """
## The presets side by side

`default` (numerically careful), `fast` (for the robot's frame rate) and `paper` (eq 1-4
as published, for comparison). Per preset: how many scanlines get a centre, the RMS
sub-pixel error against the truth, gross errors (beyond 2 px, or a centre where the
renderer has no stripe), whether the reported `sigma_px` is honest
(RMS of error/sigma near 1) and the time per frame on this machine."""),
    ("code", '''\
import time

cases = {"board pair (twin)": (on, off, truth_pair),
         "sequence frame": (img, None, truth_frame)}
rows = []
for preset in ("default", "fast", "paper"):
    cfg = StripeConfig.preset(preset)
    for case, (im, tw, tr) in cases.items():
        t0 = time.perf_counter()
        for _ in range(5):
            det = detect_stripe(im, off=tw, config=cfg)
        ms = 1e3 * (time.perf_counter() - t0) / 5
        e = centre_errors(det, tr)
        good = np.abs(e) <= 2
        z = e[good] / det.sigma_px[good]
        rows.append((preset, case, len(det), det.n_scanlines,
                     np.sqrt(np.mean(e[good] ** 2)) if good.any() else np.nan,
                     np.count_nonzero(~good), np.sqrt(np.mean(z ** 2)) if good.any() else np.nan,
                     ms))
print(f"{'preset':>8} {'case':>18} {'points':>7} {'of':>5} {'RMS px':>7} {'gross':>5} "
      f"{'err/sig':>7} {'ms':>6}")
for r in rows:
    print(f"{r[0]:>8} {r[1]:>18} {r[2]:7d} {r[3]:5d} {r[4]:7.3f} {r[5]:5d} {r[6]:7.2f} "
          f"{r[7]:6.1f}")'''),
    ("code", '''\
fig, axes = plt.subplots(1, 3, figsize=(16, 3.8), sharey=True)
for ax, preset in zip(axes, ("default", "fast", "paper"), strict=True):
    det = detect_stripe(img, config=StripeConfig.preset(preset))
    plot_stripe_errors(ax, det, truth_frame)
    ax.set_title(f"{preset}: " + ax.get_title())
fig.tight_layout()
plt.show()'''),
    ("md", """
## A real image

`horus_laser/laser.png` (a Ciclop scanner's webcam, a red line laser on a white bust, with
its laser-off twin) from the shared test data, if it is present beside the checkout. The
stripe is vertical here; the detector chooses the scan direction itself. The paper's window
misses most of the saturated core."""),
    ("code", '''\
REAL = Path(lasercal.__file__).resolve().parents[2] / "shared" / "data" / "horus_laser"
if (REAL / "laser.png").is_file():
    real_on = load_image(REAL / "laser.png")
    real_off = load_image(REAL / "laser_background.png")
    dets = {"default + twin": detect_stripe(real_on, off=real_off),
            "default, no twin": detect_stripe(real_on),
            "paper": detect_stripe(real_on, config=StripeConfig.preset("paper"))}
    fig, axes = plt.subplots(1, 3, figsize=(15, 6))
    for ax, (name, det) in zip(axes, dets.items(), strict=True):
        plot_stripe(ax, real_on, det)
        ax.set_title(f"{name}: {len(det)} of {det.n_scanlines} {det.orientation} scanlines")
        print(f"{name:>17}: {len(det)} centres, median sigma_px {np.median(det.sigma_px):.3f}")
    fig.tight_layout()
    plt.show()
else:
    print(f"{REAL} is absent: skipping the real image")'''),
]

# --------------------------------------------------------------------------------------------
NB03 = [
    ("md", """
# 3. From stripes to obstacles: reconstruction of the bundled sequence

30 frames of a robot driving toward two cylinders and two boxes (`calib_data/sequence`).
Each frame: stripe centres (notebook 2), triangulated by intersecting each pixel's ray with
the laser plane (paper eq 15-18 in the corrected form of `paper-notes.md`:
`z = d / (y~ - tan(alpha))` for the undistorted normalised coordinate `y~`, generalised to a
rolled plane), then moved into the robot frame and cut into obstacles (the paper's Sec 4-5:
left and right extremes and nearest distance of each). Over the sequence, with the robot's
poses, the points fuse into a map and an occupancy grid.

Depth uncertainty follows from eq 15-18: `sigma_z = z^2 sigma_v / (f d)`."""),
    ("code", SETUP),
    ("code", '''\
import time

from lasercal.io import rigfile
from lasercal.sim.datasets import load_dataset_truth
from lasercal.io.poses import read_poses
from lasercal.sensing.reconstruct import ReconstructConfig, iter_frames, reconstruct

rig = rigfile.load_rig(DATA / "rig.yaml")      # the true rig; notebook 1 shows a calibrated one
poses = read_poses(DATA / "sequence" / "poses.csv")
truth = load_dataset_truth(DATA / "sequence")
print(f"camera {rig.camera.width}x{rig.camera.height}, f = {rig.camera.fy:.1f} px; laser tilt "
      f"{np.degrees(rig.laser.tilt):.2f} deg, baseline {1e3 * rig.laser.baseline:.1f} mm, "
      f"camera {rig.mount.height_m:.2f} m above the floor")'''),
    ("md", """
## Reconstruct the whole sequence

`reconstruct` runs detection, triangulation and the local map per frame and fuses the
frames with their poses; `lasercal reconstruct` is the same call plus `write_reconstruction`."""),
    ("code", '''\
t0 = time.perf_counter()
rec = reconstruct(iter_frames(sorted((DATA / "sequence").glob("frame_*.png"))), rig,
                  poses=poses, config=ReconstructConfig())
dt = time.perf_counter() - t0
print(f"{len(rec.frames)} frames in {dt:.1f} s ({len(rec.frames) / dt:.1f} fps including reading)")
print(rec.summary())'''),
    ("md", """
## Depth error against the truth, and against the theory

Each triangulated point is matched with the renderer's true stripe centre of the same frame
and image column (within 1 px along the column), whose true 3-D point is the depth truth.
The theory uses the RMS row error `sigma_v` measured on the same points, per range bin:
the stripe gets fainter and thinner with range, so `sigma_v` is not one number."""),
    ("code", '''\
f_px, d_m = rig.camera.fy, rig.laser.baseline
t_uv, t_p, t_f = truth["stripe_uv"], truth["stripe_p_cam"], truth["stripe_frame"]
z_true = np.full(len(rec.p_cam), np.nan)
dv = np.full(len(rec.p_cam), np.nan)
for f in np.unique(rec.frame):
    i = np.flatnonzero(rec.frame == f)
    j = np.flatnonzero(t_f == f)
    same = np.round(rec.uv[i, 0])[:, None] == np.round(t_uv[j, 0])[None, :]
    gap = np.where(same, rec.uv[i, 1][:, None] - t_uv[j, 1][None, :], np.inf)
    k = np.argmin(np.abs(gap), axis=1)
    hit = np.abs(gap[np.arange(len(i)), k]) <= 1.0
    z_true[i[hit]] = t_p[j[k[hit]], 2]
    dv[i[hit]] = gap[np.arange(len(i)), k][hit]
m = np.isfinite(z_true)
zt, z_err, dvm = z_true[m], rec.p_cam[m, 2] - z_true[m], dv[m]
rel = np.abs(z_err) / zt
print(f"{m.sum()} of {len(m)} points matched to the truth; "
      f"sigma_v = {np.sqrt(np.mean(dvm ** 2)):.3f} px overall")
print(f"relative depth error: median {1e2 * np.median(rel):.2f} %, "
      f"95th percentile {1e2 * np.percentile(rel, 95):.2f} %")
print(f"RMS(error / reported sigma_z) = {np.sqrt(np.mean((z_err / rec.sigma_z[m]) ** 2)):.2f}")
# theory per point, with the row error sigma_v measured in its range bin
edges = (0.4, 0.6, 0.8, 1.0, 1.2, 1.6)
theory = np.full(len(zt), np.nan)
print(f"{'range (m)':>11} {'points':>7} {'sigma_v px':>10} {'RMS err (mm)':>13} "
      f"{'theory (mm)':>12}")
for lo, hi in zip(edges[:-1], edges[1:], strict=True):
    b = (zt >= lo) & (zt < hi)
    if b.any():
        sv = np.sqrt(np.mean(dvm[b] ** 2))
        theory[b] = zt[b] ** 2 * sv / (f_px * d_m)
        rms_err = 1e3 * np.sqrt(np.mean(z_err[b] ** 2))
        rms_theory = 1e3 * np.sqrt(np.mean(theory[b] ** 2))
        print(f"{lo:4.1f}-{hi:<4.1f}   {b.sum():7d} {sv:10.3f} {rms_err:13.1f} {rms_theory:12.1f}")
print(f"points at {zt.min():.2f}-{zt.max():.2f} m: the sheet meets the floor at the free range "
      f"({rec.frames[0].free_range_m:.2f} m), so nothing farther is lit")'''),
    ("code", '''\
from lasercal.plots.localmap import plot_error_vs_range

fig, ax = plt.subplots(figsize=(7, 4.2))
ok = np.isfinite(theory)
plot_error_vs_range(ax, zt[ok], z_err[ok], bins=edges, theory=theory[ok])
ax.set_title("relative depth error of the sequence vs z sigma_v / (f d)")
plt.show()'''),
    ("md", """
## One frame's obstacles, robot frame

The robot reasons per frame (Table 1 needs only the current local map), so here is one:
the frame with the most obstacles. The true objects' centres, moved into the robot frame
with the frame's true pose, are printed beside them (an obstacle's `near_m` is its
nearest lit point, so it is less than the centre's distance)."""),
    ("code", '''\
from lasercal.frames import T_world_robot, apply_transform, invert_transform
from lasercal.sensing.images import load_image
from lasercal.sensing.reconstruct import FramePipeline
from lasercal.io.worldfile import load_world

best = max(rec.frames, key=lambda fr: (len(fr.obstacles), fr.n_points))
pipe = FramePipeline(rig)
det, tri, fm = pipe(load_image(DATA / "sequence" / best.file), frame=best.index)
print(f"frame {best.index} ({Path(best.file).name}): {len(fm.obstacles)} obstacles, "
      f"free range {fm.free_range_m:.2f} m")
print(f"{'left y':>7} {'right y':>8} {'near x':>7} {'width':>6} {'cut':>5} {'points':>6}")
for o in fm.obstacles:
    cut = ("L" if o.left_cut else "") + ("R" if o.right_cut else "")
    print(f"{o.left_m:7.2f} {o.right_m:8.2f} {o.near_m:7.2f} {o.width_m:6.2f} {cut:>5} "
          f"{o.n_points:6d}")

world = load_world(DATA / "sequence" / "world.yaml")
T_robot_world = invert_transform(T_world_robot(poses.x[best.index], poses.y[best.index],
                                               poses.theta[best.index]))
objs = [("cylinder", c.center) for c in world.cylinders] + [("box", b.center) for b in world.boxes]
print("\\ntrue object centres in the robot frame (x forward, y left):")
for kind, c in objs:
    p = apply_transform(T_robot_world, np.array([[c[0], c[1], 0.0]]))[0]
    print(f"  {kind:>8} at x = {p[0]:5.2f} m, y = {p[1]:+5.2f} m")'''),
    ("md", """
`FramePipeline` only saves per-rig work (the ray table, the mappers). The same frame
through the three functions one by one gives the same map:"""),
    ("code", '''\
from lasercal.sensing.localmap import frame_map
from lasercal.sensing.stripe import detect_stripe
from lasercal.sensing.triangulate import triangulate

image = load_image(DATA / "sequence" / best.file)
det2 = detect_stripe(image)
tri2 = triangulate(det2.uv, rig, sigma_px=det2.sigma_px, frame=best.index)
fm2 = frame_map(tri2, det2.uv, rig)
both = tri.valid & tri2.valid
print(f"{tri2.valid.sum()} points, {len(fm2.obstacles)} obstacles; largest difference from the "
      f"pipeline's points {1e3 * np.abs(tri2.p_cam[both] - tri.p_cam[both]).max():.3f} mm")'''),
    ("code", '''\
from lasercal.plots.localmap import plot_birdseye
from lasercal.plots.stripe import plot_stripe

fig, axes = plt.subplots(1, 2, figsize=(14, 5))
plot_stripe(axes[0], load_image(DATA / "sequence" / best.file), det)
plot_birdseye(axes[1], fm)
fig.tight_layout()
plt.show()'''),
    ("md", """
## The fused map and the occupancy grid

Each column's return marks the cells along its ray free and the return's cell occupied
(floor returns only free), in the world frame with the robot's poses. The true objects are
drawn over the grid for comparison."""),
    ("code", '''\
from lasercal.sensing.occupancy import FREE, OCCUPIED
from lasercal.plots.localmap import plot_world_map
from lasercal.plots.nav import plot_world

g = rec.occupancy
print(f"grid {g.cells.shape[1]} x {g.cells.shape[0]} cells of {100 * g.resolution_m:.0f} cm: "
      f"{np.count_nonzero(g.cells == OCCUPIED)} occupied, {np.count_nonzero(g.cells == FREE)} free")
fig, ax = plt.subplots(figsize=(9, 6))
plot_world_map(ax, rec)
plot_world(ax, world)
for p in ax.patches:
    p.set_facecolor("none")
    p.set_edgecolor("tab:green")
ax.set_xlim(g.origin_xy[0], g.origin_xy[0] + g.cells.shape[1] * g.resolution_m)
ax.set_ylim(g.origin_xy[1], g.origin_xy[1] + g.cells.shape[0] * g.resolution_m)
plt.show()'''),
]

# --------------------------------------------------------------------------------------------
NB04 = [
    ("md", """
# 4. Navigation: Table 1, the controllers, and the paper's experiment in simulation

The paper's robot decides per frame from the obstacles of its local map (Table 1): with
nothing in front within the safe distance it keeps its heading or goes to the target;
otherwise it passes a gap wider than itself (virtual target at the gap's midpoint), or turns
to the side that needs the shorter detour. Turns use eq 21, set points eq 22
(`paper-notes.md` has the corrected forms; eq 19-20 are the differential drive). At the end,
the paper's Fig. 11 world runs in closed loop: rendered frames -> stripe -> local map ->
Table 1 -> wheels -> the robot moves -> the next frame."""),
    ("code", SETUP),
    ("md", """
## Table 1 on hand-made local maps

A `FrameMap` is what the perception side hands the policy each frame. Here we build them by
hand: a floor return at the free range in every column except where an obstacle stands.
Obstacle sides are robot-frame `y`, left positive."""),
    ("code", '''\
from lasercal.sensing.localmap import FrameMap, Obstacle
from lasercal.nav import PolicyConfig, PolicyState, decide, table1, wheel_command


def make_map(obstacles, free_range_m=1.4, n_columns=160, half_fov_rad=0.5):
    """A FrameMap whose scan sees `obstacles` (as flat fronts at near_m) and floor elsewhere."""
    b = np.linspace(half_fov_rad, -half_fov_rad, n_columns)       # left to right
    r = np.full(n_columns, free_range_m / np.cos(b))
    floor = np.ones(n_columns, bool)
    for o in obstacles:
        y = o.near_m * np.tan(b)
        inside = (y <= o.left_m) & (y >= o.right_m) & (o.near_m / np.cos(b) < r)
        r[inside] = o.near_m / np.cos(b[inside])
        floor[inside] = False
    pts = np.column_stack([r * np.cos(b), r * np.sin(b), np.where(floor, 0.0, 0.1)])
    return FrameMap(obstacles=tuple(obstacles), free_range_m=free_range_m, scan_bearing_rad=b,
                    scan_range_m=r * np.cos(b), scan_hit=np.ones(n_columns, bool),
                    scan_floor=floor, points_robot=pts, point_floor=floor,
                    scan_index=np.arange(n_columns))


def obstacle(left, right, near, cut=(False, False)):
    return Obstacle(left_m=left, right_m=right, near_m=near, width_m=left - right,
                    left_cut=cut[0], right_cut=cut[1], n_points=30)


cases = {
    "nothing near": [obstacle(0.3, -0.2, 1.2)],
    "left of centre": [obstacle(0.35, -0.1, 0.6)],
    "right of centre": [obstacle(0.1, -0.4, 0.6)],
    "two with a gap": [obstacle(0.9, 0.15, 0.6), obstacle(-0.45, -0.9, 0.65)],
    "wall, cut left": [obstacle(0.7, -0.2, 0.5, cut=(True, False))],
}
cfg = PolicyConfig()
print(f"robot width {cfg.robot_width_m} m, safe distance {cfg.safe_distance_m} m\\n")
maps = {}
for name, obs in cases.items():
    maps[name] = make_map(obs)
    d = table1(maps[name].obstacles, config=cfg)
    print(f"{name:>16}: {d.kind.value:>12}  d_l={d.d_l_bar:5.2f} d_r={d.d_r_bar:5.2f}  "
          f"{d.reason}")'''),
    ("md", """
`table1` is the rule alone. `decide` is what the robot runs: the same rule plus the target,
obstacle memory, a committed detour, footprint checks and the handling of frames without a
stripe, carried in a `PolicyState` from frame to frame. Here one frame each, from a fresh state, with a
target 3 m ahead, and the wheel speeds it commands."""),
    ("code", '''\
from lasercal.plots.localmap import plot_birdseye

fig, axes = plt.subplots(1, len(maps), figsize=(18, 4))
for ax, (name, fm) in zip(axes, maps.items(), strict=True):
    dec, state = decide(fm, (3.0, 0.0), PolicyState(), odom_pose=(0.0, 0.0, 0.0), config=cfg)
    cmd = wheel_command(dec, config=cfg)
    print(f"{name:>16}: {dec.kind.value:>12}  wheels L {cmd.omega_l:5.2f} R {cmd.omega_r:5.2f}"
          f" rad/s  ({dec.reason})")
    plot_birdseye(ax, fm, title=f"{name}: {dec.kind.value}")
    ax.get_legend().remove()
    if dec.goal_robot is not None:
        ax.plot(-dec.goal_robot[1], min(dec.goal_robot[0], 1.5), "g*", ms=12)
fig.tight_layout()
plt.show()'''),
    ("md", """
## The controllers

Eq 21 turns with fixed wheel speeds `g1 +- g2`; eq 22 drives to a set point with a
distance term `g3 e_d` and a heading term `g4 e_theta`. Integrated with the differential
drive (eq 19-20) from the origin, each set point is approached and reached `d_s` short."""),
    ("code", """\
from lasercal.frames import T_world_robot, apply_transform, invert_transform
from lasercal.nav import ControlConfig, DriveSpec, integrate_pose, setpoint_command, turn_command

ctl, drive, dt = ControlConfig(), DriveSpec(), 1 / 30
for side in ("left", "right"):
    c = turn_command(side, config=ctl)
    print(f"turn {side:>5} (eq 21): wheels L {c.omega_l:.1f}, R {c.omega_r:.1f} rad/s")

fig, ax = plt.subplots(figsize=(7, 5))
for goal in [(1.5, 0.0), (1.2, 0.8), (1.0, -0.6), (0.4, 1.0)]:
    pose, path = np.zeros(3), [np.zeros(3)]
    for _ in range(300):                   # 10 s at 30 Hz
        g = apply_transform(invert_transform(T_world_robot(*pose)), np.array([[*goal, 0.0]]))[0]
        c = setpoint_command(g[:2], d_s=0.3, config=ctl)
        pose = integrate_pose(pose, c.omega_l, c.omega_r, dt, drive=drive)
        path.append(pose)
    path = np.array(path)
    miss = np.hypot(*(path[-1, :2] - goal))
    ax.plot(path[:, 0], path[:, 1], label=f"goal {goal}: stops {miss:.2f} m short")
    ax.plot(*goal, "k*")
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.set_title("eq 22 set-point control from the origin (d_s = 0.3 m)")
ax.legend(fontsize=8)
plt.show()"""),
    ("md", """
## The paper's experiment in closed-loop simulation

`lasercal/worlds/paper_fig11.yaml`: another robot ahead, an office chair beyond it, the
green target marker behind both. The simulator renders each frame in the renderer's fast
mode, runs the full image pipeline (stripe -> triangulation -> local map, plus the target
detector), Table 1 with its additions, and moves the robot with the commanded wheel speeds.

To keep this notebook within a minute on one core the camera is rendered at half scale
(`frame_scale=0.5`, 320x240; intrinsics scale with it), and the run stops after 40 s of
simulated time (`time_limit_s=40`, ending as `timeout`; the robot needs about 18 s).
`lasercal simulate paper_fig11 --frame-scale 1` runs at full scale: when this notebook was
written both scales reached the target along the same path and stages (round the robot on the
left, round the chair on the right), the full-scale run taking about three times as long."""),
    ("code", """\
import time

from lasercal.plots.nav import plot_sim
from lasercal.sim.loop import SimConfig, simulate, sim_summary
from lasercal.io.worldfile import load_world
from lasercal.sim.worlds import world_path

world = load_world(world_path("paper_fig11"))
t0 = time.perf_counter()
result = simulate(world, config=SimConfig(frame_scale=0.5, time_limit_s=40.0, rng=0))
print(f"simulated {result.time_s:.1f} s in {time.perf_counter() - t0:.1f} s of CPU time")
s = summary(result)
for k in ("outcome", "time_s", "path_length_m", "straight_line_m", "n_steps", "final_pose"):
    print(f"{k:>16}: {s[k]}")
print("stages:", " -> ".join(s["stages"]))"""),
    ("code", """\
fig, ax = plt.subplots(figsize=(10, 5))
plot_sim(ax, result)
plt.show()"""),
    ("md", """
## The event log

What happened and why, in simulated time: each change of stage with the rule that fired,
and the final outcome (`reached`, `collision` or `timeout`). `lasercal simulate` writes the
same log as JSON lines (`events_jsonl`)."""),
    ("code", """\
for e in result.events:
    detail = ", ".join(f"{k}={v}" for k, v in e.detail.items())
    print(f"{e.t:6.2f} s  {e.kind:>10}  {detail}")"""),
]


NOTEBOOKS = {
    "01_calibration.ipynb": NB01,
    "02_stripe_detection.ipynb": NB02,
    "03_reconstruction.ipynb": NB03,
    "04_navigation.ipynb": NB04,
}


def build(name: str) -> nbformat.NotebookNode:
    """The notebook ``name`` (a key of ``NOTEBOOKS``), without outputs."""
    nb = new_notebook(cells=_cells(NOTEBOOKS[name]))
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    for i, cell in enumerate(nb.cells):        # stable ids: the files do not churn on rebuild
        cell["id"] = f"{Path(name).stem}-{i:02d}"
    return nb


def main(argv: list[str]) -> None:
    """Write every notebook into ``argv[0]`` (default: this folder)."""
    out = Path(argv[0]) if argv else HERE
    out.mkdir(parents=True, exist_ok=True)
    for name in NOTEBOOKS:
        nb = build(name)
        nbformat.validate(nb)
        (out / name).write_text(nbformat.writes(nb), encoding="utf-8")
        print(out / name)


if __name__ == "__main__":
    main(sys.argv[1:])
