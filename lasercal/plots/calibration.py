"""Figures of an intrinsics calibration: per-view error, residual vectors, image coverage.

Each function takes a matplotlib ``Axes`` and an :class:`lasercal.calib.intrinsics.IntrinsicsResult`
and returns the ``Axes``; matplotlib is only touched through the ``Axes`` (no pyplot state).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from lasercal.calib.intrinsics import IntrinsicsResult

__all__ = ["plot_coverage", "plot_per_view_error", "plot_residuals"]


def plot_per_view_error(ax: Axes, result: IntrinsicsResult) -> Axes:
    """Bar chart of the RMS reprojection error of each used view, pixels.

    Parameters
    ----------
    ax : matplotlib Axes
    result : IntrinsicsResult

    Returns
    -------
    Axes
    """
    rms = result.per_view_rms_px
    x = np.arange(len(rms))
    ax.bar(x, rms, color="tab:blue")
    ax.axhline(result.rms_px, color="tab:red", lw=1, label=f"overall {result.rms_px:.3f} px")
    ax.set_xticks(x, result.view_names, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("RMS reprojection error (px)")
    ax.set_title(f"per-view error ({len(rms)} views, {len(result.dropped)} drops)")
    ax.legend(loc="upper right", fontsize=8)
    return ax


def plot_residuals(ax: Axes, result: IntrinsicsResult, *, scale: float | None = None,
                   cells: tuple[int, int] = (8, 6)) -> Axes:
    """Residual vectors (observed minus projected) at each used corner, and their cell means.

    Each corner's arrow is its residual magnified ``scale`` times, coloured by its length (the
    colour bar, pixels). The red arrows are the mean residual of the corners in each cell of a
    ``cells`` grid (:func:`lasercal.calib.intrinsics.residual_cell_means`, cells of 5 corners or
    more), magnified four times more: noise averages out there, a lens model that does not fit
    leaves a pattern.

    Parameters
    ----------
    ax : matplotlib Axes
    result : IntrinsicsResult
    scale : float, optional
        Pixels of arrow per pixel of residual; default makes the RMS residual 2 % of the width.
    cells : (int, int)
        The grid of the cell means, across and down (the residual-pattern test's).

    Returns
    -------
    Axes
    """
    from lasercal.calib.intrinsics import residual_cell_means

    uv = np.concatenate(result.corners_uv)
    res = np.concatenate(result.residuals_uv)
    w, h = result.camera.width, result.camera.height
    if scale is None:
        scale = 0.02 * w / max(result.rms_px, 1e-6)
    q = ax.quiver(uv[:, 0], uv[:, 1], res[:, 0] * scale, res[:, 1] * scale,
                  np.linalg.norm(res, axis=1), angles="xy", scale_units="xy", scale=1,
                  cmap="viridis", width=0.002)
    ax.figure.colorbar(q, ax=ax, label="|residual| (px)", shrink=0.8)
    mean, n = residual_cell_means(result.corners_uv, result.residuals_uv, (w, h), cells)
    ok = n >= 5
    cu = (np.arange(cells[0]) + 0.5) * w / cells[0] - 0.5
    cv = (np.arange(cells[1]) + 0.5) * h / cells[1] - 0.5
    gu, gv = np.meshgrid(cu, cv)
    ax.quiver(gu[ok], gv[ok], mean[ok][:, 0] * 4 * scale, mean[ok][:, 1] * 4 * scale,
              angles="xy", scale_units="xy", scale=1, color="tab:red", width=0.005,
              label=f"cell means (arrows {4 * scale:.0f}x the mean)")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"residuals (arrows {scale:.0f}x the residual; RMS {result.rms_px:.3f} px)")
    return ax


def plot_coverage(ax: Axes, result: IntrinsicsResult) -> Axes:
    """Heat map of corners per image cell: where the calibration has data.

    Parameters
    ----------
    ax : matplotlib Axes
    result : IntrinsicsResult

    Returns
    -------
    Axes
    """
    w, h = result.camera.width, result.camera.height
    im = ax.imshow(result.coverage, extent=(-0.5, w - 0.5, h - 0.5, -0.5), cmap="magma",
                   interpolation="nearest")
    for c in result.corners_uv:
        ax.plot(c[:, 0], c[:, 1], ".", ms=1, color="tab:cyan", alpha=0.5)
    ax.figure.colorbar(im, ax=ax, label="corners per cell")
    empty = float(np.mean(result.coverage == 0))
    ax.set_title(f"coverage: {100 * (1 - empty):.0f} % of cells observed")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    return ax
