"""Calibrate the laser plane from images of its stripe on a checkerboard (paper eq 10-14).

Each pose gives the board's pose from its corners (refined PnP) and the stripe's sub-pixel centres.
Stripe centres inside the board's pattern are undistorted and back-projected onto the board plane:
3-D points of the laser sheet in frame C. The plane comes from RANSAC (residual: the distance to
the sampled plane) and total least squares on the inliers, then an image-space refinement that
minimises the pixel distance between the observed stripe centres and the projected line where the
board meets the sheet, jointly with the board poses (their corners enter with their own weight).
A leave-one-pose-out check predicts each pose's stripe from a plane fitted without it: the figure a
user without ground truth sees. Standard errors come from the joint fit's covariance, made honest
for real detectors: neighbouring stripe centres share blur and speckle (the residuals' correlation
along the stripe inflates the noise), and each pose's stripe may be offset and sloped as a whole
(random effects sized from the scatter between poses); the intrinsics' covariance can be added.
Tilt ``alpha``, baseline ``d`` and roll are read off per ``paper-notes.md``. The no-checkerboard
(known-distance) mode is in :mod:`lasercal.calib.known_distance`.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from lasercal.calib.board import BoardConfig, detect_board
from lasercal.camera import Camera
from lasercal.errors import ConfigError, DegenerateGeometryError, InputImageError, LasercalWarning
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard
from lasercal.sensing.images import expand_inputs, load_image, pair_twins
from lasercal.sensing.stripe import StripeConfig, detect_stripe

__all__ = [
    "BoardPose",
    "StripeObservation",
    "calibrate_laser_observations",
    "stripe_points_on_board_plane",
    "LaserCalibConfig",
    "LaserCalibration",
    "PlaneFit",
    "PlaneRefinement",
    "StripeImage",
    "StripePoints",
    "board_pose_from_corners",
    "fit_laser_plane",
    "calibrate_laser",
    "check_plane_geometry",
    "corners_clear_of_stripe",
    "refine_plane_image_space",
    "leave_one_pose_out",
    "plane_params_cov",
    "stripe_board_poses",
    "stripe_points_on_board",
]

_DEG = 180.0 / np.pi


# --------------------------------------------------------------------------------------------
# Data types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LaserCalibConfig:
    """Tunables of the laser-plane calibration.

    Parameters
    ----------
    inlier_tol_m : float
        RANSAC inlier distance to the sampled plane, metres.
    ransac_iterations : int
        RANSAC samples (three points from three different poses when possible).
    max_reproj_px : float
        Poses whose refined-PnP corner RMS exceeds this are rejected, pixels.
    min_poses : int
        Fewest usable poses; three non-collinear stripe segments determine a plane, more give a
        leave-one-out check and honest errors.
    min_points_per_pose : int
        A pose with fewer stripe centres on the board is skipped ("stripe misses the board").
    white_only : bool
        Keep only stripe centres on white squares (the stripe on black squares is ~17x dimmer and
        its centre is biased where it crosses a square edge).
    edge_guard_m : float
        Stripe centres closer than this to a square edge (and to the pattern's border) are dropped.
    refine : {"joint", "plane", "none"}
        Image-space refinement: jointly with the board poses, of the plane only, or none (TLS).
    random_effects : bool
        Model a per-pose offset and slope of the stripe centres (common sub-pixel bias) as random
        effects whose size is estimated from the data; they widen the covariance honestly.
    min_span_m : float
        Refuse when the stripe points' RMS spread across their main direction is below this:
        they lie near one 3-D line and do not determine a plane.
    min_depth_range_m : float
        Warn when the poses' mean depths span less than this.
    loo_warn_px : float
        Warn about a pose whose leave-one-out miss exceeds this and 3x the median (bent board?).
    twin_suffixes : (str, str)
        File-stem suffixes of the laser-on and laser-off twins.
    stripe : lasercal.sensing.stripe.StripeConfig or None
        Stripe detector settings (its defaults when None).
    board : lasercal.calib.board.BoardConfig or None
        Board detector settings (its defaults when None).
    """

    inlier_tol_m: float = 0.5e-3
    ransac_iterations: int = 400
    max_reproj_px: float = 1.0
    min_poses: int = 3
    min_points_per_pose: int = 20
    white_only: bool = True
    edge_guard_m: float = 1.5e-3
    refine: Literal["joint", "plane", "none"] = "joint"
    random_effects: bool = True
    min_span_m: float = 5e-3
    min_depth_range_m: float = 0.1
    loo_warn_px: float = 0.5
    twin_suffixes: tuple[str, str] = ("_on", "_off")
    stripe: StripeConfig | None = None
    board: BoardConfig | None = None


@dataclass(frozen=True)
class StripeImage:
    """One stripe pose held in memory: the laser-on image and optionally its laser-off twin.

    ``image`` alone must show both the board and the stripe; with ``off`` the board pose comes from
    ``off`` and the stripe from ``image`` minus ``off``. Images are (H, W, 3) uint8 RGB or (H, W).
    """

    name: str
    image: NDArray[np.uint8]
    off: NDArray[np.uint8] | None = None


@dataclass(frozen=True)
class BoardPose:
    """A board's pose from its corners: ``T_cam_board`` (4x4, B to C), corners and PnP RMS.

    ``corner_valid`` (N,) bool: the corners the pose used (single images drop those the stripe
    may have moved).
    """

    T_cam_board: NDArray[np.float64]
    corners_uv: NDArray[np.float64]
    reproj_rms_px: float
    corner_valid: NDArray[np.bool_]


@dataclass(frozen=True)
class StripePoints:
    """Stripe centres on boards: 3-D points in frame C with their pose and pixel.

    ``p_cam`` (N, 3) metres, frame C; ``pose_id`` (N,) int; ``uv`` (N, 2) observed (distorted)
    pixels; ``sigma_px`` (N,) relative std of each centre (ones when the detector gave none).
    """

    p_cam: NDArray[np.float64]
    pose_id: NDArray[np.int_]
    uv: NDArray[np.float64]
    sigma_px: NDArray[np.float64]

    @classmethod
    def concat(cls, parts: Sequence[StripePoints]) -> StripePoints:
        """Stack several poses' points (each keeps its own ``pose_id``)."""
        return cls(
            p_cam=np.concatenate([p.p_cam for p in parts]).reshape(-1, 3),
            pose_id=np.concatenate([p.pose_id for p in parts]).astype(int),
            uv=np.concatenate([p.uv for p in parts]).reshape(-1, 2),
            sigma_px=np.concatenate([p.sigma_px for p in parts]),
        )


@dataclass(frozen=True)
class PlaneFit:
    """A plane fitted to 3-D stripe points (RANSAC then TLS).

    ``inlier`` (N,) bool; ``rms_mm``/``max_mm`` are the inliers' distances to the plane;
    ``singular_values`` (3,) of the centred inliers, metres (RMS spread along each axis).
    """

    plane: LaserPlane
    inlier: NDArray[np.bool_]
    rms_mm: float
    max_mm: float
    singular_values: NDArray[np.float64]


@dataclass(frozen=True)
class LaserCalibration:
    """Result of :func:`calibrate_laser`.

    ``plane``: the laser plane in frame C; ``cov``: 3x3 covariance of (tilt_rad, baseline_m,
    roll_rad), sampling error only; ``quality``: JSON-able figures (see :func:`calibrate_laser`);
    ``skipped``: (file, reason) per rejected pose; ``points``: the stripe points used;
    ``residual_px`` (N,): each used centre's distance from its pose's predicted stripe line
    (px, refined poses); ``pose_names``: the used poses, in ``points.pose_id`` order.
    """

    plane: LaserPlane
    cov: NDArray[np.float64]
    quality: dict[str, Any]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    n_poses_used: int = 0
    points: StripePoints | None = None
    residual_px: NDArray[np.float64] | None = None
    pose_names: tuple[str, ...] = ()


# --------------------------------------------------------------------------------------------
# Pose and stripe points
# --------------------------------------------------------------------------------------------


def _rt_to_T(rvec: NDArray[np.float64], tvec: NDArray[np.float64]) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]
    T[:3, 3] = np.ravel(tvec)
    return T


