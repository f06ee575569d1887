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
# # 2. Finding the laser stripe
#
# One sub-pixel stripe centre per scanline is the measurement everything else rests on:
# depth error grows as `z^2 sigma_v / (f d)` with the centre's error `sigma_v`.
#
# The paper finds the stripe with a fixed RGB window (eq 1-3) and a Hough transform (eq 4).
# On real images the stripe core saturates and the window rejects it (`docs/paper-errata.md`).
# lasercal's default (`peak`) scores the laser colour against the other channels, subtracts a
# laser-off twin when there is one, and measures the centre of gravity of the profile (or
# the half-height crossings of a clipped core), with an uncertainty `sigma_px` per centre.
# The renderer's true centres tell us how good each is.

# %%
# %matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lasercal

DATA = Path(lasercal.__file__).resolve().parents[1] / "calib_data"
plt.rcParams["figure.dpi"] = 80
print("lasercal", lasercal.__version__, "data in", DATA)

# %%
from lasercal import StripeConfig, detect_stripe, load_image
from lasercal.plots.stripe import plot_stripe, plot_stripe_errors
from lasercal.sim.datasets import load_dataset_truth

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
    return err


# %% [markdown]
# ## A laser-off/on pair on the calibration board
#
# With the twin, the laser channel's on-off difference has no board texture left under the
# stripe, so the black squares do not bias the centre.

# %%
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
plt.show()

# %% [markdown]
# ## A frame of the robot sequence
#
# No laser-off twin here (the robot moves), obstacles at several ranges and the floor
# stripe far away, faint at grazing incidence. The stripe breaks at depth discontinuities;
# `sigma_px` grows where the return is weak.

# %%
frame = 12
img = load_image(DATA / "sequence" / f"frame_{frame:03d}.png")
truth_frame = truth_seq["stripe_uv"][truth_seq["stripe_frame"] == frame]
det_seq = detect_stripe(img)
fig, axes = plt.subplots(1, 2, figsize=(14, 4.5))
plot_stripe(axes[0], img, det_seq, truth_uv=truth_frame)
axes[0].set_title(f"sequence frame {frame}")
plot_stripe_errors(axes[1], det_seq, truth_frame)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## The presets side by side
#
# `default` (numerically careful), `fast` (for the robot's frame rate) and `paper` (eq 1-4
# as published, for comparison). Per preset: how many scanlines get a centre, the RMS
# sub-pixel error against the truth, gross errors (beyond 2 px, or a centre where the
# renderer has no stripe), whether the reported `sigma_px` is honest
# (RMS of error/sigma near 1) and the time per frame on this machine.

# %%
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
          f"{r[7]:6.1f}")

# %%
fig, axes = plt.subplots(1, 3, figsize=(16, 3.8), sharey=True)
for ax, preset in zip(axes, ("default", "fast", "paper"), strict=True):
    det = detect_stripe(img, config=StripeConfig.preset(preset))
    plot_stripe_errors(ax, det, truth_frame)
    ax.set_title(f"{preset}: " + ax.get_title())
fig.tight_layout()
plt.show()

# %% [markdown]
# ## A real image
#
# `horus_laser/laser.png` (a Ciclop scanner's webcam, a red line laser on a white bust, with
# its laser-off twin) from the shared test data, if it is present beside the checkout. The
# stripe is vertical here; the detector chooses the scan direction itself. The paper's window
# misses most of the saturated core.

# %%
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
    print(f"{REAL} is absent: skipping the real image")
