"""Plots of stripe detections: the centres over the image, and the error against the truth."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from lasercal.sensing.stripe import StripeDetection

if TYPE_CHECKING:  # matplotlib is imported inside the functions (an edge dependency)
    from matplotlib.axes import Axes

__all__ = ["plot_stripe", "plot_stripe_errors"]


def plot_stripe(ax: Axes, image: NDArray[np.uint8], det: StripeDetection, *,
                truth_uv: NDArray[np.float64] | None = None, lines: bool = True) -> Axes:
    """Show the image with the detected centres (and the true ones, and Hough lines).

    Parameters
    ----------
    ax : matplotlib Axes
    image : (H, W, 3) uint8 RGB or (H, W) uint8
    det : StripeDetection
    truth_uv : (M, 2) float array or None
        True centres (``RenderedView.stripe_uv_true``), drawn as a thin line of dots.
    lines : bool
        Draw the Hough segments of a ``paper`` detection.

    Returns
    -------
    Axes
    """
    ax.imshow(image, cmap="gray" if image.ndim == 2 else None, interpolation="nearest")
    if truth_uv is not None and len(truth_uv):
        ax.plot(truth_uv[:, 0], truth_uv[:, 1], ".", ms=1.0, color="tab:green", label="truth")
    if len(det):
        ax.plot(det.uv[:, 0], det.uv[:, 1], ".", ms=1.5, color="tab:cyan",
                label=f"detected ({len(det)} of {det.n_scanlines} scanlines)")
    if lines:
        for ln in det.lines:
            ax.plot([ln.uv0[0], ln.uv1[0]], [ln.uv0[1], ln.uv1[1]], "-", lw=1.0, color="yellow")
    ax.set_xlim(-0.5, image.shape[1] - 0.5)
    ax.set_ylim(image.shape[0] - 0.5, -0.5)
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title(f"stripe, {det.orientation}")
    ax.legend(loc="lower right", fontsize="small")
    return ax


def plot_stripe_errors(ax: Axes, det: StripeDetection, truth_uv: NDArray[np.float64], *,
                       clip_px: float = 2.0) -> Axes:
    """Centre error against the truth per scanline, with the reported +-sigma band.

    Each centre is compared with the nearest true centre on its scanline; errors beyond
    ``clip_px`` are drawn at the clip value in red (the outliers the accuracy figures count).

    Parameters
    ----------
    ax : matplotlib Axes
    det : StripeDetection
    truth_uv : (M, 2) float array
        True centres, same orientation as ``det``.
    clip_px : float
        Vertical range of the plot, pixels.

    Returns
    -------
    Axes
    """
    col_s, col_c = (0, 1) if det.orientation == "horizontal" else (1, 0)
    t_scan = np.round(truth_uv[:, col_s]).astype(int)
    err = np.full(len(det), np.nan)
    for j, (s, c) in enumerate(zip(det.scanline, det.centre, strict=True)):
        cand = truth_uv[t_scan == s, col_c]
        if cand.size:
            err[j] = (c - cand)[np.argmin(np.abs(c - cand))]
    out = ~(np.abs(err) <= clip_px)
    ax.fill_between(det.scanline, -det.sigma_px, det.sigma_px, step="mid", alpha=0.3,
                    color="tab:blue", label="+-sigma_px (reported)")
    ax.plot(det.scanline[~out], err[~out], ".", ms=2, color="k", label="error")
    ax.plot(det.scanline[out], np.clip(np.nan_to_num(err[out], nan=clip_px), -clip_px, clip_px),
            "x", color="tab:red", label=f"beyond {clip_px:g} px or no truth")
    good = err[~out]
    rms = float(np.sqrt(np.mean(good**2))) if good.size else float("nan")
    ax.set_ylim(-clip_px * 1.05, clip_px * 1.05)
    ax.set_xlabel("scanline (px)")
    ax.set_ylabel("detected - true (px)")
    ax.set_title(f"RMS {rms:.3f} px, {np.count_nonzero(out)} beyond {clip_px:g} px")
    ax.legend(loc="upper right", fontsize="small")
    return ax
