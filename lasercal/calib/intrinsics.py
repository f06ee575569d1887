"""Camera intrinsics from checkerboard corners, with the evidence a user needs to trust them.

``cv2.calibrateCamera`` does the solve (k3 fixed by default: ordinary lenses do not determine it).
Around it: rejection of outlier corners and views (each reported with its reason), the covariance
of the intrinsics from the Jacobian of the reprojection residuals (Schur complement over the board
poses, noise variance from the residuals with the right degrees of freedom), a cross-validation
figure in the manner of mrcal (the projection difference between calibrations on two halves of the
views, over the observed part of the image, next to what the reported covariances predict for it),
and warnings for too few views, unobserved image corners, little tilt diversity and residuals that
noise does not explain (a lens outside the model). Optionally the board's bend is fitted with the
camera (:mod:`lasercal.calib.board_warp`) and reported in millimetres with its sigma.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.calib.board_warp import refine_with_board_warp
from lasercal.camera import Camera
from lasercal.errors import ConfigError, InputImageError
from lasercal.frames import T_from_rvec_tvec
from lasercal.scene import Checkerboard

__all__ = [
    "COVERAGE_WARNING",
    "IntrinsicsConfig",
    "IntrinsicsResult",
    "calibrate_intrinsics",
    "observed_pixels",
    "projection_difference",
    "residual_cell_means",
]

#: How the warning about image corners without any board corner begins (the demo knows it).
COVERAGE_WARNING = "image corners without any board corner"

_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
_DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
_FISHEYE_NAMES = ("k1", "k2", "k3", "k4")  # OpenCV's fisheye (equidistant) coefficients


@dataclass(frozen=True)
class IntrinsicsConfig:
    """Tunables of :func:`calibrate_intrinsics`.

    Parameters
    ----------
    fix_k3 : bool
        Keep k3 = 0 (ignored with ``rational``).
    rational : bool
        OpenCV's rational model (k1..k6, 8 coefficients).
    reject_outliers : bool
        Drop outlier corners and views (fit, drop, refit until nothing is dropped).
    corner_sigmas : float
        A corner is an outlier beyond this many robust standard deviations of all residuals
        (per axis; the residual's length is compared with ``sqrt(2)`` times that)...
    min_corner_outlier_px : float
        ...and beyond this many pixels.
    bad_view_corner_fraction : float
        A view with more outlier corners than this fraction is dropped whole.
    view_sigmas, min_view_outlier_px : float
        A view is an outlier when its RMS exceeds the median view RMS by this many robust
        standard deviations of the view RMS and exceeds ``min_view_outlier_px``.
    max_drop_fraction : float
        Never drop more than this fraction of the views.
    min_views : int
        Fewer usable views is an error (3 is OpenCV's minimum for a planar target).
    recommended_views : int
        Fewer views gives a warning.
    corner_region : float
        Size of each image-corner region checked for coverage, as a fraction of width and height.
    min_tilt_deg : float
        A view counts as tilted when its board normal is this far from the optical axis.
    cells : (int, int)
        Coverage grid, cells across and down.
    cross_validate : bool
        Calibrate the two halves of the views for the cross-validation figure.
    cv_ratio_warn : float
        Warn when the cross-validation figure exceeds the covariance's prediction by this factor.
    pattern_cells : (int, int)
        Cells across and down for the residual-pattern test.
    pattern_ratio_warn : float
        Warn when the residual pattern's chi-square ratio exceeds this (pure noise: below 1).
    board_warp : bool
        Fit the board's two-parameter bend with the camera (``scipy.optimize.least_squares``
        over intrinsics, poses and bend, from OpenCV's flat-board solution). Off by default:
        on the renderer's flat boards the two extra parameters cost a little accuracy (median
        projection difference 0.014 px against 0.010 px) and some time.
    warp_warn_mm, warp_warn_sigmas : float
        Warn when a fitted bend coefficient exceeds ``warp_warn_mm`` and ``warp_warn_sigmas``
        times its standard deviation.
    lens : {"pinhole", "fisheye"}
        ``pinhole``: OpenCV's standard model (with ``fix_k3`` / ``rational``); ``fisheye``:
        OpenCV's fisheye model for wide-angle lenses
        (:func:`lasercal.calib.fisheye.calibrate_fisheye`: no outlier rejection, no residual
        pattern test).
    fix_aspect : bool
        Keep fy / fx at its initial value (OpenCV's ``CALIB_FIX_ASPECT_RATIO``: 1 from the
        initial guess, square pixels), for views that do not separate the two focal lengths.
        The covariance then ties fy to fx (``fy = r fx``, one free focal length).
    max_aspect_deviation : float
        Warn when ``|fx / fy - 1|`` exceeds this: sensors with square pixels give 1 within a
        fraction of a percent, so a larger ratio says the views do not determine the focal
        lengths (or the images were resized anisotropically).
    """

    fix_k3: bool = True
    rational: bool = False
    reject_outliers: bool = True
    corner_sigmas: float = 5.0
    min_corner_outlier_px: float = 1.0
    bad_view_corner_fraction: float = 0.2
    view_sigmas: float = 5.0
    min_view_outlier_px: float = 0.5
    max_drop_fraction: float = 0.3
    min_views: int = 3
    recommended_views: int = 10
    corner_region: float = 0.15
    min_tilt_deg: float = 15.0
    cells: tuple[int, int] = (16, 12)
    cross_validate: bool = True
    cv_ratio_warn: float = 3.0
    pattern_cells: tuple[int, int] = (8, 6)
    pattern_ratio_warn: float = 3.0
    board_warp: bool = False
    warp_warn_mm: float = 0.25
    warp_warn_sigmas: float = 4.0
    lens: Literal["pinhole", "fisheye"] = "pinhole"
    fix_aspect: bool = False
    max_aspect_deviation: float = 0.03

    def __post_init__(self) -> None:
        if self.lens not in ("pinhole", "fisheye"):
            raise ConfigError(f"lens: expected 'pinhole' or 'fisheye', got {self.lens!r}")
        if self.lens == "fisheye" and (self.rational or self.board_warp or self.fix_aspect):
            raise ConfigError("lens 'fisheye': its four coefficients are fixed; rational, "
                              "board_warp and fix_aspect are for the pinhole model")
        if self.fix_aspect and self.board_warp:
            raise ConfigError("fix_aspect with board_warp: the bend's solve keeps fx and fy "
                              "free; choose one")
        if self.min_views < 3:
            raise ConfigError(f"min_views: expected >= 3, got {self.min_views}")
        if not 0 < self.max_drop_fraction < 1:
            raise ConfigError(f"max_drop_fraction: expected 0..1, got {self.max_drop_fraction}")

    @property
    def flags(self) -> int:
        """``cv2.calibrateCamera`` flags for this configuration."""
        aspect = cv2.CALIB_FIX_ASPECT_RATIO if self.fix_aspect else 0
        if self.rational:
            return cv2.CALIB_RATIONAL_MODEL | aspect
        return (cv2.CALIB_FIX_K3 if self.fix_k3 else 0) | aspect

    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the free intrinsics, in the covariance's order."""
        return ("fx", "fy", "cx", "cy", *_DIST_NAMES[:self._n_free_dist])

    @property
    def _n_free_dist(self) -> int:
        return 8 if self.rational else (4 if self.fix_k3 else 5)


@dataclass(frozen=True, eq=False)
class IntrinsicsResult:
    """A calibrated camera and the figures that say how far to trust it.

    Attributes
    ----------
    camera : Camera
    param_names : tuple of str
        Free intrinsics, the order of ``cov``.
    cov : (P, P) float array
        Covariance of the free intrinsics: sampling error from corner noise only (model error
        shows in ``cross_validation_px`` instead), board poses (and the board's bend, when
        fitted) marginalised.
    rms_px : float
        RMS over the used corners of the reprojection error's length, pixels.
    view_names : tuple of str
        Names of the views used, in input order.
    per_view_rms_px : (V,) float array
    T_cam_board : (V, 4, 4) float array
        Board poses of the used views.
    corners_uv, residuals_uv : tuple of (N_i, 2) float arrays
        Used corners and their residuals (observed minus projected), per used view.
    dropped : tuple of dict
        ``{"view": name, "what": "view" | "corners", "n": count, "reason": text}``, one per
        rejection (a view's corners may be dropped in several rounds); corner entries also hold
        ``"corners"``: their indices in ``board.corners_board()`` order. See
        :attr:`dropped_corners` for the per-view union.
    cross_validation_px : float or None
        Mean projection difference between calibrations on the two halves of the views (even
        and odd), over the observed image area, after the best aligning rotation (mrcal's
        figure; None with fewer than 6 views).
    cross_validation_expected_px : float or None
        The same figure predicted from the halves' covariances (noise only).
    coverage : (rows, cols) int array
        Corners per coverage cell.
    tilt_deg : (V,) float array
        Angle between each board normal and the optical axis.
    pattern_px : float
        RMS over coverage cells (5 corners or more) of the mean residual vector in the cell:
        residuals that depend on the image position, which a right model does not leave.
    pattern_ratio : float
        The same as a chi-square ratio: ``sum n |mean|^2 / sigma^2`` over twice the cell count,
        below 1 for pure noise (the fit absorbs some), several for a lens outside the model.
    board_warp_mm : (2,) float array or None
        The board's bend ``c_x, c_y`` (:mod:`lasercal.calib.board_warp`), millimetres; None
        unless ``IntrinsicsConfig.board_warp``.
    board_warp_std_mm : (2,) float array or None
        Their 1-sigma sampling error (corner noise, poses and intrinsics marginalised).
    warnings : tuple of str
    """

    camera: Camera
    param_names: tuple[str, ...]
    cov: NDArray[np.float64]
    rms_px: float
    view_names: tuple[str, ...]
    per_view_rms_px: NDArray[np.float64]
    T_cam_board: NDArray[np.float64]
    corners_uv: tuple[NDArray[np.float64], ...]
    residuals_uv: tuple[NDArray[np.float64], ...]
    dropped: tuple[dict[str, Any], ...]
    cross_validation_px: float | None
    cross_validation_expected_px: float | None
    coverage: NDArray[np.int_]
    tilt_deg: NDArray[np.float64]
    pattern_px: float = 0.0
    pattern_ratio: float = 0.0
    board_warp_mm: NDArray[np.float64] | None = None
    board_warp_std_mm: NDArray[np.float64] | None = None
    warnings: tuple[str, ...] = field(default=())

    @property
    def std(self) -> dict[str, float]:
        """One-sigma sampling standard deviation of each free intrinsic (pixels or unitless)."""
        s = np.sqrt(np.clip(np.diag(self.cov), 0, None))
        return {n: float(v) for n, v in zip(self.param_names, s, strict=True)}

    @property
    def dropped_corners(self) -> dict[str, list[int]]:
        """Corners dropped as outliers, per view: sorted indices in ``corners_board()`` order.

        Views dropped whole are not listed (see ``dropped``).
        """
        out: dict[str, set[int]] = {}
        for d in self.dropped:
            if d["what"] == "corners":
                out.setdefault(d["view"], set()).update(d["corners"])
        return {view: sorted(idx) for view, idx in out.items()}

    def quality_dict(self) -> dict[str, Any]:
        """JSON-able figures for ``Rig.camera_quality`` and the report's ``summary.json``.

        Returns
        -------
        dict
        """
        cam = self.camera
        return {
            "rms_px": round(self.rms_px, 4),
            "n_views": len(self.view_names),
            "n_corners": int(sum(len(c) for c in self.corners_uv)),
            "per_view_rms_px": {n: round(float(r), 4) for n, r in
                                zip(self.view_names, self.per_view_rms_px, strict=True)},
            "intrinsics": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
                           **{n: float(d) for n, d in zip(
                               _FISHEYE_NAMES if cam.lens_model == "fisheye" else _DIST_NAMES,
                               cam.dist, strict=False)}},
            "lens_model": cam.lens_model,
            "std": {k: float(f"{v:.4g}") for k, v in self.std.items()},
            "std_meaning": "1-sigma sampling error from corner noise (not model error)",
            "cross_validation_px": _round(self.cross_validation_px),
            "cross_validation_expected_px": _round(self.cross_validation_expected_px),
            "residual_pattern_px": round(self.pattern_px, 4),
            "residual_pattern_ratio": round(self.pattern_ratio, 2),
            "tilt_deg": [round(float(t), 1) for t in self.tilt_deg],
            "dropped": list(self.dropped),
            "dropped_corners": self.dropped_corners,
            **self._warp_dict(),
            "warnings": list(self.warnings),
        }

    def _warp_dict(self) -> dict[str, Any]:
        if self.board_warp_mm is None or self.board_warp_std_mm is None:
            return {}
        return {"board_warp_mm": {"c_x": round(float(self.board_warp_mm[0]), 4),
                                  "c_y": round(float(self.board_warp_mm[1]), 4)},
                "board_warp_std_mm": {"c_x": round(float(self.board_warp_std_mm[0]), 4),
                                      "c_y": round(float(self.board_warp_std_mm[1]), 4)}}