def board_pose_from_corners(
    corners_uv: ArrayLike, camera: Camera, board: Checkerboard, *,
    valid: ArrayLike | None = None,
) -> BoardPose:
    """Board pose from its detected inner corners: ``cv2.solvePnP`` then ``solvePnPRefineLM``.

    Parameters
    ----------
    corners_uv : (cols*rows, 2) float array, pixels, OpenCV order
    camera : Camera
    board : Checkerboard
    valid : (cols*rows,) bool array, optional
        Corners to use (all by default); at least 6.

    Returns
    -------
    BoardPose
        ``T_cam_board`` maps board frame B to C; ``reproj_rms_px`` is the corners' RMS residual.

    Raises
    ------
    ValueError
        If the number of corners does not match the board, or fewer than 6 are valid.
    """
    uv_all = np.asarray(corners_uv, dtype=np.float64).reshape(-1, 2)
    obj_all = board.corners_board()
    if uv_all.shape[0] != obj_all.shape[0]:
        raise ConfigError(f"corners_uv: {uv_all.shape[0]} corners, board has {obj_all.shape[0]}")
    keep = np.ones(len(uv_all), bool) if valid is None else np.asarray(valid, bool).ravel()
    if keep.shape != (len(uv_all),) or keep.sum() < 6:
        raise ConfigError(f"valid: need a mask of {len(uv_all)} with at least 6 True")
    uv, obj = uv_all[keep], obj_all[keep]
    ok, rvec, tvec = cv2.solvePnP(obj, uv, camera.K, camera.dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise DegenerateGeometryError("solvePnP failed on the board corners")
    rvec, tvec = cv2.solvePnPRefineLM(obj, uv, camera.K, camera.dist, rvec, tvec)
    T = _rt_to_T(rvec, tvec)
    res = camera.project(obj @ T[:3, :3].T + T[:3, 3]) - uv
    rms = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
    return BoardPose(T_cam_board=T, corners_uv=uv_all, reproj_rms_px=rms, corner_valid=keep)


def _on_board_mask(
    q: NDArray[np.float64], board: Checkerboard, config: LaserCalibConfig
) -> NDArray[np.bool_]:
    """Board-frame points inside the pattern, away from square edges, on white squares if asked."""
    s, g = board.square_m, config.edge_guard_m
    x, y = q[:, 0], q[:, 1]
    inside = (x >= -s + g) & (x <= board.cols * s - g) & (y >= -s + g) & (y <= board.rows * s - g)
    fx, fy = np.mod(x, s), np.mod(y, s)
    away = (fx >= g) & (fx <= s - g) & (fy >= g) & (fy <= s - g)
    keep = inside & away
    if config.white_only:
        dark = (np.floor(x / s) + np.floor(y / s)) % 2 == 0
        keep &= ~dark
    return keep


def stripe_points_on_board(
    uv: ArrayLike,
    camera: Camera,
    board: Checkerboard,
    T_cam_board: ArrayLike,
    *,
    pose_id: int = 0,
    sigma_px: ArrayLike | None = None,
    config: LaserCalibConfig = LaserCalibConfig(),  # noqa: B008 (frozen, immutable)
) -> StripePoints:
    """Stripe centres inside the board's pattern, back-projected onto the board plane.

    The pixels are undistorted with the camera's model (rays ``Camera.rays``) and intersected with
    the board plane ``b . p = b . t`` (``b`` the board's z axis in C): ``p = (b.t / b.r) r``.
    Centres outside the printed pattern, near square edges, or (``config.white_only``) on black
    squares are dropped; what remains are points of the laser sheet in frame C.

    Parameters
    ----------
    uv : (N, 2) float array, pixels
        Sub-pixel stripe centres as detected (distorted image).
    camera : Camera
    board : Checkerboard
    T_cam_board : (4, 4) float array
        Board pose, frame B to C.
    pose_id : int
        Index stored with every point.
    sigma_px : (N,) float array, optional
        Detector's std of each centre; ones if omitted.
    config : LaserCalibConfig

    Returns
    -------
    StripePoints
        Only the kept centres.

    Examples
    --------
    >>> cam = Camera.ideal(640, 480, f=600.0)
    >>> T = np.eye(4); T[:3, 3] = (-0.1375, -0.0625, 0.5)  # pixel on a white square
    >>> pts = stripe_points_on_board([[319.5, 239.5]], cam, Checkerboard(), T)
    >>> pts.p_cam.round(6).tolist()
    [[0.0, 0.0, 0.5]]
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    T = np.asarray(T_cam_board, dtype=np.float64)
    sig = np.ones(len(uv)) if sigma_px is None else np.asarray(sigma_px, dtype=np.float64).ravel()
    if sig.shape[0] != uv.shape[0]:
        raise ConfigError(f"sigma_px: {sig.shape[0]} values for {uv.shape[0]} centres")
    rays = camera.rays(uv) if len(uv) else np.zeros((0, 3))
    b, t = T[:3, 2], T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (b @ t) / (rays @ b)
    front = np.isfinite(lam) & (lam > 0)
    p = lam[:, None] * rays
    q = (p - t) @ T[:3, :3]
    keep = front & np.all(np.isfinite(q), axis=1)
    keep[keep] = _on_board_mask(q[keep], board, config)
    n = int(keep.sum())
    return StripePoints(p_cam=p[keep], pose_id=np.full(n, pose_id, dtype=int), uv=uv[keep],
                        sigma_px=sig[keep])


# --------------------------------------------------------------------------------------------
# Plane fit: RANSAC + TLS, degeneracy
# --------------------------------------------------------------------------------------------


def _tls_plane(p: NDArray[np.float64]) -> tuple[LaserPlane, NDArray[np.float64]]:
    """Total-least-squares plane (SVD of the centred points) and the RMS spread per axis."""
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    n = vt[2]
    return LaserPlane(n=n, k=float(n @ c)), s / np.sqrt(len(p))


def check_plane_geometry(
    points_cam: ArrayLike,
    pose_id: ArrayLike,
    *,
    min_span_m: float = 5e-3,
    min_depth_range_m: float = 0.1,
) -> NDArray[np.float64]:
    """Refuse stripe points that span no plane; warn when the poses cover a narrow depth range.

    The plane is determined when the points spread in two directions. From the singular values of
    the centred points (RMS spread along the principal axes, metres): if the second is below
    ``min_span_m`` the points lie near one 3-D line (for instance every pose at the same depth and
    tilt). Parallel boards at different depths are fine.

    Parameters
    ----------
    points_cam : (N, 3) float array, metres, frame C
    pose_id : (N,) int array
    min_span_m : float
    min_depth_range_m : float

    Returns
    -------
    (3,) float array
        RMS spread along the principal axes, metres, decreasing.

    Raises
    ------
    DegenerateGeometryError
        Naming the spreads and what to capture instead.
    """
    p = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    ids = np.asarray(pose_id).ravel()
    if len(p) < 3:
        raise DegenerateGeometryError(f"only {len(p)} stripe points; need stripes on 3+ poses")
    spread = _tls_plane(p)[1]
    if spread[1] < min_span_m:
        raise DegenerateGeometryError(
            f"stripe points of {len(np.unique(ids))} poses lie near one 3-D line (RMS spread "
            f"{spread[1] * 1e3:.2f} mm across it, {spread[0] * 1e3:.1f} mm along it): the laser "
            "plane is not determined; capture poses at different distances (e.g. 0.35 to 0.75 m) "
            "and tilt the board between poses")
    depth = np.array([p[ids == i, 2].mean() for i in np.unique(ids)])
    if depth.max() - depth.min() < min_depth_range_m:
        warnings.warn(
            f"stripe poses cover only {(depth.max() - depth.min()) * 1e3:.0f} mm of depth "
            f"({depth.min():.2f}-{depth.max():.2f} m): the plane's tilt is weakly determined; add "
            "poses nearer and farther", LasercalWarning, stacklevel=2)
    return spread


def _ransac_samples(ids: NDArray[np.int_], n_iter: int, rng: np.random.Generator
                    ) -> NDArray[np.int_]:
    """(n_iter, 3) point indices, three different poses per sample when there are three."""
    poses = np.unique(ids)
    by_pose = [np.flatnonzero(ids == i) for i in poses]
    k = min(3, len(poses))
    out = np.empty((n_iter, 3), dtype=int)
    for j in range(n_iter):
        chosen = rng.choice(len(poses), size=k, replace=False)
        picks = [by_pose[chosen[m % k]] for m in range(3)]
        out[j] = [rng.choice(pk) for pk in picks]
    return out


def fit_laser_plane(
    points_cam: ArrayLike,
    pose_id: ArrayLike,
    *,
    inlier_tol_m: float = 0.5e-3,
    n_iter: int = 400,
    min_span_m: float = 5e-3,
    rng: int | np.random.Generator | None = None,
) -> PlaneFit:
    """Fit the laser plane to 3-D stripe points: RANSAC, then total least squares on the inliers.

    RANSAC samples three points from three different poses (points of one pose lie on one line)
    and scores the sampled plane by its inliers, measured as the perpendicular distance to *that*
    plane. The inliers are then fitted by SVD (TLS, not ``z = ax + by + c``, which breaks down for
    a sheet that nearly contains the optical axis), re-selected against the TLS plane and refitted.

    Parameters
    ----------
    points_cam : (N, 3) float array, metres, frame C
    pose_id : (N,) int array
    inlier_tol_m : float
        Inlier distance, metres.
    n_iter : int
        RANSAC samples.
    min_span_m : float
        Degeneracy threshold, see :func:`check_plane_geometry`.
    rng : int, Generator or None

    Returns
    -------
    PlaneFit

    Raises
    ------
    DegenerateGeometryError
        If the points span no plane.

    Notes
    -----
    Plane of eq 11-14 in the general form ``n . p = k`` (paper-notes).

    Examples
    --------
    >>> g = np.random.default_rng(0)
    >>> truth = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    >>> z = np.repeat([0.4, 0.6, 0.8], 50); x = g.uniform(-0.1, 0.1, 150)
    >>> p = np.column_stack([x, 0.06 + z * np.tan(np.deg2rad(5.0)), z])
    >>> fit = fit_laser_plane(p, np.repeat([0, 1, 2], 50), rng=0)
    >>> round(float(np.rad2deg(fit.plane.tilt)), 6), round(fit.plane.baseline, 6)
    (5.0, 0.06)
    """
    p = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    ids = np.asarray(pose_id).astype(int).ravel()
    if ids.shape[0] != p.shape[0] or not np.all(np.isfinite(p)):
        raise ConfigError("points_cam: expected finite (N, 3) points with one pose_id each")
    check_plane_geometry(p, ids, min_span_m=min_span_m, min_depth_range_m=0.0)
    gen = np.random.default_rng(rng)
    idx = _ransac_samples(ids, n_iter, gen)
    a, b, c = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-12
    n, a = n[good] / norm[good, None], a[good]
    k = np.einsum("ij,ij->i", n, a)
    dist = np.abs(p @ n.T - k)  # (N, n_samples): distance to each sampled plane
    best = int(np.argmax((dist < inlier_tol_m).sum(axis=0)))
    inlier = dist[:, best] < inlier_tol_m
    for _ in range(2):
        plane, _ = _tls_plane(p[inlier])
        inlier = np.abs(plane.signed_distance(p)) < inlier_tol_m
    plane, spread = _tls_plane(p[inlier])
    r = plane.signed_distance(p[inlier])
    return PlaneFit(plane=plane, inlier=inlier, rms_mm=float(np.sqrt(np.mean(r**2)) * 1e3),
                    max_mm=float(np.max(np.abs(r)) * 1e3), singular_values=spread)


# --------------------------------------------------------------------------------------------
# Image-space refinement
# --------------------------------------------------------------------------------------------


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
            T = _rt_to_T(x[3 + 6 * g: 6 + 6 * g], x[6 + 6 * g: 9 + 6 * g])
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
    n0 = plane.n if plane.n[1] < 0 else -plane.n
    k0 = plane.k if plane.n[1] < 0 else -plane.k
    basis = _tangent_basis(n0)
    sel = [points.pose_id == g for g in range(n_poses)]
    uv_u = _undistorted_px(camera, points.uv)
    obj = board.corners_board()
    prob = _Problem(camera=camera, obj=[obj[p.corner_valid] for p in poses],
                    corners=[p.corners_uv[p.corner_valid] for p in poses],
                    stripe_uv_u=[uv_u[s] for s in sel],
                    stripe_w=[1.0 / points.sigma_px[s] for s in sel],
                    stripe_s=[_along(uv_u[s]) for s in sel], n0=n0, basis=basis,
                    joint=joint, tau=None)
    T0 = [p.T_cam_board for p in poses]
    x0 = [np.array([0.0, 0.0, k0])]
    if joint:
        for T in T0:
            x0 += [cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3]]
    x = np.concatenate(x0)
    sig_c = float(np.sqrt(np.mean([p.reproj_rms_px**2 for p in poses]) / 2)) or 0.1
    sig_s = 1.0
    m_s = sum(len(s) for s in prob.stripe_uv_u)
    for _ in range(2):
        x = _solve(prob, x, T0, sig_c, sig_s).x
        corners, stripes = _split(_residuals(x, prob, T0, 1.0, 1.0), prob)
        sig_s = float(np.sqrt(np.sum(np.concatenate(stripes) ** 2) / max(m_s - 3, 1)))
        if joint:
            # floored: no corner detector beats ~0.005 px, and exact (synthetic) corners would
            # otherwise get infinite weight
            sig_c = max(float(np.sqrt(np.sum(np.concatenate(corners) ** 2)
                                      / max(sum(2 * len(o) - 6 for o in prob.obj), 1))), 5e-3)
    if random_effects:
        # the per-pose line errors (detector bias and pose error alike) are measured against the
        # plane fitted with the PnP poses held, where nothing but the plane can absorb them
        plane_only = replace(prob, joint=False)
        xp = _solve(plane_only, x[:3].copy(), T0, sig_c, 1.0).x
        res_p = _split(_residuals(xp, plane_only, T0, 1.0, 1.0), plane_only)[1]
        sig_p = float(np.sqrt(np.mean(np.concatenate(res_p) ** 2)))
        noise = sig_p * np.sqrt(_correlation_factor(res_p, prob.stripe_s))
        tau = _tau(prob, [r / w for r, w in zip(res_p, prob.stripe_w, strict=True)], noise)
        prob = replace(prob, tau=tau)
        x = _solve(prob, np.concatenate([x, np.zeros(2 * n_poses)]), T0, sig_c, sig_s).x
    corr = _correlation_factor(_split(_residuals(x, prob, T0, 1.0, 1.0), prob)[1],
                               prob.stripe_s)
    # neighbouring centres share speckle and blur: the covariance uses the effective noise
    sol = _solve(prob, x, T0, sig_c, sig_s * np.sqrt(corr), max_nfev=3)
    J = sol.jac.toarray() if hasattr(sol.jac, "toarray") else np.asarray(sol.jac)
    cov = np.linalg.pinv(J.T @ J)[:3, :3]
    n, k = _plane_from_params(sol.x[:3], n0, basis)
    Ts = [_rt_to_T(sol.x[3 + 6 * g: 6 + 6 * g], sol.x[6 + 6 * g: 9 + 6 * g]) for g in
          range(n_poses)] if joint else T0
    stripes = _split(_residuals(sol.x, replace(prob, tau=None), T0, 1.0, 1.0), prob)[1]
    res = [r / w for r, w in zip(stripes, prob.stripe_w, strict=True)]
    return PlaneRefinement(plane=LaserPlane(n=n, k=k), T_cam_board=Ts, cov_nk=cov, basis=basis,
                           stripe_res_px=res, sigma_stripe_px=sig_s, sigma_corner_px=sig_c,
                           tau=prob.tau, noise_correlation=corr)


# --------------------------------------------------------------------------------------------
# Read-off, covariance, leave-one-out
# --------------------------------------------------------------------------------------------


def _readoff(n: NDArray[np.float64], k: float) -> NDArray[np.float64]:
    p = LaserPlane(n=n, k=k)
    return np.array([p.tilt, p.baseline, p.roll])


def plane_params_cov(plane: LaserPlane, cov_abk: ArrayLike, basis: ArrayLike
                     ) -> tuple[NDArray[np.float64], float]:
    """Propagate a covariance of the plane's local parameters to (tilt, baseline, roll).

    Parameters
    ----------
    plane : LaserPlane
    cov_abk : (3, 3) float array
        Covariance of (tangent a, tangent b, k): ``n = normalise(n + a e1 + b e2)``.
    basis : (2, 3) float array
        ``e1, e2``.

    Returns
    -------
    cov : (3, 3) float array
        Of (tilt_rad, baseline_m, roll_rad).
    normal_std_rad : float
        ``sqrt(trace)`` of the normal's tangent covariance: the RMS angle error of the normal.
    """
    C = np.asarray(cov_abk, dtype=np.float64)
    E = np.asarray(basis, dtype=np.float64)
    n0 = plane.n if plane.n[1] < 0 else -plane.n
    k0 = plane.k if plane.n[1] < 0 else -plane.k
    sgn = 1.0 if plane.n[1] < 0 else -1.0
    f0 = _readoff(n0, k0)
    h = 1e-7
    J = np.empty((3, 3))
    for j in range(3):
        dx = np.zeros(3)
        dx[j] = h
        n = n0 + sgn * (dx[0] * E[0] + dx[1] * E[1])
        J[:, j] = (_readoff(n / np.linalg.norm(n), k0 + sgn * dx[2]) - f0) / h
    return J @ C @ J.T, float(np.sqrt(max(np.trace(C[:2, :2]), 0.0)))


def leave_one_pose_out(
    points: StripePoints,
    poses: Sequence[BoardPose],
    T_fit: Sequence[NDArray[np.float64]],
    camera: Camera,
    start: LaserPlane,
) -> tuple[NDArray[np.float64], NDArray[np.float64], list[LaserPlane]]:
    """Fit without each pose, predict its stripe from its own board pose, measure the miss.

    For pose ``g``: refine the plane in image space on the other poses (their refined poses
    ``T_fit`` held), then measure the RMS distance of ``g``'s observed centres from the line where
    ``g``'s PnP board plane meets that plane: in pixels (image) and in mm (on the board).

    Parameters
    ----------
    points : StripePoints
    poses : sequence of BoardPose
        PnP poses (the prediction uses these, not poses refined with the stripe).
    T_fit : sequence of (4, 4) float arrays
        Poses held while refitting on the others.
    camera : Camera
    start : LaserPlane

    Returns
    -------
    miss_px, miss_mm : (n_poses,) float arrays
    planes : list of LaserPlane
        The leave-one-out planes (a jackknife over poses).
    """
    n_poses = len(poses)
    uv_u = _undistorted_px(camera, points.uv)
    miss_px, miss_mm, planes = np.zeros(n_poses), np.zeros(n_poses), []
    for g in range(n_poses):
        keep = points.pose_id != g
        held = [replace(poses[i], T_cam_board=T_fit[i]) for i in range(n_poses)]
        plane = _refine_fixed(start, points, keep, held, camera)
        planes.append(plane)
        sel = points.pose_id == g
        T = poses[g].T_cam_board
        r = _line_residual_px(plane.n, plane.k, T[:3, :3], T[:3, 3], uv_u[sel], camera)
        miss_px[g] = float(np.sqrt(np.mean(r**2)))
        p = stripe_points_on_board_plane(points.uv[sel], camera, T)
        miss_mm[g] = float(np.sqrt(np.mean(_dist_to_line_on_board(p, plane, T) ** 2)) * 1e3)
    return miss_px, miss_mm, planes


def _refine_fixed(start: LaserPlane, points: StripePoints, keep: NDArray[np.bool_],
                  poses: Sequence[BoardPose], camera: Camera) -> LaserPlane:
    """Plane-only image-space refinement on the points in ``keep`` with poses held."""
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


def stripe_points_on_board_plane(uv: ArrayLike, camera: Camera, T_cam_board: ArrayLike
                                 ) -> NDArray[np.float64]:
    """Back-project pixels onto the board's plane (no masking), (N, 3) metres, frame C."""
    T = np.asarray(T_cam_board, dtype=np.float64)
    rays = camera.rays(np.asarray(uv, dtype=np.float64).reshape(-1, 2))
    b, t = T[:3, 2], T[:3, 3]
    return ((b @ t) / (rays @ b))[:, None] * rays


def _dist_to_line_on_board(p: NDArray[np.float64], plane: LaserPlane, T: NDArray[np.float64]
                           ) -> NDArray[np.float64]:
    """Distance (metres) of points on the board plane from the board/sheet intersection line."""
    b = T[:3, 2]
    direction = np.cross(plane.n, b)
    direction /= np.linalg.norm(direction)
    across = np.cross(b, direction)  # in the board plane, perpendicular to the line
    # signed distance along `across` to the sheet: (n.p - k) / (n . across)
    return (p @ plane.n - plane.k) / (plane.n @ across)


# --------------------------------------------------------------------------------------------
# The whole calibration
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StripeObservation:
    """What one pose contributes once detected: board corners and stripe centres (pixels).

    ``corners_uv`` (cols*rows, 2) OpenCV order, or None if the board was not found; ``stripe_uv``
    (M, 2) sub-pixel centres; ``sigma_px`` (M,) or None; ``orientation`` of the stripe;
    ``corner_valid`` (cols*rows,) bool or None (all): corners trusted for the pose.
    """

    name: str
    corners_uv: NDArray[np.float64] | None
    stripe_uv: NDArray[np.float64]
    sigma_px: NDArray[np.float64] | None = None
    orientation: str = "horizontal"
    corner_valid: NDArray[np.bool_] | None = None


def _check_pose(ob: StripeObservation, camera: Camera, board: Checkerboard,
                config: LaserCalibConfig, pose_id: int) -> tuple[BoardPose, StripePoints] | str:
    """Refined PnP and stripe points of one observation, or why the pose is unusable."""
    if ob.corners_uv is None:
        return "board not found"
    n_ok = len(ob.corners_uv) if ob.corner_valid is None else int(ob.corner_valid.sum())
    if n_ok < 6:
        return f"the stripe covers the board: only {n_ok} corners clear of it"
    pose = board_pose_from_corners(ob.corners_uv, camera, board, valid=ob.corner_valid)
    if pose.reproj_rms_px > config.max_reproj_px:
        return (f"board pose rejected: corner RMS {pose.reproj_rms_px:.2f} px > "
                f"{config.max_reproj_px} px")
    pts = stripe_points_on_board(ob.stripe_uv, camera, board, pose.T_cam_board, pose_id=pose_id,
                                 sigma_px=ob.sigma_px, config=config)
    if len(pts.p_cam) < config.min_points_per_pose:
        return (f"stripe misses the board: {len(pts.p_cam)} usable centres on it (need "
                f"{config.min_points_per_pose}; centres count on white squares away from square "
                "edges: a stripe along a row of square edges has none, rotate the board a little)")
    return pose, pts


def _usable_poses(
    observations: Sequence[StripeObservation], camera: Camera, board: Checkerboard,
    config: LaserCalibConfig, skipped: list[tuple[str, str]],
) -> tuple[list[str], list[BoardPose], list[StripePoints], list[str]]:
    """PnP and stripe points per observation; rejected ones go to ``skipped`` with a warning."""
    names, poses, parts, orient = [], [], [], []
    for ob in observations:
        got = _check_pose(ob, camera, board, config, len(poses))
        if isinstance(got, str):
            skipped.append((ob.name, got))
            warnings.warn(f"{ob.name}: {got}; pose skipped", LasercalWarning, stacklevel=3)
            continue
        names.append(ob.name)
        poses.append(got[0])
        parts.append(got[1])
        orient.append(ob.orientation)
    return names, poses, parts, orient


_INTRINSIC_INDEX = {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}
_DIST_INDEX = {"k1": 0, "k2": 1, "p1": 2, "p2": 3, "k3": 4, "k4": 5, "k5": 6, "k6": 7}


def _camera_with(camera: Camera, name: str, delta: float) -> Camera:
    """The camera with one intrinsic parameter (OpenCV name) changed by ``delta``."""
    K, dist = camera.K.copy(), np.zeros(max(camera.dist.size, 5))
    dist[: camera.dist.size] = camera.dist
    if name in _INTRINSIC_INDEX:
        K[_INTRINSIC_INDEX[name]] += delta
    elif name in _DIST_INDEX:
        if _DIST_INDEX[name] >= dist.size:
            dist = np.concatenate([dist, np.zeros(8 - dist.size)])
        dist[_DIST_INDEX[name]] += delta
    else:
        raise ConfigError(f"intrinsics_names: unknown parameter {name!r}; expected fx, fy, cx, "
                         "cy, k1..k6, p1, p2")
    return Camera(K=K, dist=dist, width=camera.width, height=camera.height, name=camera.name)


def _intrinsics_cov_nk(ref: PlaneRefinement, pts: StripePoints, poses: Sequence[BoardPose],
                       camera: Camera, board: Checkerboard, names: Sequence[str],
                       cov_int: NDArray[np.float64]) -> NDArray[np.float64]:
    """The plane's (a, b, k) covariance due to the intrinsics' own: ``J C J^T``.

    ``J`` by central differences at +-1 sigma of each intrinsic: the board poses are re-solved
    (PnP) and the plane refitted in image space with the perturbed camera.
    """
    n0 = ref.plane.n if ref.plane.n[1] < 0 else -ref.plane.n
    k0 = ref.plane.k if ref.plane.n[1] < 0 else -ref.plane.k
    keep = np.ones(len(pts.pose_id), dtype=bool)
    J = np.zeros((3, len(names)))
    for j, name in enumerate(names):
        h = float(np.sqrt(max(cov_int[j, j], 0.0)))
        if h == 0.0:
            continue
        vals = []
        for sgn in (1.0, -1.0):
            cam = _camera_with(camera, name, sgn * h)
            held = [board_pose_from_corners(p.corners_uv, cam, board, valid=p.corner_valid)
                    for p in poses]
            pl = _refine_fixed(ref.plane, pts, keep, held, cam)
            n, k = (pl.n, pl.k) if pl.n[1] < 0 else (-pl.n, -pl.k)
            vals.append(np.array([(n - n0) @ ref.basis[0], (n - n0) @ ref.basis[1], k - k0]))
        J[:, j] = (vals[0] - vals[1]) / (2 * h)
    return J @ cov_int @ J.T


def calibrate_laser_observations(
    observations: Sequence[StripeObservation],
    camera: Camera,
    board: Checkerboard,
    *,
    config: LaserCalibConfig = LaserCalibConfig(),  # noqa: B008 (frozen, immutable)
    rng: int | np.random.Generator | None = None,
    skipped: Sequence[tuple[str, str]] = (),
    intrinsics_cov: ArrayLike | None = None,
    intrinsics_names: Sequence[str] | None = None,
) -> LaserCalibration:
    """Laser plane from detected corners and stripe centres (the image-free core of the method).

    Steps: refined PnP per pose (reject high corner RMS); stripe centres on the board's white
    squares back-projected to 3-D (:func:`stripe_points_on_board`); degeneracy test
    (:func:`check_plane_geometry`); RANSAC + TLS (:func:`fit_laser_plane`); image-space
    refinement jointly with the poses (:func:`refine_plane_image_space`); leave-one-pose-out miss
    (:func:`leave_one_pose_out`); covariance of (tilt, baseline, roll).

    Parameters
    ----------
    observations : sequence of StripeObservation
    camera : Camera
    board : Checkerboard
    config : LaserCalibConfig
    rng : int, Generator or None
        Seeds RANSAC.
    skipped : sequence of (file, reason)
        Poses already rejected upstream (kept in the result).
    intrinsics_cov : (P, P) float array, optional
        Covariance of the camera's fitted intrinsics (``IntrinsicsResult.cov``); propagated into
        ``cov`` and ``quality["std"]`` (``quality["std_given_camera"]`` keeps the part without).
    intrinsics_names : sequence of str, optional
        Their names (``IntrinsicsResult.param_names``: fx, fy, cx, cy, k1, k2, p1, p2, ...).

    Returns
    -------
    LaserCalibration

    Raises
    ------
    InputImageError
        Fewer than ``config.min_poses`` usable poses (the message says how many and why).
    DegenerateGeometryError
        Stripe points that span no plane.
    """
    skip = list(skipped)
    names, poses, parts, orient = _usable_poses(observations, camera, board, config, skip)
    if len(poses) < config.min_poses:
        why = "; ".join(f"{f}: {r}" for f, r in skip) or "no stripe poses given"
        raise InputImageError(
            f"only {len(poses)} usable stripe poses of {len(observations) + len(skipped)}, need "
            f"at least {config.min_poses} ({why}); capture more poses with the stripe across the "
            "board")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LasercalWarning)
        fit, used, names, poses, orient = _robust_fit(names, poses, parts, orient, config, skip,
                                                      rng)
    geometry_warnings = [str(w.message) for w in caught if "pose skipped" not in str(w.message)]
    for w in caught:
        warnings.warn(w.message, LasercalWarning, stacklevel=2)
    if config.refine == "none":
        ref = refine_plane_image_space(fit.plane, used, poses, camera, board, joint=False,
                                       random_effects=config.random_effects)
        ref = replace(ref, plane=fit.plane, T_cam_board=[p.T_cam_board for p in poses])
    else:
        ref = refine_plane_image_space(fit.plane, used, poses, camera, board,
                                       joint=config.refine == "joint",
                                       random_effects=config.random_effects)
    miss_px, miss_mm, loo = leave_one_pose_out(used, poses, ref.T_cam_board, camera, ref.plane)
    cov0, normal_std0 = plane_params_cov(ref.plane, ref.cov_nk, ref.basis)
    cov, normal_std = cov0, normal_std0
    if intrinsics_cov is not None:
        c_int = np.asarray(intrinsics_cov, dtype=np.float64)
        int_names = list(intrinsics_names or [])
        if c_int.shape != (len(int_names), len(int_names)):
            raise ConfigError(f"intrinsics_cov: shape {c_int.shape} does not match "
                             f"intrinsics_names ({len(int_names)} names)")
        extra = _intrinsics_cov_nk(ref, used, poses, camera, board, int_names, c_int)
        cov, normal_std = plane_params_cov(ref.plane, ref.cov_nk + extra, ref.basis)
    quality = _quality(ref, used, poses, names, orient, miss_px, miss_mm, loo, cov, normal_std,
                       camera, config)
    quality["std_given_camera"] = _std_dict(cov0, normal_std0)
    quality["std"]["includes_intrinsics"] = intrinsics_cov is not None
    for w in quality["warnings"]:
        warnings.warn(w, LasercalWarning, stacklevel=2)
    quality["warnings"] += geometry_warnings + [f"{f}: {r}" for f, r in skip]
    res = np.zeros(len(used.pose_id))
    for g, r in enumerate(ref.stripe_res_px):
        res[used.pose_id == g] = r
    return LaserCalibration(plane=ref.plane, cov=cov, quality=quality, skipped=skip,
                            n_poses_used=len(poses), points=used, residual_px=res,
                            pose_names=tuple(names))


