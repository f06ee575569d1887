"""What a render returns: :class:`RenderedView`, and how its true stripe centres are found.

True stripe centres are sign changes of the visible surface's signed distance to the laser
plane between two neighbouring pixel centres on the same face (along columns for a roughly
horizontal stripe, along rows otherwise), refined by regula falsi on the exact ray field and
kept where the point is inside the fan, faces the emitter and is not in shadow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lasercal.sim.render.optics import _RayField
from lasercal.sim.render.primitives import _facing, _mul, _rowdot
from lasercal.sim.render.shading import _Frame, _in_fan, _occluded

__all__ = ["RenderedView"]


@dataclass(frozen=True, eq=False)
class RenderedView:
    """One rendered image with its truth.

    Attributes
    ----------
    image : (H, W, 3) uint8, RGB
    depth_m : (H, W) float32
        z in frame C of the surface seen at each pixel centre, metres (inf where nothing).
    lit : (H, W) bool
        Pixels whose laser radiance (red, super-sampled, before speckle/blur/noise) reaches
        ``RenderConfig.lit_threshold``; all False with the laser off.
    stripe_uv_true : (M, 2) float64
        True stripe centres: for a roughly horizontal stripe, in each column ``u`` (integer) the
        sub-pixel row where the visible surface crosses the laser plane (a vertical stripe
        swaps the roles). Crossings on depth discontinuities, in shadow or out of the fan are
        left out; a column may hold more than one. Empty with the laser off.
    stripe_p_cam_true : (M, 3) float64
        The 3-D point of each true centre, frame C, metres (on the surface and on the plane).
    stripe_orientation : str
        ``"horizontal"`` or ``"vertical"``.
    corners_uv_true : (N, 2) float64 or None
        Board views: the board's inner corners in the image, OpenCV order (NaN if behind the
        camera).
    corners_in_image : (N,) bool or None
        Corners inside the image and in front of the camera.
    shadow : (H, W) bool
        Pixel centres within the sheet's 1/e^2 half-width, inside the fan and facing the
        emitter, but occluded from it (laser shadows the camera sees).
    surface_id : (H, W) int16
        Index of the primitive seen at each pixel centre (-1: nothing); see ``surface_names``.
    surface_names : tuple of str
        Name of each primitive (``"board"``, ``"floor"``, ``"box0"``, ``"cylinder1"``, ...).
    T_cam_board : (4, 4) float array or None
    T_world_cam : (4, 4) float array or None
    laser_on : bool
    """

    image: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    lit: NDArray[np.bool_]
    stripe_uv_true: NDArray[np.float64]
    stripe_p_cam_true: NDArray[np.float64]
    stripe_orientation: str
    corners_uv_true: NDArray[np.float64] | None
    corners_in_image: NDArray[np.bool_] | None
    shadow: NDArray[np.bool_]
    surface_id: NDArray[np.int16]
    surface_names: tuple[str, ...]
    T_cam_board: NDArray[np.float64] | None
    T_world_cam: NDArray[np.float64] | None
    laser_on: bool


def _no_stripe() -> tuple[NDArray, NDArray, str]:
    """The stripe truth of a view without one (laser off, or not asked for)."""
    return np.zeros((0, 2)), np.zeros((0, 3)), "horizontal"


def _stripe_truth(fr: _Frame, field: _RayField, sdist: NDArray, face_id: NDArray, pid: NDArray,
                  *, shadows: bool) -> tuple[NDArray, NDArray, str]:
    """True stripe centres: sign changes of the sheet distance along columns (or rows).

    ``sdist`` and ``face_id`` are the sheet distance and face id of every pixel centre's hit,
    ``pid`` (H, W) its primitive; returns the centres (M, 2), their points (M, 3) in frame C,
    and the orientation.
    """
    H, W = field.camera.height, field.camera.width
    n_cam = fr.R_S_cam.T @ fr.n
    vertical = abs(n_cam[0]) > abs(n_cam[1])
    s = sdist.reshape(H, W)
    face = face_id.reshape(H, W)
    if vertical:
        s, face = s.T, face.T
    with np.errstate(invalid="ignore"):
        rows = np.flatnonzero(np.any(np.abs(s) < 0.05, axis=1))  # the sheet's neighbourhood
    r0, r1 = (rows[0], rows[-1] + 1) if rows.size else (0, 0)
    s_, face_ = s[r0:r1 + 1], face[r0:r1 + 1]
    same = (face_[:-1] >= 0) & (face_[:-1] == face_[1:])
    with np.errstate(invalid="ignore"):
        cross = same & ((s_[:-1] * s_[1:] < 0) | (s_[:-1] == 0))
    i_row, i_col = np.nonzero(cross)
    i_row = i_row + r0
    s_lo = s[i_row, i_col].astype(np.float64)
    s_hi = s[i_row + 1, i_col].astype(np.float64)
    pidT = pid.T if vertical else pid
    prim_of = pidT[i_row, i_col]
    uv_lo = np.column_stack([i_col, i_row]).astype(np.float64)
    if vertical:
        uv_lo = uv_lo[:, ::-1]
    step = np.array([1.0, 0.0]) if vertical else np.array([0.0, 1.0])
    uv, p_S, ok = _refine_crossings(fr, field, uv_lo, step, prim_of, s_lo, s_hi)
    ok &= _stripe_eligible(fr, p_S, prim_of, shadows=shadows)
    p_cam = _mul(p_S[ok] - fr.o, fr.R_S_cam)
    order = np.lexsort((uv[ok, 1], uv[ok, 0])) if not vertical else np.lexsort(
        (uv[ok, 0], uv[ok, 1]))
    return uv[ok][order], p_cam[order], "vertical" if vertical else "horizontal"


def _sdist_at(fr: _Frame, field: _RayField, uv: NDArray, prim_of: NDArray
              ) -> tuple[NDArray, NDArray]:
    """Sheet distance (NaN: the ray misses its primitive) and hit point of sub-pixel rays."""
    d = _mul(field.rays_at(uv), fr.R_S_cam.T)
    t = np.full(len(uv), np.inf)
    for i in np.unique(prim_of):
        m = prim_of == i
        t[m] = fr.prims[i].intersect(fr.o, d[m])
    p = fr.o + np.where(np.isfinite(t), t, 0)[:, None] * d
    s = _mul(p - fr.e, fr.n)
    return np.where(np.isfinite(t), s, np.nan), p


def _refine_crossings(fr: _Frame, field: _RayField, uv_lo: NDArray, step: NDArray,
                      prim_of: NDArray, sa: NDArray, sb: NDArray
                      ) -> tuple[NDArray, NDArray, NDArray]:
    """Regula falsi along the scan line, from the bracket ``sa``, ``sb`` at two centres."""
    a = np.zeros(len(uv_lo))
    b = np.ones(len(uv_lo))
    x, sx, p = a, sa, np.zeros((len(uv_lo), 3))
    for _ in range(8):
        with np.errstate(invalid="ignore", divide="ignore"):
            x = np.clip(a - sa * (b - a) / (sb - sa), 0.0, 1.0)
        # a bracket end where the ray missed the surface (NaN) or a flat bracket (0 / 0):
        # bisect instead; such a crossing ends with a NaN distance and is dropped below
        x = np.where(np.isfinite(x), x, 0.5 * (a + b))
        sx, p = _sdist_at(fr, field, uv_lo + x[:, None] * step, prim_of)
        if not np.any(np.abs(np.nan_to_num(sx, nan=0.0)) > 1e-9):
            break
        left = np.sign(sx) == np.sign(sa)
        a, sa = np.where(left, x, a), np.where(left, sx, sa)
        b, sb = np.where(left, b, x), np.where(left, sb, sx)
    ok = np.isfinite(sx) & (np.abs(np.nan_to_num(sx, nan=1.0)) < 1e-7)
    return uv_lo + x[:, None] * step, p, ok


def _stripe_eligible(fr: _Frame, p: NDArray, prim_of: NDArray, *, shadows: bool) -> NDArray:
    """Inside the fan, facing the emitter, not in shadow (when shadows are rendered)."""
    if len(p) == 0:
        return np.zeros(0, bool)
    normal = np.zeros_like(p)
    d = p - fr.o
    for i in np.unique(prim_of):
        m = prim_of == i
        normal[m] = fr.prims[i].surface(p[m], d[m])[0]
    normal = _facing(normal, d)
    q = p - fr.e
    ok = _in_fan(fr, q) & (_rowdot(normal, -q) > 0)
    if shadows:
        ok &= ~_occluded(fr, q)
    return ok