def _round(x: float | None) -> float | None:
    return None if x is None else round(float(x), 4)


# --------------------------------------------------------------------------------------------
# Public helpers
# --------------------------------------------------------------------------------------------


def projection_difference(
    cam_a: Camera, cam_b: Camera, uv: ArrayLike, *, fit_rotation: bool = False
) -> NDArray[np.float64]:
    """How far apart two camera models put the same directions, pixels.

    Each pixel ``uv`` is back-projected with ``cam_a`` and the ray projected with ``cam_b``;
    the result is the length of the pixel's displacement. With ``fit_rotation`` the rays are
    first turned by the small rotation that best aligns the two models over ``uv`` (least
    squares in pixels), as mrcal does: a principal point shift is then largely a rotation of the
    camera frame, which the board poses (and the laser plane, calibrated in the same frame)
    absorb. Without it, a ray's direction in frame C is compared as it is.

    Parameters
    ----------
    cam_a, cam_b : Camera
    uv : (M, 2) float array, pixels
    fit_rotation : bool
        Fit the aligning rotation first.

    Returns
    -------
    (M,) float array, pixels

    Examples
    --------
    >>> a = Camera.ideal(640, 480, 500.0)
    >>> b = Camera.ideal(640, 480, 501.0)
    >>> float(projection_difference(a, b, [[319.5, 239.5], [419.5, 239.5]])[1].round(3))
    0.2
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    rays = cam_a.rays(uv)
    if fit_rotation:
        for _ in range(2):  # Gauss-Newton on the rotation vector; the angle is tiny
            d = (cam_b.project(rays) - uv).ravel()
            G = _rotation_jacobian(cam_b, rays)
            omega = -np.linalg.lstsq(G, d, rcond=None)[0]
            rays = rays @ cv2.Rodrigues(omega)[0].T
    return np.linalg.norm(cam_b.project(rays) - uv, axis=1)


def _rotation_jacobian(cam: Camera, rays: NDArray[np.float64], h: float = 1e-6) -> NDArray:
    """(2M, 3) derivative of the projected pixels with respect to a small rotation vector."""
    G = np.empty((2 * len(rays), 3))
    for i in range(3):
        w = np.zeros(3)
        w[i] = h
        plus = cam.project(rays @ cv2.Rodrigues(w)[0].T)
        minus = cam.project(rays @ cv2.Rodrigues(-w)[0].T)
        G[:, i] = ((plus - minus) / (2 * h)).ravel()
    return G


def observed_pixels(
    corners_uv: Sequence[ArrayLike], width: int, height: int, *, step_px: int = 16
) -> NDArray[np.float64]:
    """Pixels of a regular grid that fall inside the board area of at least one view.

    Parameters
    ----------
    corners_uv : sequence of (N_i, 2) float arrays, pixels
        Corners of each view; each view's area is the convex hull of its corners.
    width, height : int
        Image size.
    step_px : int
        Grid spacing.

    Returns
    -------
    (M, 2) float array, pixels
    """
    mask = np.zeros((int(np.ceil(height / step_px)), int(np.ceil(width / step_px))), np.uint8)
    for c in corners_uv:
        hull = cv2.convexHull(np.asarray(c, dtype=np.float32).reshape(-1, 1, 2)).reshape(-1, 2)
        # grid point (i, j) sits at pixel j * step + (step - 1) / 2; 4 fractional bits
        grid = np.round((hull - (step_px - 1) / 2) / step_px * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, grid, 1, lineType=cv2.LINE_8, shift=4)
    v, u = np.nonzero(mask)
    return np.column_stack([u, v]).astype(np.float64) * step_px + (step_px - 1) / 2


# --------------------------------------------------------------------------------------------
# Solve
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Solve:
    camera: Camera
    rvecs: list[NDArray[np.float64]]
    tvecs: list[NDArray[np.float64]]
    residuals: list[NDArray[np.float64]]
    warp_m: NDArray[np.float64] | None = None  # the board's bend, with board_warp
    cov: NDArray[np.float64] | None = None  # intrinsics then bend, with board_warp


def _solve(obj: list[NDArray], img: list[NDArray], size: tuple[int, int],
           config: IntrinsicsConfig, board: Checkerboard) -> _Solve:
    """OpenCV's solve, then the bend with ``config.board_warp``."""
    sol = _solve_flat(obj, img, size, config)
    if not config.board_warp:
        return sol
    fit = refine_with_board_warp(obj, img, sol.camera, sol.rvecs, sol.tvecs, board,
                                 free_dist=range(config._n_free_dist))
    return _Solve(fit.camera, list(fit.rvecs), list(fit.tvecs), list(fit.residuals),
                  fit.warp_m, fit.cov)