def _robust_fit(
    names: list[str], poses: list[BoardPose], parts: list[StripePoints], orient: list[str],
    config: LaserCalibConfig, skip: list[tuple[str, str]],
    rng: int | np.random.Generator | None,
) -> tuple[PlaneFit, StripePoints, list[str], list[BoardPose], list[str]]:
    """RANSAC + TLS; a pose whose stripe is off the others' plane is dropped and the fit redone."""
    gen = np.random.default_rng(rng)
    while True:
        pts = StripePoints.concat(parts)
        check_plane_geometry(pts.p_cam, pts.pose_id, min_span_m=config.min_span_m,
                             min_depth_range_m=config.min_depth_range_m)
        fit = fit_laser_plane(pts.p_cam, pts.pose_id, inlier_tol_m=config.inlier_tol_m,
                              n_iter=config.ransac_iterations, min_span_m=config.min_span_m,
                              rng=gen)
        n_in = np.bincount(pts.pose_id[fit.inlier], minlength=len(poses))
        bad = [g for g in range(len(poses)) if n_in[g] < config.min_points_per_pose]
        if not bad or len(poses) - len(bad) < config.min_poses:
            return fit, _subset(pts, fit.inlier), names, poses, orient
        for g in bad:
            off_mm = np.median(np.abs(fit.plane.signed_distance(parts[g].p_cam))) * 1e3
            reason = (f"stripe {off_mm:.1f} mm off the plane of the other poses (a bent board, a "
                      "moved laser or a bad board pose)")
            skip.append((names[g], reason))
            warnings.warn(f"{names[g]}: {reason}; pose skipped", LasercalWarning, stacklevel=3)
        keep = [g for g in range(len(poses)) if g not in bad]
        parts = [replace(parts[g], pose_id=np.full(len(parts[g].pose_id), i, dtype=int))
                 for i, g in enumerate(keep)]
        names, poses = [names[g] for g in keep], [poses[g] for g in keep]
        orient = [orient[g] for g in keep]


