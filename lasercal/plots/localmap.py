"""Plots of the local map: bird's-eye view (paper Fig. 5, 12-14), fused map, error vs range.

Each function takes a matplotlib ``Axes`` and a result and returns the ``Axes``; matplotlib is
imported by the caller (these functions only call ``Axes`` methods), never ``plt.show()``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from lasercal.sensing.localmap import FrameMap

if TYPE_CHECKING:
    from lasercal.sensing.reconstruct import Reconstruction

__all__ = ["plot_birdseye", "plot_error_vs_range", "plot_world_map"]


def plot_birdseye(ax: Any, fm: FrameMap | None, *, title: str | None = None) -> Any:
    """Top view of one frame's local map, robot frame: forward up, left to the left.

    Floor returns grey, obstacle returns coloured per obstacle, each obstacle's extent as a bar
    at its nearest distance (a cut side drawn dashed), the free range as an arc, the robot at
    the origin.

    Parameters
    ----------
    ax : matplotlib Axes
    fm : FrameMap or None
        None draws an empty frame.
    title : str, optional

    Returns
    -------
    matplotlib Axes
    """
    ax.plot([0], [0], marker="^", color="k", markersize=10, linestyle="none", label="robot")
    if fm is not None and len(fm.points_robot):
        p, fl = fm.points_robot, fm.point_floor
        ax.scatter(-p[fl, 1], p[fl, 0], s=2, color="0.6", label="floor")
        ax.scatter(-p[~fl, 1], p[~fl, 0], s=3, color="tab:red", label="obstacle points")
    if fm is not None:
        for i, o in enumerate(fm.obstacles):
            c = f"C{i % 10}"
            ax.plot([-o.left_m, -o.right_m], [o.near_m, o.near_m], color=c, linewidth=3,
                    label="obstacle at its nearest (w: width)" if i == 0 else None)
            for y, cut in ((o.left_m, o.left_cut), (o.right_m, o.right_cut)):
                ax.plot([-y, -y], [0, o.near_m], color=c, linewidth=0.8,
                        linestyle="--" if cut else ":")
        for x, y, lift, width in _width_labels(fm.obstacles):
            ax.annotate(f"w {width:.2f} m", (x, y), textcoords="offset points",
                        xytext=(0, 6 + lift), ha="center", fontsize=8)
        if np.isfinite(fm.free_range_m):
            b = np.linspace(fm.scan_bearing_rad.min(), fm.scan_bearing_rad.max(), 100)
            ax.plot(-fm.free_range_m * np.sin(b), fm.free_range_m * np.cos(b), color="tab:green",
                    linewidth=0.8, label=f"free range {fm.free_range_m:.2f} m")
    ax.set_xlabel("right  <-  robot y (m)  ->  left   [plotted as -y]")
    ax.set_ylabel("forward x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(title or ("local map" if fm is None else f"local map, frame {fm.frame}"))
    return ax


def _width_labels(obstacles: Any) -> list[tuple[float, float, float, float]]:
    """Each obstacle's width label: plot x, y, lift (points) and width (m).

    A label within 0.15 m across and 0.3 m in range of the previous one (left to right) is
    lifted 10 points above it, so that neighbouring labels do not overlap.
    """
    out: list[tuple[float, float, float, float]] = []
    for o in sorted(obstacles, key=lambda o: -(o.left_m + o.right_m)):
        x, y, lift = -(o.left_m + o.right_m) / 2, o.near_m, 0.0
        if out and abs(x - out[-1][0]) < 0.15 and abs(y - out[-1][1]) < 0.3:
            lift = out[-1][2] + 10.0
        out.append((x, y, lift, o.width_m))
    return out


def plot_world_map(ax: Any, rec: Reconstruction, *, title: str | None = None) -> Any:
    """Top view of the fused map: occupancy grid, map points and robot poses, world frame.

    Parameters
    ----------
    ax : matplotlib Axes
    rec : lasercal.sensing.reconstruct.Reconstruction
    title : str, optional

    Returns
    -------
    matplotlib Axes
    """
    g = rec.occupancy
    h, w = g.cells.shape
    extent = (g.origin_xy[0], g.origin_xy[0] + w * g.resolution_m,
              g.origin_xy[1], g.origin_xy[1] + h * g.resolution_m)
    ax.imshow(g.image(), cmap="gray", vmin=0, vmax=255, extent=extent, interpolation="nearest")
    if len(rec.map_points):
        ax.scatter(rec.map_points[:, 0], rec.map_points[:, 1], s=1, color="tab:red",
                   label="fused map")
    poses = rec.path
    if len(poses):
        ax.plot(poses[:, 0], poses[:, 1], color="tab:blue", linewidth=1, label="robot")
        ax.quiver(poses[-1:, 0], poses[-1:, 1], np.cos(poses[-1:, 2]), np.sin(poses[-1:, 2]),
                  color="tab:blue", scale=20)
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_aspect("equal")
    ax.legend(loc="lower right", fontsize=7)
    frame = "world frame" if rec.poses_used else "robot frame, no poses"
    ax.set_title(title or f"fused map and occupancy ({frame})")
    return ax


def plot_error_vs_range(ax: Any, z_true: ArrayLike, z_err: ArrayLike, *,
                        bins: ArrayLike = (0.3, 0.5, 1.0, 2.0),
                        theory: ArrayLike | None = None, label: str = "measured") -> Any:
    """Relative depth error against range, with the per-bin RMS beside the theory.

    Parameters
    ----------
    ax : matplotlib Axes
    z_true : (N,) float array, metres
    z_err : (N,) float array, metres
        ``z - z_true``.
    bins : float array, metres
        Range bin edges for the RMS markers.
    theory : (N,) float array, metres, optional
        Theoretical depth std at each point (``z^2 sigma_v / (f d)``), drawn as a line.
    label : str

    Returns
    -------
    matplotlib Axes
    """
    z = np.asarray(z_true, dtype=float)
    e = np.asarray(z_err, dtype=float)
    edges = np.asarray(bins, dtype=float)
    ax.scatter(z, 100 * np.abs(e) / z, s=1, alpha=0.3, label=f"|error| ({label})")
    mid, rms = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = (z >= lo) & (z < hi)
        if m.any():
            mid.append(0.5 * (lo + hi))
            rms.append(100 * np.sqrt(np.mean((e[m] / z[m]) ** 2)))
    ax.plot(mid, rms, "o-", color="k", label=f"RMS per bin ({label})")
    if theory is not None:
        t = np.asarray(theory, dtype=float)
        order = np.argsort(z)
        ax.plot(z[order], 100 * t[order] / z[order], color="tab:orange",
                label="theory z sigma_v / (f d)")
    ax.set_xlabel("range z (m)")
    ax.set_ylabel("relative depth error (%)")
    ax.set_yscale("log")
    ax.grid(True, which="both", linewidth=0.3)
    ax.legend(fontsize=7)
    return ax