def _solve_flat(obj: list[NDArray], img: list[NDArray], size: tuple[int, int],
                config: IntrinsicsConfig) -> _Solve:
    _, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [o.astype(np.float32) for o in obj], [i.astype(np.float32).reshape(-1, 1, 2) for i in img],
        size, None, None, flags=config.flags, criteria=_CRITERIA)
    dist = dist.ravel()
    dist = dist[:8] if config.rational else dist[:5]
    cam = Camera(K=np.asarray(K, dtype=np.float64), dist=np.asarray(dist, dtype=np.float64),
                 width=size[0], height=size[1])
    res = [np.asarray(i - cv2.projectPoints(o, r, t, cam.K, cam.dist)[0].reshape(-1, 2),
                      dtype=np.float64)
           for o, i, r, t in zip(obj, img, rvecs, tvecs, strict=True)]
    return _Solve(cam, [np.ravel(r) for r in rvecs], [np.ravel(t) for t in tvecs], res)


def _intrinsics_cov(obj: list[NDArray], sol: _Solve, config: IntrinsicsConfig) -> NDArray:
    """Covariance of the free intrinsics: sigma^2 (J^T J)^-1, board poses eliminated (Schur)."""
    n_free = len(config.param_names)
    if sol.cov is not None:  # the bend's solve: poses and bend marginalised already
        return sol.cov[:n_free, :n_free]
    cols = list(range(6, 6 + n_free))  # projectPoints' Jacobian: rvec, tvec, f, c, dist...
    # with the aspect fixed, fy = r fx: one focal length, its column the sum of both
    tie = np.eye(n_free)
    if config.fix_aspect:
        tie = np.delete(tie, 1, axis=1)
        tie[1, 0] = sol.camera.fy / sol.camera.fx
    U = np.zeros((tie.shape[1], tie.shape[1]))
    sq, n_obs = 0.0, 0
    for o, r, t, res in zip(obj, sol.rvecs, sol.tvecs, sol.residuals, strict=True):
        _, jac = cv2.projectPoints(o, r, t, sol.camera.K, sol.camera.dist)
        A, B = jac[:, cols] @ tie, jac[:, :6]
        W = A.T @ B
        U += A.T @ A - W @ np.linalg.solve(B.T @ B, W.T)
        sq += float(np.sum(res**2))
        n_obs += res.size
    dof = n_obs - tie.shape[1] - 6 * len(obj)
    sigma2 = sq / max(dof, 1)
    return tie @ (sigma2 * np.linalg.pinv(U)) @ tie.T