def _subset(pts: StripePoints, keep: NDArray[np.bool_]) -> StripePoints:
    return StripePoints(p_cam=pts.p_cam[keep], pose_id=pts.pose_id[keep], uv=pts.uv[keep],
                        sigma_px=pts.sigma_px[keep])


def _jackknife_std(planes: list[LaserPlane], plane: LaserPlane) -> dict[str, float]:
    """Jackknife over poses of (tilt, baseline, roll, normal angle): a model-error-aware check."""
    n0 = plane.n if plane.n[1] < 0 else -plane.n
    vals = np.array([[p.tilt, p.baseline, p.roll] for p in planes])
    nn = np.array([p.n if p.n[1] < 0 else -p.n for p in planes])
    g = len(planes)
    scale = (g - 1) / g
    var = scale * np.sum((vals - vals.mean(axis=0)) ** 2, axis=0)
    dn = nn - nn.mean(axis=0)
    dn -= np.outer(dn @ n0, n0)
    var_n = scale * np.sum(dn**2)
    return {"tilt_deg": float(np.sqrt(var[0]) * _DEG), "baseline_m": float(np.sqrt(var[1])),
            "roll_deg": float(np.sqrt(var[2]) * _DEG), "normal_deg": float(np.sqrt(var_n) * _DEG)}


