"""Refine the laser plane in the image: stripe centres against the predicted stripe line.

Where a board meets the sheet is a 3-D line; its image (in the undistorted pixel image) is a
straight line, and each observed stripe centre's perpendicular distance from it is a residual in
pixels, the unit the detector's noise is in. :func:`refine_plane_image_space` minimises these
jointly with the board poses (their corners enter with their own weight), with optional per-pose
random effects (a whole stripe offset and sloped), and returns the plane's covariance with the
noise inflated by the residuals' correlation along the stripe. :func:`refine_plane_fixed_poses`
is the quick plane-only refit that :mod:`lasercal.calib.plane_uncertainty` repeats.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from lasercal.calib.stripe_points import BoardPose, StripePoints
from lasercal.camera import Camera
from lasercal.frames import T_from_rvec_tvec
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard

__all__ = [
    "PlaneRefinement",
    "refine_plane_fixed_poses",
    "refine_plane_image_space",
    "stripe_line_residuals_px",
]


def _tangent_basis(n: NDArray[np.float64]) -> NDArray[np.float64]:
    """(2, 3) orthonormal vectors perpendicular to unit ``n``."""
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(n, e1)])


def _plane_from_params(x: NDArray[np.float64], n0: NDArray[np.float64],
                       basis: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    n = n0 + x[0] * basis[0] + x[1] * basis[1]
    s = np.linalg.norm(n)
    return n / s, float(x[2])


def _line_residual_px(
    n: NDArray[np.float64], k: float, R: NDArray[np.float64], t: NDArray[np.float64],
    uv_u: NDArray[np.float64], camera: Camera,
) -> NDArray[np.float64]:
    """Signed px distance of undistorted centres from the projected board/sheet line.

    The planes through the camera centre containing the line ``n.p = k, b.p = c`` have normal
    ``m = c n - k b``; its image is ``m . K^-1 [u, v, 1] = 0`` in the undistorted pixel image.
    """
    b = R[:, 2]
    m = (b @ t) * n - k * b
    mp = np.linalg.inv(camera.K).T @ m
    return (uv_u @ mp[:2] + mp[2]) / np.hypot(mp[0], mp[1])


def _undistorted_px(camera: Camera, uv: NDArray[np.float64]) -> NDArray[np.float64]:
    xy = camera.undistort(uv)
    return np.column_stack([camera.fx * xy[:, 0] + camera.cx, camera.fy * xy[:, 1] + camera.cy])


@dataclass(frozen=True)
class _Problem:
    """Everything the joint least-squares problem needs (pose-indexed lists).

    ``stripe_s``: each centre's position along its pose's stripe (undistorted px / 100, centred),
    the regressor of the per-pose random slope. ``tau``: prior std of the per-pose random line
    offset (px) and slope (px per 100 px), or None for no random effects.
    """

    camera: Camera
    obj: list[NDArray[np.float64]]
    corners: list[NDArray[np.float64]]
    stripe_uv_u: list[NDArray[np.float64]]
    stripe_w: list[NDArray[np.float64]]
    stripe_s: list[NDArray[np.float64]]
    n0: NDArray[np.float64]
    basis: NDArray[np.float64]
    joint: bool
    tau: tuple[float, float] | None

    @property
    def n_poses(self) -> int:
        return len(self.stripe_uv_u)

    def re_index(self, g: int) -> int:
        """Index of pose ``g``'s random offset in the parameter vector (slope follows)."""
        return 3 + (6 * self.n_poses if self.joint else 0) + 2 * g


def _residuals(x: NDArray[np.float64], prob: _Problem, poses0: list[NDArray[np.float64]],
               sig_c: float, sig_s: float) -> NDArray[np.float64]:
    n, k = _plane_from_params(x[:3], prob.n0, prob.basis)
    out = []
    for g, T0 in enumerate(poses0):
        if prob.joint:
            T = T_from_rvec_tvec(x[3 + 6 * g: 6 + 6 * g], x[6 + 6 * g: 9 + 6 * g])
            uv = prob.camera.project(prob.obj[g] @ T[:3, :3].T + T[:3, 3])
            out.append(((uv - prob.corners[g]) / sig_c).ravel())
        else:
            T = T0
        r = _line_residual_px(n, k, T[:3, :3], T[:3, 3], prob.stripe_uv_u[g], prob.camera)
        if prob.tau is not None:
            i = prob.re_index(g)
            r = r - x[i] - x[i + 1] * prob.stripe_s[g]
        out.append(r * prob.stripe_w[g] / sig_s)
    if prob.tau is not None:
        re = x[prob.re_index(0):].reshape(-1, 2)
        out.append((re / np.asarray(prob.tau)).ravel())
    return np.concatenate(out)