def calibrate_intrinsics(
    corners_uv: Sequence[ArrayLike],
    board: Checkerboard,
    image_size: tuple[int, int],
    *,
    names: Sequence[str] | None = None,
    config: IntrinsicsConfig | None = None,
) -> IntrinsicsResult:
    """Estimate a camera's intrinsics from checkerboard views.

    Solves with ``cv2.calibrateCamera`` (then, with ``config.board_warp``, with the board's
    bend), then repeatedly drops corners whose residual is far beyond the robust noise level of
    the fit and views that are outliers as a whole (one per round, worst first), re-solving each
    time, never below ``config.min_views`` views nor beyond ``config.max_drop_fraction`` of them.
    The dropped corners are listed per view (:attr:`IntrinsicsResult.dropped_corners`). Fails
    where the views do not determine the camera (all boards parallel to the image): the
    covariance then shows it, and the tilt warning says why.

    Parameters
    ----------
    corners_uv : sequence of (N, 2) float arrays, pixels
        Each view's inner corners in ``board.corners_board()`` order (all N of them).
    board : Checkerboard
        Inner corners ``cols x rows`` and square size (metres).
    image_size : (width, height)
    names : sequence of str, optional
        View names for the report (default ``view0``, ``view1``...).
    config : IntrinsicsConfig, optional

    Returns
    -------
    IntrinsicsResult

    Raises
    ------
    InputImageError
        Fewer than ``config.min_views`` usable views.
    """
    config = config or IntrinsicsConfig()
    if config.lens == "fisheye":
        from lasercal.calib.fisheye import calibrate_fisheye

        return calibrate_fisheye(corners_uv, board, image_size, names=names,
                                 min_views=config.min_views,
                                 recommended_views=config.recommended_views)
    obj_all = board.corners_board()
    img = [np.asarray(c, dtype=np.float64).reshape(-1, 2) for c in corners_uv]
    names = list(names) if names is not None else [f"view{i}" for i in range(len(img))]
    if len(names) != len(img) or any(len(c) != len(obj_all) for c in img):
        raise ConfigError(f"corners_uv: expected {len(names)} views of {len(obj_all)} corners each")
    if len(img) < config.min_views:
        raise InputImageError(
            f"only {len(img)} usable checkerboard view(s); at least {config.min_views} are needed "
            "(10 or more recommended, with the board tilted in different directions)")
    keep_view = np.ones(len(img), dtype=bool)
    keep_corner = [np.ones(len(obj_all), dtype=bool) for _ in img]
    dropped: list[dict[str, Any]] = []
    n_rounds = 3 * len(img) if config.reject_outliers else 1
    for i_round in range(n_rounds):
        idx = np.flatnonzero(keep_view)
        obj = [obj_all[keep_corner[i]] for i in idx]
        sol = _solve(obj, [img[i][keep_corner[i]] for i in idx], image_size, config, board)
        if i_round == n_rounds - 1 or not _reject(sol, idx, names, keep_view, keep_corner,
                                                  dropped, config):
            break
    return _finish(sol, obj, idx, img, keep_corner, names, dropped, image_size, config, board)