def _std_dict(cov: NDArray[np.float64], normal_std: float) -> dict[str, float]:
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    return {"tilt_deg": float(std[0] * _DEG), "baseline_m": float(std[1]),
            "roll_deg": float(std[2] * _DEG), "normal_deg": float(normal_std * _DEG)}


def _quality(ref: PlaneRefinement, pts: StripePoints, poses: Sequence[BoardPose], names: list[str],
             orient: list[str], miss_px: NDArray[np.float64], miss_mm: NDArray[np.float64],
             loo: list[LaserPlane], cov: NDArray[np.float64], normal_std: float,
             camera: Camera, config: LaserCalibConfig) -> dict[str, Any]:
    """The JSON-able ``quality`` dict of :class:`LaserCalibration`."""
    plane = ref.plane
    n = plane.n if plane.n[1] < 0 else -plane.n
    per_pose, dist_all = [], []
    for g, name in enumerate(names):
        sel = pts.pose_id == g
        p = stripe_points_on_board_plane(pts.uv[sel], camera, ref.T_cam_board[g])
        dist = plane.signed_distance(p)
        dist_all.append(dist)
        per_pose.append({
            "file": name, "n_points": int(sel.sum()),
            "rms_mm": float(np.sqrt(np.mean(dist**2)) * 1e3),
            "rms_px": float(np.sqrt(np.mean(ref.stripe_res_px[g] ** 2))),
            "loo_miss_px": float(miss_px[g]), "loo_miss_mm": float(miss_mm[g]),
            "depth_m": float(np.mean(p[:, 2])), "corner_rms_px": float(poses[g].reproj_rms_px)})
    d = np.concatenate(dist_all)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    warn = []
    med = float(np.median(miss_px))
    for g, name in enumerate(names):
        if miss_px[g] > config.loo_warn_px and miss_px[g] > 3 * med:
            warn.append(f"{name}: leave-one-out miss {miss_px[g]:.2f} px is over 3x the median "
                        f"({med:.2f} px): bent board, a moved laser, or a bad board pose")
    kinds = sorted(set(orient))
    return {
        "normal": [float(v) for v in n], "offset_m": float(plane.k if plane.n[1] < 0 else -plane.k),
        "tilt_deg": float(np.rad2deg(plane.tilt)), "baseline_m": float(plane.baseline),
        "roll_deg": float(np.rad2deg(plane.roll)),
        "std": {"tilt_deg": float(std[0] * _DEG), "baseline_m": float(std[1]),
                "roll_deg": float(std[2] * _DEG), "normal_deg": float(normal_std * _DEG),
                "what": "1-sigma sampling error: covariance of the joint image-space fit with "
                        "per-pose stripe offset/slope random effects, plus the intrinsics' "
                        "covariance when given (includes_intrinsics); not lens-model error"},
        "jackknife_std": _jackknife_std(loo, plane),
        "rms_mm": float(np.sqrt(np.mean(d**2)) * 1e3), "max_mm": float(np.max(np.abs(d)) * 1e3),
        "rms_px": float(np.sqrt(np.mean(np.concatenate(ref.stripe_res_px) ** 2))),
        "sigma_stripe_px": ref.sigma_stripe_px, "sigma_corner_px": ref.sigma_corner_px,
        "stripe_noise_correlation": ref.noise_correlation,
        "pose_stripe_bias_px": None if ref.tau is None else {
            "offset_px": ref.tau[0], "slope_px_per_100px": ref.tau[1]},
        "per_pose": per_pose,
        "loo_miss_px": float(np.sqrt(np.mean(miss_px**2))),
        "loo_miss_mm": float(np.sqrt(np.mean(miss_mm**2))),
        "loo_max_px": float(np.max(miss_px)),
        "n_poses": len(names), "n_points": int(len(d)),
        "depth_range_m": [float(min(p["depth_m"] for p in per_pose)),
                          float(max(p["depth_m"] for p in per_pose))],
        "orientation": kinds[0] if len(kinds) == 1 else "mixed",
        "refine": config.refine, "warnings": warn,
    }