def _sparsity(prob: _Problem) -> lil_matrix:
    n_poses = prob.n_poses
    n_re = 2 * n_poses if prob.tau is not None else 0
    rows = sum((2 * len(o) if prob.joint else 0) + len(s)
               for o, s in zip(prob.obj, prob.stripe_uv_u, strict=True)) + n_re
    S = lil_matrix((rows, 3 + (6 * n_poses if prob.joint else 0) + n_re), dtype=int)
    r0 = 0
    for g in range(n_poses):
        if prob.joint:
            n_c = 2 * len(prob.obj[g])
            S[r0:r0 + n_c, 3 + 6 * g: 9 + 6 * g] = 1
            r0 += n_c
        m = len(prob.stripe_uv_u[g])
        S[r0:r0 + m, :3] = 1
        if prob.joint:
            S[r0:r0 + m, 3 + 6 * g: 9 + 6 * g] = 1
        if prob.tau is not None:
            S[r0:r0 + m, prob.re_index(g): prob.re_index(g) + 2] = 1
        r0 += m
    for j in range(n_re):
        S[r0 + j, prob.re_index(0) + j] = 1
    return S


def _split(r: NDArray[np.float64], prob: _Problem
           ) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Split a residual vector into per-pose corner and stripe parts (priors dropped)."""
    corners, stripes, i = [], [], 0
    for o, s in zip(prob.obj, prob.stripe_uv_u, strict=True):
        if prob.joint:
            corners.append(r[i:i + 2 * len(o)])
            i += 2 * len(o)
        stripes.append(r[i:i + len(s)])
        i += len(s)
    return corners, stripes


def _along(uv_u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Centred position along the points' main direction, in units of 100 px."""
    c = uv_u - uv_u.mean(axis=0)
    if len(c) < 2:
        return np.zeros(len(c))
    d = np.linalg.svd(c, full_matrices=False)[2][0]
    return c @ d / 100.0


def _tau(prob: _Problem, res: list[NDArray[np.float64]], sig_s: float) -> tuple[float, float]:
    """Method-of-moments std of the per-pose stripe offset and slope beyond pixel noise.

    Per pose, a weighted line fit of the residuals (px, against the plane fitted with the poses
    held) gives an offset and a slope with their noise variances (``sig_s``: the effective noise,
    correlation included); the excess of their mean square (corrected for the plane's 3 degrees
    of freedom) over the noise is the random effect's variance (floored at a tenth of the noise
    level, so a clean data set keeps a small prior).
    """
    off, slo, v_off, v_slo = [], [], [], []
    for r, w, s in zip(res, prob.stripe_w, prob.stripe_s, strict=True):
        A = np.column_stack([np.ones_like(s), s]) * w[:, None]
        AtA_inv = np.linalg.pinv(A.T @ A)
        coef = AtA_inv @ A.T @ (r * w)
        off.append(coef[0])
        slo.append(coef[1])
        v_off.append(AtA_inv[0, 0] * sig_s**2)
        v_slo.append(AtA_inv[1, 1] * sig_s**2)
    g = len(res)
    dof = 2 * g / max(2 * g - 3, 1)  # the plane's 3 parameters absorb part of the 2G effects
    t_off = dof * np.mean(np.square(off)) - np.mean(v_off)
    t_slo = dof * np.mean(np.square(slo)) - np.mean(v_slo)
    return (float(np.sqrt(max(t_off, 0.01 * np.mean(v_off)))),
            float(np.sqrt(max(t_slo, 0.01 * np.mean(v_slo)))))