def _reject(sol: _Solve, idx: NDArray, names: list[str], keep_view: NDArray,
            keep_corner: list[NDArray], dropped: list[dict[str, Any]],
            config: IntrinsicsConfig) -> bool:
    """One round of outlier rejection (updates the masks); True if anything was dropped.

    In order: the worst view with too many outlier corners (dropped whole); else every outlier
    corner; else the worst view whose RMS is an outlier among the views.
    """
    all_res = np.concatenate(sol.residuals)
    sigma = 1.4826 * np.median(np.abs(all_res - np.median(all_res, axis=0)))
    thresh = max(config.min_corner_outlier_px, config.corner_sigmas * sigma * np.sqrt(2))
    err = [np.linalg.norm(r, axis=1) for r in sol.residuals]
    frac_bad = np.array([np.mean(e > thresh) for e in err])
    rms = np.array([np.sqrt(np.mean(e**2)) for e in err])
    budget = int(config.max_drop_fraction * len(keep_view)) - int((~keep_view).sum())
    can_drop_view = budget > 0 and keep_view.sum() > config.min_views
    worst = int(np.argmax(frac_bad))
    if can_drop_view and frac_bad[worst] > config.bad_view_corner_fraction:
        return _drop_view(idx[worst], names, keep_view, dropped,
                          f"{int(np.sum(err[worst] > thresh))} of {len(err[worst])} corners off "
                          f"by more than {thresh:.2f} px")
    changed = False
    for j, i in enumerate(idx):
        bad = err[j] > thresh
        if bad.any() and frac_bad[j] <= config.bad_view_corner_fraction:
            where = np.flatnonzero(keep_corner[i])[bad]
            keep_corner[i][where] = False
            dropped.append({"view": names[i], "what": "corners", "n": int(bad.sum()),
                            "corners": where.tolist(),
                            "reason": f"residual above {thresh:.2f} px "
                                      f"({config.corner_sigmas:g} robust sigmas)"})
            changed = True
    if changed:
        return True
    med = float(np.median(rms))
    cut = max(config.min_view_outlier_px, med + config.view_sigmas * 1.4826
              * float(np.median(np.abs(rms - med))))
    worst = int(np.argmax(rms))
    if can_drop_view and rms[worst] > cut:
        return _drop_view(idx[worst], names, keep_view, dropped,
                          f"RMS {rms[worst]:.2f} px, above {cut:.2f} px (median of all views "
                          f"{med:.2f} px)")
    return False


