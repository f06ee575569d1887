"""Figures of a laser-plane calibration: stripe residuals, leave-one-pose-out miss, known distances.

Each function takes a matplotlib ``Axes`` and a result of :mod:`lasercal.calib.laser` or
:mod:`lasercal.calib.known_distance` and returns the ``Axes``; no pyplot state is touched.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from lasercal.calib.known_distance import KnownDistanceFit
    from lasercal.calib.laser import LaserCalibration

__all__ = ["plot_known_distance_residuals", "plot_loo_miss", "plot_stripe_residuals"]


def plot_stripe_residuals(ax: Axes, result: LaserCalibration) -> Axes:
    """Each stripe centre's distance from its pose's predicted stripe line, px, against depth.

    A bent board shows as one pose's points sloping or offset; a wrong lens model as a pattern
    shared by all poses.

    Parameters
    ----------
    ax : matplotlib Axes
    result : LaserCalibration

    Returns
    -------
    Axes
    """
    pts, res = result.points, result.residual_px
    if pts is None or res is None:
        ax.set_title("no stripe residuals")
        return ax
    for g, name in enumerate(result.pose_names):
        sel = pts.pose_id == g
        ax.scatter(pts.p_cam[sel, 2], res[sel], s=3, label=Path(name).name)
    ax.axhline(0.0, color="k", lw=0.8)
    q = result.quality
    ax.set_xlabel("depth z (m)")
    ax.set_ylabel("stripe residual (px)")
    ax.set_title(f"stripe residuals: RMS {q.rms_px:.3f} px, {q.rms_mm:.3f} mm "
                 f"({q.n_poses} poses)")
    if len(result.pose_names) <= 12:
        ax.legend(fontsize=6, markerscale=3, loc="best")
    return ax


def plot_loo_miss(ax: Axes, result: LaserCalibration) -> Axes:
    """Bar chart of the leave-one-pose-out miss of each pose, px (the check without truth).

    Parameters
    ----------
    ax : matplotlib Axes
    result : LaserCalibration

    Returns
    -------
    Axes
    """
    q = result.quality
    miss = np.array([p.loo_miss_px for p in q.per_pose])
    x = np.arange(len(miss))
    ax.bar(x, miss, color="tab:orange")
    ax.axhline(q.loo_miss_px, color="tab:red", lw=1, label=f"RMS {q.loo_miss_px:.3f} px")
    ax.set_xticks(x, [Path(p.file).name for p in q.per_pose], rotation=60, ha="right",
                  fontsize=7)
    ax.set_ylabel("leave-one-out miss (px)")
    ax.set_title("stripe predicted from the other poses")
    ax.legend(loc="upper right", fontsize=8)
    return ax


def plot_known_distance_residuals(ax: Axes, fit: KnownDistanceFit) -> Axes:
    """Depth residual (mm) of each hand-measured distance in the known-distance mode.

    Parameters
    ----------
    ax : matplotlib Axes
    fit : KnownDistanceFit

    Returns
    -------
    Axes
    """
    z = np.asarray(fit.quality["distances_mm"])
    ax.stem(z, fit.residuals_mm)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("measured distance (mm)")
    ax.set_ylabel("predicted - measured (mm)")
    ax.set_title(f"known distances ({fit.model}): RMS {fit.rms_mm:.1f} mm, max {fit.max_mm:.1f} mm")
    return ax