def _correlation_factor(res: list[NDArray[np.float64]], along: list[NDArray[np.float64]],
                        max_lag: int = 8) -> float:
    """Variance inflation ``1 + 2 sum_k rho_k`` of residuals correlated along the stripe.

    The residuals of each pose are ordered along the stripe; the pooled autocorrelation at lags
    1, 2, ... is summed until it first drops to zero or below (the usual effective-sample-size
    truncation). White noise gives 1; speckle and blur shared by neighbouring columns give 2-6.
    """
    num = np.zeros(max_lag + 1)
    den = 0.0
    for r, s in zip(res, along, strict=True):
        z = r[np.argsort(s)] - np.mean(r)
        den += float(z @ z)
        for lag in range(1, min(max_lag, len(z) - 1) + 1):
            num[lag] += float(z[:-lag] @ z[lag:])
    if den <= 0:
        return 1.0
    f = 1.0
    for lag in range(1, max_lag + 1):
        rho = num[lag] / den
        if rho <= 0:
            break
        f += 2.0 * rho
    return float(f)


@dataclass(frozen=True)
class PlaneRefinement:
    """Result of :func:`refine_plane_image_space`.

    ``plane``; ``T_cam_board`` refined poses (4x4 each); ``cov_nk`` 3x3 covariance of the plane's
    local parameters (tangent offsets of the normal along ``basis`` rows, and ``k``);
    ``stripe_res_px`` per-pose residuals (px); ``sigma_stripe_px``/``sigma_corner_px`` the
    estimated noise levels; ``tau`` the per-pose random offset (px) and slope (px per 100 px);
    ``noise_correlation`` the variance inflation ``1 + 2 sum(rho_k)`` of the stripe residuals'
    correlation along the stripe, applied to the covariance.
    """

    plane: LaserPlane
    T_cam_board: list[NDArray[np.float64]]
    cov_nk: NDArray[np.float64]
    basis: NDArray[np.float64]
    stripe_res_px: list[NDArray[np.float64]]
    sigma_stripe_px: float
    sigma_corner_px: float
    tau: tuple[float, float] | None
    noise_correlation: float = 1.0


def _solve(prob: _Problem, x: NDArray[np.float64], T0: list[NDArray[np.float64]],
           sig_c: float, sig_s: float, max_nfev: int | None = None) -> Any:
    return least_squares(_residuals, x, jac_sparsity=_sparsity(prob), method="trf",
                         x_scale="jac", args=(prob, T0, sig_c, sig_s), max_nfev=max_nfev)