# --------------------------------------------------------------------------------------------
# From images
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Source:
    """One pose to load: a name and either file paths or in-memory images."""

    name: str
    on: Path | NDArray[np.uint8]
    off: Path | NDArray[np.uint8] | None


def _sources(
    stripe_inputs: str | Path | Sequence[str | Path | StripeImage], config: LaserCalibConfig,
    skipped: list[tuple[str, str]],
) -> list[_Source]:
    """Expand folders/files into poses: on/off twins by name, single images, in-memory views."""
    items = [stripe_inputs] if isinstance(stripe_inputs, str | Path) else list(stripe_inputs)
    mem = [s for s in items if isinstance(s, StripeImage)]
    paths = expand_inputs([s for s in items if not isinstance(s, StripeImage)]) if len(
        mem) < len(items) else []
    on, off = config.twin_suffixes
    twins = pair_twins(paths, on=on, off=off)
    out = [_Source(s.name, s.image, s.off) for s in mem]
    out += [_Source(str(a), a, b) for a, b in twins.pairs]
    for p in twins.unpaired:
        if p.stem.endswith(on) or p.stem.endswith(off):
            want = "laser-off" if p.stem.endswith(on) else "laser-on"
            reason = f"missing twin: no {want} image beside it"
            skipped.append((str(p), reason))
            warnings.warn(f"{p}: {reason}; pose skipped", LasercalWarning, stacklevel=3)
        else:
            out.append(_Source(str(p), p, None))
    return out