def _drop_view(i: int, names: list[str], keep_view: NDArray, dropped: list[dict[str, Any]],
               reason: str) -> bool:
    keep_view[i] = False
    dropped.append({"view": names[i], "what": "view", "n": 1, "reason": reason})
    return True


def _finish(sol: _Solve, obj: list[NDArray], idx: NDArray, img: list[NDArray],
            keep_corner: list[NDArray], names: list[str], dropped: list[dict[str, Any]],
            image_size: tuple[int, int], config: IntrinsicsConfig,
            board: Checkerboard) -> IntrinsicsResult:
    used = [img[i][keep_corner[i]] for i in idx]
    res = sol.residuals
    sq = np.concatenate([np.sum(r**2, axis=1) for r in res])
    T = np.array([T_from_rvec_tvec(r, t) for r, t in zip(sol.rvecs, sol.tvecs, strict=True)])
    cov = _intrinsics_cov(obj, sol, config)
    cv, cv_expected = _cross_validate(obj, used, image_size, config, board)
    coverage = _coverage(used, image_size, config.cells)
    tilt = np.degrees(np.arccos(np.clip(np.abs(T[:, 2, 2]), 0, 1)))
    pattern_px, pattern_ratio = _residual_pattern(used, res, image_size, config.pattern_cells)
    warp_mm, warp_std_mm = _warp_mm(sol, config)
    result = IntrinsicsResult(
        camera=sol.camera, param_names=config.param_names, cov=cov,
        rms_px=float(np.sqrt(np.mean(sq))), view_names=tuple(names[i] for i in idx),
        per_view_rms_px=np.array([np.sqrt(np.mean(np.sum(r**2, axis=1))) for r in res]),
        T_cam_board=T, corners_uv=tuple(used), residuals_uv=tuple(res), dropped=tuple(dropped),
        cross_validation_px=cv, cross_validation_expected_px=cv_expected, coverage=coverage,
        tilt_deg=tilt, pattern_px=pattern_px, pattern_ratio=pattern_ratio,
        board_warp_mm=warp_mm, board_warp_std_mm=warp_std_mm)
    msgs = _warnings(result, used, image_size, config)
    return replace(result, warnings=tuple(msgs))


def _warp_mm(sol: _Solve, config: IntrinsicsConfig) -> tuple[NDArray | None, NDArray | None]:
    """The fitted bend and its 1-sigma, millimetres (None, None for a flat-board solve)."""
    if sol.warp_m is None or sol.cov is None:
        return None, None
    n = len(config.param_names)
    std = np.sqrt(np.clip(np.diag(sol.cov)[n:n + 2], 0, None))
    return 1e3 * sol.warp_m, 1e3 * std


# --------------------------------------------------------------------------------------------
# Evidence
# --------------------------------------------------------------------------------------------


def _cross_validate(obj: list[NDArray], img: list[NDArray], image_size: tuple[int, int],
                    config: IntrinsicsConfig, board: Checkerboard
                    ) -> tuple[float | None, float | None]:
    """Mean projection difference (rotation fitted) between even and odd views' calibrations.

    Returns the measured figure and the one the halves' covariances predict (noise only): the
    intrinsics' error mapped to pixels at fixed rays, with the part a rotation absorbs removed.
    """
    if len(img) < 6 or not config.cross_validate:
        return None, None
    halves = []
    for part in (slice(0, None, 2), slice(1, None, 2)):
        sol = _solve(obj[part], img[part], image_size, config, board)
        halves.append((sol.camera, _intrinsics_cov(obj[part], sol, config)))
    uv = observed_pixels(img, *image_size)
    diff = projection_difference(halves[0][0], halves[1][0], uv, fit_rotation=True)
    cam = halves[0][0]
    J = _pixel_jacobian(cam, uv, config).reshape(2 * len(uv), -1)
    G = _rotation_jacobian(cam, cam.rays(uv))
    A = J - G @ np.linalg.lstsq(G, J, rcond=None)[0]  # what no rotation can absorb
    cov = halves[0][1] + halves[1][1]
    expected_sq = np.einsum("ip,pq,iq->i", A, cov, A).reshape(-1, 2).sum(axis=1)
    # the mean length of a 2-D Gaussian displacement is about sqrt(pi/4) of its RMS length
    expected_mean = float(np.sqrt(np.pi / 4) * np.mean(np.sqrt(expected_sq)))
    return float(np.mean(diff)), expected_mean