def refine_plane_image_space(
    plane: LaserPlane,
    points: StripePoints,
    poses: Sequence[BoardPose],
    camera: Camera,
    board: Checkerboard,
    *,
    joint: bool = True,
    random_effects: bool = True,
) -> PlaneRefinement:
    """Refine the plane by the pixel distance of stripe centres from the predicted stripe line.

    The board of pose ``g`` meets the sheet in a 3-D line whose image (in the undistorted pixel
    image) is a straight line; each observed centre's perpendicular distance from it, divided by
    the centre's ``sigma_px``, is a residual. With ``joint`` the board poses are refined too, with
    their corners' reprojection residuals, so the plane carries the poses' uncertainty. With
    ``random_effects`` each pose's stripe may also be offset and sloped as a whole (a prior whose
    size is estimated from the data): sub-pixel centre bias that is common to a pose (pixel
    locking on a narrow, nearly straight stripe) then enters the covariance instead of hiding in
    it. Residual groups are weighted by their own RMS (estimated, then re-solved).

    Parameters
    ----------
    plane : LaserPlane
        Start (e.g. :func:`fit_laser_plane`).
    points : StripePoints
        Inlier stripe centres; ``pose_id`` indexes ``poses``.
    poses : sequence of BoardPose
    camera : Camera
    board : Checkerboard
    joint : bool
    random_effects : bool

    Returns
    -------
    PlaneRefinement
    """
    n_poses = len(poses)
    prob, x = _problem(plane, points, poses, camera, board, joint)
    T0 = [p.T_cam_board for p in poses]
    sig_c = float(np.sqrt(np.mean([p.reproj_rms_px**2 for p in poses]) / 2)) or 0.1
    x, sig_c, sig_s = _solve_reweighted(prob, x, T0, sig_c)
    if random_effects:
        prob = replace(prob, tau=_random_effect_sizes(prob, x, T0, sig_c))
        x = _solve(prob, np.concatenate([x, np.zeros(2 * n_poses)]), T0, sig_c, sig_s).x
    corr = _correlation_factor(_split(_residuals(x, prob, T0, 1.0, 1.0), prob)[1],
                               prob.stripe_s)
    # neighbouring centres share speckle and blur: the covariance uses the effective noise
    sol = _solve(prob, x, T0, sig_c, sig_s * np.sqrt(corr), max_nfev=3)
    J = sol.jac.toarray() if hasattr(sol.jac, "toarray") else np.asarray(sol.jac)
    cov = np.linalg.pinv(J.T @ J)[:3, :3]
    n, k = _plane_from_params(sol.x[:3], prob.n0, prob.basis)
    Ts = [T_from_rvec_tvec(sol.x[3 + 6 * g: 6 + 6 * g], sol.x[6 + 6 * g: 9 + 6 * g])
          for g in range(n_poses)] if joint else T0
    stripes = _split(_residuals(sol.x, replace(prob, tau=None), T0, 1.0, 1.0), prob)[1]
    res = [r / w for r, w in zip(stripes, prob.stripe_w, strict=True)]
    return PlaneRefinement(plane=LaserPlane(n=n, k=k), T_cam_board=Ts, cov_nk=cov,
                           basis=prob.basis, stripe_res_px=res, sigma_stripe_px=sig_s,
                           sigma_corner_px=sig_c, tau=prob.tau, noise_correlation=corr)


def _problem(plane: LaserPlane, points: StripePoints, poses: Sequence[BoardPose],
             camera: Camera, board: Checkerboard, joint: bool
             ) -> tuple[_Problem, NDArray[np.float64]]:
    """The least-squares problem per pose, and its start (plane, then each pose's rvec, tvec)."""
    n0 = plane.n if plane.n[1] < 0 else -plane.n
    k0 = plane.k if plane.n[1] < 0 else -plane.k
    basis = _tangent_basis(n0)
    sel = [points.pose_id == g for g in range(len(poses))]
    uv_u = _undistorted_px(camera, points.uv)
    obj = board.corners_board()
    prob = _Problem(camera=camera, obj=[obj[p.corner_valid] for p in poses],
                    corners=[p.corners_uv[p.corner_valid] for p in poses],
                    stripe_uv_u=[uv_u[s] for s in sel],
                    stripe_w=[1.0 / points.sigma_px[s] for s in sel],
                    stripe_s=[_along(uv_u[s]) for s in sel], n0=n0, basis=basis,
                    joint=joint, tau=None)
    x0 = [np.array([0.0, 0.0, k0])]
    if joint:
        for p in poses:
            x0 += [cv2.Rodrigues(p.T_cam_board[:3, :3])[0].ravel(), p.T_cam_board[:3, 3]]
    return prob, np.concatenate(x0)


def _solve_reweighted(prob: _Problem, x: NDArray[np.float64], T0: list[NDArray[np.float64]],
                      sig_c: float) -> tuple[NDArray[np.float64], float, float]:
    """Solve twice, each time weighting corners and centres by their residuals' RMS.

    Returns the solution and the corners' and centres' noise levels (px).
    """
    sig_s = 1.0
    m_s = sum(len(s) for s in prob.stripe_uv_u)
    for _ in range(2):
        x = _solve(prob, x, T0, sig_c, sig_s).x
        corners, stripes = _split(_residuals(x, prob, T0, 1.0, 1.0), prob)
        sig_s = float(np.sqrt(np.sum(np.concatenate(stripes) ** 2) / max(m_s - 3, 1)))
        if prob.joint:
            # floored: no corner detector beats ~0.005 px, and exact (synthetic) corners would
            # otherwise get infinite weight
            sig_c = max(float(np.sqrt(np.sum(np.concatenate(corners) ** 2)
                                      / max(sum(2 * len(o) - 6 for o in prob.obj), 1))), 5e-3)
    return x, sig_c, sig_s