def corners_clear_of_stripe(
    corners_uv: ArrayLike, half_window_px: ArrayLike, stripe_uv: ArrayLike, *,
    stripe_half_width_px: float = 7.0,
) -> NDArray[np.bool_]:
    """Corners whose sub-pixel window the stripe does not reach (single laser-on images).

    ``cornerSubPix`` refines a corner from the gradients in a window of ``half_window_px``; a
    stripe crossing it drags the corner (by pixels when it passes within a few pixels). A corner
    is clear when every stripe centre is farther than its half-window plus
    ``stripe_half_width_px`` (the stripe's glow and blur): measured on rendered twins, such
    corners move by under 0.02 px.

    Parameters
    ----------
    corners_uv : (N, 2) float array, pixels
    half_window_px : (N,) int array
        The detector's half-window per corner (0 for the sector-based detector: 8 px assumed).
    stripe_uv : (M, 2) float array, pixels
    stripe_half_width_px : float

    Returns
    -------
    (N,) bool array
    """
    c = np.asarray(corners_uv, dtype=np.float64).reshape(-1, 2)
    st = np.asarray(stripe_uv, dtype=np.float64).reshape(-1, 2)
    hw = np.asarray(half_window_px, dtype=np.float64).ravel()
    hw = np.where(hw > 0, hw, 8.0)
    if len(st) == 0:
        return np.ones(len(c), dtype=bool)
    # the window is a square: compare the Chebyshev distance
    dist = np.min(np.max(np.abs(c[:, None, :] - st[None, :, :]), axis=2), axis=1)
    return dist > hw + stripe_half_width_px


def _laser_color(on: NDArray[np.uint8], off: NDArray[np.uint8] | None) -> str:
    """The laser's colour: the channel whose excess over the others (or over the twin) peaks."""
    if on.ndim != 3:
        return "gray"
    img = on.astype(np.int16)
    if off is not None:
        img = img - off.astype(np.int16)
    score = [np.percentile(img[..., c] - np.maximum(img[..., (c + 1) % 3], img[..., (c + 2) % 3]),
                           99.9) for c in range(3)]
    return ("red", "green", "blue")[int(np.argmax(score))]


def _observe(src: _Source, board: Checkerboard, config: LaserCalibConfig
             ) -> StripeObservation | str:
    """Detect the board and the stripe of one pose; a reason string when it fails."""
    on = load_image(src.on) if isinstance(src.on, Path) else np.asarray(src.on)
    off = None if src.off is None else (load_image(src.off) if isinstance(src.off, Path)
                                        else np.asarray(src.off))
    if off is not None and off.shape != on.shape:
        return f"laser-on and laser-off images differ in size ({on.shape} vs {off.shape})"
    stripe_cfg = config.stripe or replace(StripeConfig(), color=_laser_color(on, off))
    det = detect_stripe(on, off=off, config=stripe_cfg)
    uv = np.asarray(det.uv, dtype=np.float64).reshape(-1, 2)
    found = detect_board(on if off is None else off, board, config=config.board)
    if found is None:
        return "board not found" + ("" if off is not None else " (single image)")
    if len(uv) == 0:
        return "no laser stripe found"
    corners = np.asarray(found.corners_uv, dtype=np.float64)
    valid = None if off is not None else corners_clear_of_stripe(
        corners, found.half_window_px, uv)
    return StripeObservation(name=src.name, corners_uv=corners, stripe_uv=uv,
                             sigma_px=np.asarray(det.sigma_px, np.float64),
                             orientation=str(det.orientation), corner_valid=valid)