def _pixel_jacobian(cam: Camera, uv: NDArray, config: IntrinsicsConfig) -> NDArray:
    """(M, 2, P) derivative of the pixel of each fixed ray with respect to the free intrinsics."""
    rays = cam.rays(uv)
    base = np.concatenate([[cam.fx, cam.fy, cam.cx, cam.cy], cam.dist])
    J = np.empty((len(uv), 2, len(config.param_names)))
    for p in range(len(config.param_names)):
        h = 1e-4 if p < 4 else 1e-6
        cols = []
        for s in (h, -h):
            x = base.copy()
            x[p] += s
            K = np.array([[x[0], 0, x[2]], [0, x[1], x[3]], [0, 0, 1]])
            cols.append(Camera(K=K, dist=x[4:], width=cam.width, height=cam.height).project(rays))
        J[:, :, p] = (cols[0] - cols[1]) / (2 * h)
    return J


def residual_cell_means(
    corners: Sequence[NDArray[np.float64]], residuals: Sequence[NDArray[np.float64]],
    image_size: tuple[int, int], cells: tuple[int, int] = (8, 6),
) -> tuple[NDArray[np.float64], NDArray[np.int_]]:
    """Mean residual of the corners in each cell of a grid over the image.

    A lens model that fits leaves residuals that average out in every cell; a systematic
    pattern (mean residuals that follow the image position) says the model or the board is
    wrong. The residual-pattern warning and ``residuals.png`` use these.

    Parameters
    ----------
    corners, residuals : sequence of (N_i, 2) float arrays
        Corner positions and residuals (observed minus projected), pixels, per view.
    image_size : (int, int)
        ``(width, height)``.
    cells : (int, int)
        Cells across and down.

    Returns
    -------
    mean : (rows, cols, 2) float array
        Mean residual ``(du, dv)`` per cell, pixels (NaN in a cell without corners).
    count : (rows, cols) int array
        Corners per cell.
    """
    uv, r = np.concatenate(corners), np.concatenate(residuals)
    iu = np.clip((uv[:, 0] + 0.5) * cells[0] // image_size[0], 0, cells[0] - 1).astype(int)
    iv = np.clip((uv[:, 1] + 0.5) * cells[1] // image_size[1], 0, cells[1] - 1).astype(int)
    cell = iv * cells[0] + iu
    n = np.bincount(cell, minlength=cells[0] * cells[1])
    sums = np.stack([np.bincount(cell, r[:, k], minlength=n.size) for k in (0, 1)], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = sums / n[:, None]
    return mean.reshape(cells[1], cells[0], 2), n.reshape(cells[1], cells[0])


def _residual_pattern(corners: list[NDArray], residuals: list[NDArray],
                      image_size: tuple[int, int], cells: tuple[int, int]) -> tuple[float, float]:
    """Mean residual per image cell: its RMS (px) and chi-square ratio against pure noise."""
    mean_grid, n_grid = residual_cell_means(corners, residuals, image_size, cells)
    n, ok = n_grid.ravel(), n_grid.ravel() >= 5
    if not ok.any():
        return 0.0, 0.0
    mean = mean_grid.reshape(-1, 2)[ok]
    sigma2 = float(np.mean(np.concatenate(residuals)**2))  # per axis, model error included
    ratio = float(np.sum(n[ok, None] * mean**2) / max(sigma2, 1e-18) / (2 * ok.sum()))
    return float(np.sqrt(np.mean(np.sum(mean**2, axis=1)))), ratio


def _coverage(corners: list[NDArray], image_size: tuple[int, int],
              cells: tuple[int, int]) -> NDArray[np.int_]:
    uv = np.concatenate(corners)
    w, h = image_size
    hist, _, _ = np.histogram2d(uv[:, 1], uv[:, 0], bins=(cells[1], cells[0]),
                                range=((-0.5, h - 0.5), (-0.5, w - 0.5)))
    return hist.astype(int)


def _warnings(r: IntrinsicsResult, corners: list[NDArray], image_size: tuple[int, int],
              config: IntrinsicsConfig) -> list[str]:
    msgs = []
    n = len(r.view_names)
    if n < config.recommended_views:
        msgs.append(f"only {n} views used; {config.recommended_views} or more give reliable "
                    "intrinsics")
    missing = _unobserved_corners(corners, image_size, config.corner_region)
    if missing:
        msgs.append(f"{COVERAGE_WARNING}: {', '.join(missing)}; distortion "
                    "there is extrapolated: add views with the board in those corners")
    msgs += _tilt_warnings(r.T_cam_board, r.tilt_deg, config.min_tilt_deg)
    if r.cross_validation_px is not None and r.cross_validation_expected_px is not None:
        ratio = r.cross_validation_px / max(r.cross_validation_expected_px, 1e-9)
        if ratio > config.cv_ratio_warn and r.cross_validation_px > 0.1:
            msgs.append(f"cross-validation: the two halves of the views disagree by "
                        f"{r.cross_validation_px:.2f} px, {ratio:.1f} times what corner noise "
                        f"explains: {_model_hint(config)}, or the board is not flat")
    if r.pattern_ratio > config.pattern_ratio_warn and r.pattern_px > 0.02:
        msgs.append(f"residuals depend on the image position (cell means {r.pattern_px:.3f} px "
                    f"RMS, {r.pattern_ratio:.1f} times what noise leaves): {_model_hint(config)}, "
                    "or the board is not flat; see residuals.png")
    msgs += _model_warnings(r, config)
    if r.rms_px > 1.0:
        msgs.append(f"RMS reprojection error {r.rms_px:.2f} px is high for a sharp board; check "
                    "focus, motion blur and board flatness")
    msgs += _warp_warnings(r, config)
    return msgs


def _model_hint(config: IntrinsicsConfig) -> str:
    if config.rational:  # the richest model already: more model will not help
        return ("the rational model does not explain it either: the views may not determine "
                "it (see the coefficients' warning, if any)")
    if not config.fix_k3:   # k3 is free already: the rational model is what is left
        return "the lens may need the rational model (--rational)"
    return "the lens may need another model (--free-k3 or --rational)"


def _model_warnings(r: IntrinsicsResult, config: IntrinsicsConfig) -> list[str]:
    """An implausible fx/fy, and rational coefficients the views do not determine."""
    msgs = []
    ratio = r.camera.fx / r.camera.fy
    if not config.fix_aspect and abs(ratio - 1) > config.max_aspect_deviation:
        msgs.append(f"fx/fy = {ratio:.3f}: implausible for a sensor with square pixels; the "
                    "views do not pin down the focal lengths: tilt the board more (30-45 deg "
                    "about both axes) and fill the image, or fix the aspect ratio "
                    "(--fix-aspect)")
    if config.rational:
        msgs += _rational_warnings(r)
    return msgs


def _rational_warnings(r: IntrinsicsResult) -> list[str]:
    """Rational coefficients the views leave loose, or determine only in combination.

    The rational model divides ``1 + k1 r^2 + k2 r^4 + k3 r^6`` by ``1 + k4 r^2 + ...``: where
    a numerator and a denominator coefficient rise together (correlation above 0.98), the views
    fix only their combination, and the fitted lens is one of many that agree on the observed
    region and part beyond it.
    """
    names = list(r.param_names)
    s = np.sqrt(np.clip(np.diag(r.cov), 1e-300, None))
    corr = r.cov / np.outer(s, s)
    tied = [f"{a}/{b} ({corr[names.index(a), names.index(b)]:.3f})"
            for a, b in (("k1", "k4"), ("k2", "k5"), ("k3", "k6"))
            if a in names and b in names and corr[names.index(a), names.index(b)] > 0.98]
    std = r.std
    loose = [n for n in ("k4", "k5", "k6") if n in std
             and std[n] > abs(float(r.camera.dist[_DIST_NAMES.index(n)]))]
    if not tied and not loose:
        return []
    what = "; ".join(filter(None, [
        f"{', '.join(loose)} have standard deviations larger than their values" if loose else "",
        f"numerator and denominator coefficients move together: {', '.join(tied)}"
        if tied else ""]))
    return [f"the rational model's coefficients are not determined by these views ({what}): "
            "the fit holds on the observed region but its coefficients mean little beyond it; "
            "add views that fill the image's corners and edges at several distances, or use "
            "the default model (or --free-k3)"]


def _warp_warnings(r: IntrinsicsResult, config: IntrinsicsConfig) -> list[str]:
    if r.board_warp_mm is None or r.board_warp_std_mm is None:
        return []
    c, s = np.abs(r.board_warp_mm), r.board_warp_std_mm
    if not np.any((c > config.warp_warn_mm) & (c > config.warp_warn_sigmas * s)):
        return []
    return [f"the board is not flat: bent by c_x = {r.board_warp_mm[0]:.2f} +- {s[0]:.2f} mm, "
            f"c_y = {r.board_warp_mm[1]:.2f} +- {s[1]:.2f} mm (its centre "
            f"{r.board_warp_mm.sum():.2f} mm out of plane); the fit models the bend, but a board "
            "on glass or metal calibrates better"]


def _unobserved_corners(corners: list[NDArray], image_size: tuple[int, int],
                        frac: float) -> list[str]:
    uv = np.concatenate(corners)
    w, h = image_size
    left, right = uv[:, 0] < frac * w, uv[:, 0] > (1 - frac) * w
    top, bottom = uv[:, 1] < frac * h, uv[:, 1] > (1 - frac) * h
    regions = {"top-left": top & left, "top-right": top & right,
               "bottom-left": bottom & left, "bottom-right": bottom & right}
    return [name for name, m in regions.items() if not m.any()]


def _tilt_warnings(T: NDArray, tilt_deg: NDArray, min_tilt_deg: float) -> list[str]:
    tilted = tilt_deg >= min_tilt_deg
    if tilted.sum() < 2:
        return [f"only {int(tilted.sum())} view(s) with the board tilted by {min_tilt_deg:g} deg "
                "or more: focal length and distance trade off; tilt the board in several views"]
    normal = T[tilted, :2, 2]  # the board normal's image-plane part: the direction of tilt
    phi = np.arctan2(normal[:, 1], normal[:, 0])
    if abs(np.mean(np.exp(2j * phi))) > 0.95:
        return ["the board is tilted about one axis only; tilt it about the other axis too"]
    return []