def _random_effect_sizes(prob: _Problem, x: NDArray[np.float64], T0: list[NDArray[np.float64]],
                         sig_c: float) -> tuple[float, float]:
    """Std of the per-pose stripe offset (px) and slope (px per 100 px) beyond the noise."""
    # the per-pose line errors (detector bias and pose error alike) are measured against the
    # plane fitted with the PnP poses held, where nothing but the plane can absorb them
    plane_only = replace(prob, joint=False)
    xp = _solve(plane_only, x[:3].copy(), T0, sig_c, 1.0).x
    res_p = _split(_residuals(xp, plane_only, T0, 1.0, 1.0), plane_only)[1]
    sig_p = float(np.sqrt(np.mean(np.concatenate(res_p) ** 2)))
    noise = sig_p * np.sqrt(_correlation_factor(res_p, prob.stripe_s))
    return _tau(prob, [r / w for r, w in zip(res_p, prob.stripe_w, strict=True)], noise)


def refine_plane_fixed_poses(
    start: LaserPlane,
    points: StripePoints,
    poses: Sequence[BoardPose],
    camera: Camera,
    *,
    keep: ArrayLike | None = None,
) -> LaserPlane:
    """Refine the plane alone in image space, the board poses held.

    Least squares (Levenberg-Marquardt) of the stripe centres' pixel distances from the predicted
    stripe lines, each divided by the centre's ``sigma_px``; no corners, no random effects, no
    covariance. The quick refit that the leave-one-pose-out check and the intrinsics'
    perturbation repeat (:mod:`lasercal.calib.plane_uncertainty`).

    Parameters
    ----------
    start : LaserPlane
    points : StripePoints
        ``pose_id`` indexes ``poses``.
    poses : sequence of BoardPose
        Held at their ``T_cam_board``.
    camera : Camera
    keep : (N,) bool array, optional
        The centres to fit (all by default).

    Returns
    -------
    LaserPlane
    """
    keep = np.ones(len(points.pose_id), dtype=bool) if keep is None else np.asarray(keep, bool)
    n0 = start.n if start.n[1] < 0 else -start.n
    k0 = start.k if start.n[1] < 0 else -start.k
    basis = _tangent_basis(n0)
    uv_u = _undistorted_px(camera, points.uv[keep])
    ids = points.pose_id[keep]
    w = 1.0 / points.sigma_px[keep]
    groups = [(ids == g, poses[g].T_cam_board) for g in np.unique(ids)]

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        n, k = _plane_from_params(x, n0, basis)
        return np.concatenate([w[s] * _line_residual_px(n, k, T[:3, :3], T[:3, 3], uv_u[s], camera)
                               for s, T in groups])

    sol = least_squares(fun, np.array([0.0, 0.0, k0]), method="lm")
    n, k = _plane_from_params(sol.x, n0, basis)
    return LaserPlane(n=n, k=k)


def stripe_line_residuals_px(
    plane: LaserPlane,
    points: StripePoints,
    T_cam_board: Sequence[NDArray[np.float64]],
    camera: Camera,
) -> NDArray[np.float64]:
    """Each stripe centre's signed distance from the line its board and the plane predict.

    The line where pose ``g``'s board plane meets ``plane`` is projected into the undistorted
    pixel image; each of the pose's centres, undistorted, is measured from it perpendicularly.

    Parameters
    ----------
    plane : LaserPlane
    points : StripePoints
        ``pose_id`` indexes ``T_cam_board``.
    T_cam_board : sequence of (4, 4) float arrays
        Board poses, frame B to C.
    camera : Camera

    Returns
    -------
    (N,) float array, pixels
        In the undistorted image, in ``points`` order.
    """
    uv_u = _undistorted_px(camera, points.uv)
    out = np.zeros(len(points.pose_id))
    for g, T in enumerate(T_cam_board):
        sel = points.pose_id == g
        out[sel] = _line_residual_px(plane.n, plane.k, T[:3, :3], T[:3, 3], uv_u[sel], camera)
    return out
