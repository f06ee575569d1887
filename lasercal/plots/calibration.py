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


def plot_residuals(ax: Axes, result: IntrinsicsResult, *, scale: float | None = None) -> Axes:
    """Residual vectors (observed minus projected) at each used corner, magnified.

    Parameters
    ----------
    ax : matplotlib Axes
    result : IntrinsicsResult
    scale : float, optional
        Pixels of arrow per pixel of residual; default makes the RMS residual 2 % of the width.

    Returns
    -------
    Axes
    """
    uv = np.concatenate(result.corners_uv)
    res = np.concatenate(result.residuals_uv)
    w, h = result.camera.width, result.camera.height
    if scale is None:
        scale = 0.02 * w / max(result.rms_px, 1e-6)
    ax.quiver(uv[:, 0], uv[:, 1], res[:, 0] * scale, res[:, 1] * scale, np.linalg.norm(res, axis=1),
              angles="xy", scale_units="xy", scale=1, cmap="viridis", width=0.002)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(f"residuals x{scale:.0f} (RMS {result.rms_px:.3f} px)")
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