def calibrate_laser(
    stripe_inputs: str | Path | Sequence[str | Path | StripeImage],
    camera: Camera,
    board: Checkerboard,
    *,
    config: LaserCalibConfig = LaserCalibConfig(),  # noqa: B008 (frozen, immutable)
    rng: int | np.random.Generator | None = None,
    intrinsics_cov: ArrayLike | None = None,
    intrinsics_names: Sequence[str] | None = None,
) -> LaserCalibration:
    """Calibrate the laser plane from stripe images of a checkerboard (``lasercal calibrate``).

    Inputs mix ``NAME_on``/``NAME_off`` twins (board pose from the off image, stripe from on minus
    off) and single images showing both board and stripe (corners are found in a gray image with
    the laser's colour projected out, so the stripe does not move them). Red, green and blue
    lasers, horizontal or vertical stripes (reported in ``quality["orientation"]``). Poses whose
    board is not found, whose corners fit badly, whose stripe misses the board, or whose twin is
    missing are skipped with a :class:`LasercalWarning` naming the file.

    Parameters
    ----------
    stripe_inputs : path, folder, glob, or sequence of paths and StripeImage
    camera : Camera
        Intrinsics (the plane is only as good as these).
    board : Checkerboard
    config : LaserCalibConfig
    rng : int, Generator or None
        Seeds RANSAC.
    intrinsics_cov, intrinsics_names : optional
        The intrinsics' covariance and parameter names (``IntrinsicsResult.cov`` and
        ``.param_names``), propagated into the plane's uncertainty.

    Returns
    -------
    LaserCalibration
        ``quality`` holds: normal, offset_m, tilt_deg, baseline_m, roll_deg, std {tilt_deg,
        baseline_m, roll_deg, normal_deg} (sampling error from the joint fit's covariance),
        rms_mm, max_mm, per_pose [{file, n_points, rms_mm, rms_px, loo_miss_px, ...}],
        loo_miss_px, loo_miss_mm (RMS over poses of the leave-one-pose-out miss), n_poses,
        warnings, orientation.

    Raises
    ------
    InputImageError
        Too few usable poses (says how many and why), or unreadable inputs.
    DegenerateGeometryError
        Stripe points that span no plane (says what to capture instead).

    Notes
    -----
    Paper eq 10-14 (the plane), with the read-off of ``alpha``, ``d`` and roll from paper-notes.
    """
    skipped: list[tuple[str, str]] = []
    observations = []
    for src in _sources(stripe_inputs, config, skipped):
        ob = _observe(src, board, config)
        if isinstance(ob, str):
            skipped.append((src.name, ob))
            warnings.warn(f"{src.name}: {ob}; pose skipped", LasercalWarning, stacklevel=2)
        else:
            observations.append(ob)
    return calibrate_laser_observations(observations, camera, board, config=config, rng=rng,
                                        skipped=skipped, intrinsics_cov=intrinsics_cov,
                                        intrinsics_names=intrinsics_names)


# --------------------------------------------------------------------------------------------
# Capture planning (also the benchmark's and the tests' pose generator)
# --------------------------------------------------------------------------------------------


def _pose_ok(T: NDArray[np.float64], camera: Camera, board: Checkerboard, plane: LaserPlane,
             margin_px: float) -> bool:
    """Pattern (plus a third of a square of border) in view, the stripe across its inner rows."""
    s = board.square_m
    x0, x1, y0, y1 = -1.3 * s, (board.cols + 0.3) * s, -1.3 * s, (board.rows + 0.3) * s
    outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])
    p = outline @ T[:3, :3].T + T[:3, 3]
    if np.any(p[:, 2] <= 0.05):
        return False
    uv = camera.project(p)
    if (uv.min(axis=0) < margin_px).any() or uv[:, 0].max() > camera.width - 1 - margin_px or \
            uv[:, 1].max() > camera.height - 1 - margin_px:
        return False
    # the sheet must cross the pattern between its first and last inner rows, and a quarter of
    # its length must fall on white squares away from square edges (usable centres)
    x = np.linspace(-s, board.cols * s, 200)
    a = x[:, None] * T[:3, 0] + T[:3, 3]
    den = plane.n @ T[:3, 1]
    if abs(den) < 1e-9:
        return False
    y = (plane.k - a @ plane.n) / den
    lo, hi = 0.3 * s, (board.rows - 1.3) * s
    if not (lo <= y[0] <= hi and lo <= y[-1] <= hi):
        return False
    usable = _on_board_mask(np.column_stack([x, y]), board, LaserCalibConfig())
    return bool(usable.mean() >= 0.25)


def stripe_board_poses(
    camera: Camera,
    plane: LaserPlane,
    board: Checkerboard,
    *,
    n_poses: int = 8,
    depth_range_m: tuple[float, float] = (0.35, 0.75),
    max_tilt_deg: float = 25.0,
    rng: int | np.random.Generator | None = None,
) -> list[NDArray[np.float64]]:
    """Board poses that make a good laser calibration: spread in depth, tilted, stripe across.

    Depths are evenly spaced over ``depth_range_m``; each pose gets a random tilt about the board's
    x and y axes (up to ``max_tilt_deg``) and a small in-plane rotation, and is placed so that the
    pattern is in view and the sheet crosses it between its first and last inner rows
    (rejection sampling). Use it to plan a capture, or to render test views.

    Parameters
    ----------
    camera : Camera
    plane : LaserPlane
        The (expected) laser plane.
    board : Checkerboard
    n_poses : int
    depth_range_m : (float, float)
        Depths of the board centre, metres.
    max_tilt_deg : float
    rng : int, Generator or None

    Returns
    -------
    list of (4, 4) float arrays
        ``T_cam_board`` per pose.

    Raises
    ------
    DegenerateGeometryError
        If no pose at some depth puts the board in view with the stripe across it.
    """
    gen = np.random.default_rng(rng)
    s = board.square_m
    centre_b = np.array([(board.cols - 1) * s / 2, (board.rows - 1) * s / 2, 0.0])
    out = []
    for z in np.linspace(depth_range_m[0], depth_range_m[1], n_poses):
        for _ in range(5000):
            ang = np.deg2rad(np.array([gen.uniform(-max_tilt_deg, max_tilt_deg),
                                       gen.uniform(-max_tilt_deg, max_tilt_deg),
                                       gen.uniform(-10.0, 10.0)]))
            R = cv2.Rodrigues(ang)[0]
            # a point of the sheet at depth z in view, then the board shifted along its own y
            ray = camera.rays([[gen.uniform(0.25, 0.75) * camera.width, 0.0]])[0]
            n = plane.n
            y_sheet = (plane.k - n[0] * ray[0] * z - n[2] * z) / n[1] if abs(n[1]) > 1e-6 else 0.0
            shift = gen.uniform(-0.5, 0.5) * (board.rows - 1) * s
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = np.array([ray[0] * z, y_sheet, z]) + shift * R[:, 1] - R @ centre_b
            if _pose_ok(T, camera, board, plane, margin_px=4.0):
                out.append(T)
                break
        else:
            raise DegenerateGeometryError(
                f"no board pose at {z:.2f} m shows the whole board with the stripe across it; "
                "use a smaller board or a wider depth range")
    return out
