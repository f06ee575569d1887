"""Calibrate the laser plane from images of its stripe on a checkerboard (paper eq 10-14).

The pipeline, from images (:func:`calibrate_laser`) or from detected corners and stripe centres
(:func:`calibrate_laser_observations`) to a :class:`LaserCalibration` and its
:class:`LaserQuality`. Each pose gives the board's pose and stripe points on the board plane
(:mod:`lasercal.calib.stripe_points`); the plane comes from RANSAC and total least squares
(:mod:`lasercal.calib.plane_fit`), then an image-space refinement jointly with the board poses
(:mod:`lasercal.calib.plane_refine`); the leave-one-pose-out check, the covariance and the
intrinsics' share of it are in :mod:`lasercal.calib.plane_uncertainty`. Poses that cannot be used
are skipped with a warning naming the file and the reason. Tilt ``alpha``, baseline ``d`` and roll
are read off per ``docs/conventions.md``. The no-checkerboard (known-distance) mode is in
:mod:`lasercal.calib.known_distance`.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.calib.board import BoardConfig, detect_board
from lasercal.calib.plane_fit import PlaneFit, check_plane_geometry, fit_laser_plane
from lasercal.calib.plane_refine import PlaneRefinement, refine_plane_image_space
from lasercal.calib.plane_uncertainty import (
    PlaneStd,
    jackknife_std,
    leave_one_pose_out,
    plane_cov_from_intrinsics,
    plane_params_cov,
)
from lasercal.calib.stripe_points import (
    BoardPose,
    StripeObservation,
    StripePoints,
    board_pose_from_corners,
    corners_clear_of_stripe,
    stripe_points_on_board,
    stripe_points_on_board_plane,
)
from lasercal.camera import Camera
from lasercal.errors import InputImageError, LasercalWarning
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard
from lasercal.sensing.image_header import image_header_size
from lasercal.sensing.images import TWIN_CONVENTIONS, expand_inputs, load_image, pair_twins
from lasercal.sensing.stripe import StripeConfig, choose_color, detect_stripe, stripe_score
from lasercal.sensing.stripe.color import ColorChoice, combine_choices

__all__ = [
    "LaserCalibConfig",
    "LaserCalibration",
    "LaserQuality",
    "PoseQuality",
    "StripeImage",
    "calibrate_laser",
    "calibrate_laser_observations",
]

#: Poses whose images vote for the laser's colour (``color="auto"``).
_COLOR_POSES = 5
#: A pixel this bright in every channel is taken as saturated white.
_SATURATED_DN = 250
#: Centres beside the board that make "off the board" the reason (fewer: noise).
_MIN_BESIDE = 20

_STD_WHAT = ("1-sigma sampling error: covariance of the joint image-space fit with per-pose "
             "stripe offset/slope random effects, plus the intrinsics' covariance when given "
             "(includes_intrinsics); not lens-model error")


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
    twin_suffixes : (str, str) or "auto"
        File-stem suffixes of the laser-on and laser-off twins; ``auto``: the convention of
        :data:`lasercal.sensing.images.TWIN_CONVENTIONS` that pairs the most files
        (``NAME_on``/``NAME_off`` when none does).
    stripe : lasercal.sensing.stripe.StripeConfig or None
        Stripe detector settings (its defaults when None); its ``color`` is replaced by the
        run's (``color``).
    color : {"auto", "red", "green", "blue", "white"}
        The laser's colour. ``auto``: chosen on the first poses' images
        (:func:`lasercal.sensing.stripe.color.combine_choices` of
        :func:`lasercal.sensing.stripe.choose_color`), reported in ``LaserCalibration.color``.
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
    twin_suffixes: tuple[str, str] | Literal["auto"] = "auto"
    stripe: StripeConfig | None = None
    board: BoardConfig | None = None
    color: str = "auto"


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
class PoseQuality:
    """The figures of one used stripe pose.

    Attributes
    ----------
    file : str
        The pose's name (its laser-on file).
    n_points : int
        Stripe centres used.
    rms_mm : float
        RMS distance of its centres, on the refined board plane, from the plane.
    rms_px : float
        RMS of its centres' residuals from the predicted stripe line (refined poses).
    loo_miss_px, loo_miss_mm : float
        Leave-one-pose-out miss: RMS distance of its centres from the stripe predicted by a
        plane fitted without it (pixels in the image, mm on the board).
    depth_m : float
        Mean depth of its centres.
    corner_rms_px : float
        Its board corners' RMS residual after refined PnP.
    """

    file: str
    n_points: int
    rms_mm: float
    rms_px: float
    loo_miss_px: float
    loo_miss_mm: float
    depth_m: float
    corner_rms_px: float

    def as_dict(self) -> dict[str, Any]:
        """The JSON-able mapping of the fields, in their order.

        Returns
        -------
        dict
        """
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class LaserQuality:
    """The figures that say how far to trust a laser-plane calibration.

    Attributes
    ----------
    normal : (float, float, float)
        Unit normal of the plane, frame C, pointing up (negative y).
    offset_m : float
        ``k`` in ``normal . p = k`` with that normal, metres.
    tilt_deg, baseline_m, roll_deg : float
        The paper's ``alpha`` and ``d``, and the sheet's roll.
    std : PlaneStd
        1-sigma sampling error from the joint image-space fit's covariance (with per-pose stripe
        offset/slope random effects), plus the intrinsics' covariance when
        ``std_includes_intrinsics``; not lens-model error.
    std_includes_intrinsics : bool
        Whether the intrinsics' covariance was propagated into ``std``.
    jackknife_std : PlaneStd
        Jackknife over poses of the leave-one-out planes: shows model error too.
    rms_mm, max_mm : float
        RMS and largest distance of the used centres (on the refined board planes) from the plane.
    rms_px : float
        RMS of the centres' residuals from the predicted stripe lines.
    sigma_stripe_px, sigma_corner_px : float
        Noise levels of stripe centres and corners estimated by the refinement.
    stripe_noise_correlation : float
        Variance inflation of the stripe residuals' correlation along the stripe.
    pose_stripe_bias_px : (float, float) or None
        Std of the per-pose stripe offset (px) and slope (px per 100 px) random effects; None
        without random effects.
    per_pose : tuple of PoseQuality
        In ``LaserCalibration.pose_names`` order.
    loo_miss_px, loo_miss_mm : float
        RMS over poses of the leave-one-pose-out miss.
    loo_max_px : float
        The largest pose's leave-one-pose-out miss.
    n_poses, n_points : int
        Poses and stripe centres used.
    depth_range_m : (float, float)
        Smallest and largest mean depth of a pose.
    orientation : str
        The stripes' orientation: ``"horizontal"``, ``"vertical"`` or ``"mixed"``.
    refine : str
        ``LaserCalibConfig.refine``.
    warnings : tuple of str
        Poses whose leave-one-out miss stands out, weak geometry, skipped poses.
    std_given_camera : PlaneStd
        ``std`` without the intrinsics' share (the camera taken as exact).
    """

    normal: tuple[float, float, float]
    offset_m: float
    tilt_deg: float
    baseline_m: float
    roll_deg: float
    std: PlaneStd
    std_includes_intrinsics: bool
    jackknife_std: PlaneStd
    rms_mm: float
    max_mm: float
    rms_px: float
    sigma_stripe_px: float
    sigma_corner_px: float
    stripe_noise_correlation: float
    pose_stripe_bias_px: tuple[float, float] | None
    per_pose: tuple[PoseQuality, ...]
    loo_miss_px: float
    loo_miss_mm: float
    loo_max_px: float
    n_poses: int
    n_points: int
    depth_range_m: tuple[float, float]
    orientation: str
    refine: str
    warnings: tuple[str, ...]
    std_given_camera: PlaneStd

    def as_dict(self) -> dict[str, Any]:
        """JSON-able figures for ``Rig.laser_quality`` and the report's ``summary.json``.

        Returns
        -------
        dict
            The fields under their names (``std`` also holds ``what`` and
            ``includes_intrinsics``; ``pose_stripe_bias_px`` is ``{offset_px,
            slope_px_per_100px}``), lists for tuples.
        """
        bias = self.pose_stripe_bias_px
        return {
            "normal": list(self.normal), "offset_m": self.offset_m, "tilt_deg": self.tilt_deg,
            "baseline_m": self.baseline_m, "roll_deg": self.roll_deg,
            "std": {**self.std.as_dict(), "what": _STD_WHAT,
                    "includes_intrinsics": self.std_includes_intrinsics},
            "jackknife_std": self.jackknife_std.as_dict(),
            "rms_mm": self.rms_mm, "max_mm": self.max_mm, "rms_px": self.rms_px,
            "sigma_stripe_px": self.sigma_stripe_px, "sigma_corner_px": self.sigma_corner_px,
            "stripe_noise_correlation": self.stripe_noise_correlation,
            "pose_stripe_bias_px": None if bias is None else {
                "offset_px": bias[0], "slope_px_per_100px": bias[1]},
            "per_pose": [p.as_dict() for p in self.per_pose],
            "loo_miss_px": self.loo_miss_px, "loo_miss_mm": self.loo_miss_mm,
            "loo_max_px": self.loo_max_px, "n_poses": self.n_poses, "n_points": self.n_points,
            "depth_range_m": list(self.depth_range_m), "orientation": self.orientation,
            "refine": self.refine, "warnings": list(self.warnings),
            "std_given_camera": self.std_given_camera.as_dict(),
        }


@dataclass(frozen=True)
class LaserCalibration:
    """Result of :func:`calibrate_laser`.

    ``plane``: the laser plane in frame C; ``cov``: 3x3 covariance of (tilt_rad, baseline_m,
    roll_rad), sampling error only; ``quality``: the figures that say how far to trust it;
    ``skipped``: (file, reason) per rejected pose; ``points``: the stripe points used;
    ``residual_px`` (N,): each used centre's distance from its pose's predicted stripe line
    (px, refined poses); ``pose_names``: the used poses, in ``points.pose_id`` order;
    ``color``: the laser colour the stripes were detected as, and why (None: calibrated from
    observations, not images).
    """

    plane: LaserPlane
    cov: NDArray[np.float64]
    quality: LaserQuality
    skipped: list[tuple[str, str]] = field(default_factory=list)
    n_poses_used: int = 0
    points: StripePoints | None = None
    residual_px: NDArray[np.float64] | None = None
    pose_names: tuple[str, ...] = ()
    color: ColorChoice | None = None


@dataclass(frozen=True)
class _UsedPoses:
    """The poses the plane is fitted to: names, PnP poses, stripe points, stripe orientations."""

    names: list[str]
    poses: list[BoardPose]
    points: StripePoints
    orientation: list[str]


# --------------------------------------------------------------------------------------------
# From detected corners and stripe centres
# --------------------------------------------------------------------------------------------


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
                                 sigma_px=ob.sigma_px, white_only=config.white_only,
                                 edge_guard_m=config.edge_guard_m)
    if len(pts.p_cam) < config.min_points_per_pose and ob.hint:
        return (f"too few usable centres ({len(pts.p_cam)} on the board, need "
                f"{config.min_points_per_pose}): {ob.hint}")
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
    names: list[str] = []
    poses: list[BoardPose] = []
    parts: list[StripePoints] = []
    orient: list[str] = []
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
        ``cov`` and ``quality.std`` (``quality.std_given_camera`` keeps the part without).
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
    ConfigError
        ``intrinsics_cov`` that does not match ``intrinsics_names``, or an unknown name.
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
        fit, used = _robust_fit(names, poses, parts, orient, config, skip, rng)
    geometry_warnings = [str(w.message) for w in caught if "pose skipped" not in str(w.message)]
    for w in caught:
        warnings.warn(w.message, LasercalWarning, stacklevel=2)
    ref = _refine(fit, used, camera, board, config)
    miss_px, miss_mm, loo = leave_one_pose_out(used.points, used.poses, ref.T_cam_board, camera,
                                               ref.plane)
    cov, std, std_given_camera = _plane_cov(ref, used, camera, board, intrinsics_cov,
                                            intrinsics_names)
    loo_warnings = _loo_warnings(used.names, miss_px, config.loo_warn_px)
    for msg in loo_warnings:
        warnings.warn(msg, LasercalWarning, stacklevel=2)
    quality = _quality(used, ref, camera, config, miss_px=miss_px, miss_mm=miss_mm,
                       loo_planes=loo, std=std, std_given_camera=std_given_camera,
                       includes_intrinsics=intrinsics_cov is not None,
                       notes=loo_warnings + geometry_warnings + [f"{f}: {r}" for f, r in skip])
    res = np.zeros(len(used.points.pose_id))
    for g, r in enumerate(ref.stripe_res_px):
        res[used.points.pose_id == g] = r
    return LaserCalibration(plane=ref.plane, cov=cov, quality=quality, skipped=skip,
                            n_poses_used=len(used.poses), points=used.points, residual_px=res,
                            pose_names=tuple(used.names))


def _robust_fit(
    names: list[str], poses: list[BoardPose], parts: list[StripePoints], orient: list[str],
    config: LaserCalibConfig, skip: list[tuple[str, str]],
    rng: int | np.random.Generator | None,
) -> tuple[PlaneFit, _UsedPoses]:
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
            return fit, _UsedPoses(names, poses, _subset(pts, fit.inlier), orient)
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


def _refine(fit: PlaneFit, used: _UsedPoses, camera: Camera, board: Checkerboard,
            config: LaserCalibConfig) -> PlaneRefinement:
    """The image-space refinement ``config.refine`` asks for (``"none"``: the TLS plane kept)."""
    if config.refine == "none":
        ref = refine_plane_image_space(fit.plane, used.points, used.poses, camera, board,
                                       joint=False, random_effects=config.random_effects)
        return replace(ref, plane=fit.plane, T_cam_board=[p.T_cam_board for p in used.poses])
    return refine_plane_image_space(fit.plane, used.points, used.poses, camera, board,
                                    joint=config.refine == "joint",
                                    random_effects=config.random_effects)


def _plane_cov(ref: PlaneRefinement, used: _UsedPoses, camera: Camera, board: Checkerboard,
               intrinsics_cov: ArrayLike | None, intrinsics_names: Sequence[str] | None
               ) -> tuple[NDArray[np.float64], PlaneStd, PlaneStd]:
    """Covariance of (tilt, baseline, roll), its std, and the std with the camera taken as exact.

    With ``intrinsics_cov`` the covariance includes the intrinsics' share.
    """
    cov0, normal_std0 = plane_params_cov(ref.plane, ref.cov_nk, ref.basis)
    cov, normal_std = cov0, normal_std0
    if intrinsics_cov is not None:
        extra = plane_cov_from_intrinsics(ref, used.points, used.poses, camera, board,
                                          intrinsics_cov=intrinsics_cov,
                                          intrinsics_names=list(intrinsics_names or []))
        cov, normal_std = plane_params_cov(ref.plane, ref.cov_nk + extra, ref.basis)
    return cov, PlaneStd.from_cov(cov, normal_std), PlaneStd.from_cov(cov0, normal_std0)


def _loo_warnings(names: Sequence[str], miss_px: NDArray[np.float64], warn_px: float
                  ) -> list[str]:
    """A warning for each pose whose leave-one-out miss exceeds ``warn_px`` and 3x the median."""
    out = []
    med = float(np.median(miss_px))
    for g, name in enumerate(names):
        if miss_px[g] > warn_px and miss_px[g] > 3 * med:
            out.append(f"{name}: leave-one-out miss {miss_px[g]:.2f} px is over 3x the median "
                       f"({med:.2f} px): bent board, a moved laser, or a bad board pose")
    return out


def _per_pose(used: _UsedPoses, ref: PlaneRefinement, camera: Camera,
              miss_px: NDArray[np.float64], miss_mm: NDArray[np.float64]
              ) -> tuple[list[PoseQuality], NDArray[np.float64]]:
    """Each pose's figures, and every used centre's distance from the plane (metres)."""
    pts, plane = used.points, ref.plane
    per_pose, dist_all = [], []
    for g, name in enumerate(used.names):
        sel = pts.pose_id == g
        p = stripe_points_on_board_plane(pts.uv[sel], camera, ref.T_cam_board[g])
        dist = plane.signed_distance(p)
        dist_all.append(dist)
        per_pose.append(PoseQuality(
            file=name, n_points=int(sel.sum()), rms_mm=float(np.sqrt(np.mean(dist**2)) * 1e3),
            rms_px=float(np.sqrt(np.mean(ref.stripe_res_px[g] ** 2))),
            loo_miss_px=float(miss_px[g]), loo_miss_mm=float(miss_mm[g]),
            depth_m=float(np.mean(p[:, 2])), corner_rms_px=float(used.poses[g].reproj_rms_px)))
    return per_pose, np.concatenate(dist_all)


def _quality(used: _UsedPoses, ref: PlaneRefinement, camera: Camera, config: LaserCalibConfig, *,
             miss_px: NDArray[np.float64], miss_mm: NDArray[np.float64],
             loo_planes: list[LaserPlane], std: PlaneStd, std_given_camera: PlaneStd,
             includes_intrinsics: bool, notes: list[str]) -> LaserQuality:
    """The :class:`LaserQuality` of a refined plane (``notes``: its warnings)."""
    plane = ref.plane
    n = plane.n if plane.n[1] < 0 else -plane.n
    per_pose, d = _per_pose(used, ref, camera, miss_px, miss_mm)
    kinds = sorted(set(used.orientation))
    return LaserQuality(
        normal=(float(n[0]), float(n[1]), float(n[2])),
        offset_m=float(plane.k if plane.n[1] < 0 else -plane.k),
        tilt_deg=float(np.rad2deg(plane.tilt)), baseline_m=float(plane.baseline),
        roll_deg=float(np.rad2deg(plane.roll)), std=std,
        std_includes_intrinsics=includes_intrinsics,
        jackknife_std=jackknife_std(loo_planes, plane),
        rms_mm=float(np.sqrt(np.mean(d**2)) * 1e3), max_mm=float(np.max(np.abs(d)) * 1e3),
        rms_px=float(np.sqrt(np.mean(np.concatenate(ref.stripe_res_px) ** 2))),
        sigma_stripe_px=ref.sigma_stripe_px, sigma_corner_px=ref.sigma_corner_px,
        stripe_noise_correlation=ref.noise_correlation, pose_stripe_bias_px=ref.tau,
        per_pose=tuple(per_pose), loo_miss_px=float(np.sqrt(np.mean(miss_px**2))),
        loo_miss_mm=float(np.sqrt(np.mean(miss_mm**2))), loo_max_px=float(np.max(miss_px)),
        n_poses=len(used.names), n_points=int(len(d)),
        depth_range_m=(float(min(p.depth_m for p in per_pose)),
                       float(max(p.depth_m for p in per_pose))),
        orientation=kinds[0] if len(kinds) == 1 else "mixed", refine=config.refine,
        warnings=tuple(notes), std_given_camera=std_given_camera)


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
    stripe_inputs: str | os.PathLike[str] | Sequence[str | os.PathLike[str] | StripeImage],
    config: LaserCalibConfig, skipped: list[tuple[str, str]],
) -> list[_Source]:
    """Expand folders/files into poses: on/off twins by name, single images, in-memory views."""
    items = ([stripe_inputs] if isinstance(stripe_inputs, str | os.PathLike)
             else list(stripe_inputs))
    mem = [s for s in items if isinstance(s, StripeImage)]
    paths = expand_inputs([s for s in items if not isinstance(s, StripeImage)]) if len(
        mem) < len(items) else []
    on, off = _twin_convention(paths, config.twin_suffixes)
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


def _twin_convention(paths: Sequence[Path],
                     given: tuple[str, str] | Literal["auto"]) -> tuple[str, str]:
    if given != "auto":
        return given
    counts = {c: len(pair_twins(paths, on=c[0], off=c[1]).pairs)
              for c in TWIN_CONVENTIONS.values()}
    best = max(counts, key=lambda c: counts[c])  # the first (_on/_off) on a tie
    return best if counts[best] else TWIN_CONVENTIONS["on_off"]


def _image_size(image: Path | NDArray[np.uint8]) -> tuple[int, int] | None:
    """``(width, height)`` of an in-memory image, or of a file from its header (not decoded)."""
    if not isinstance(image, Path):
        return int(np.shape(image)[1]), int(np.shape(image)[0])
    try:
        return image_header_size(image.read_bytes())
    except (OSError, InputImageError):  # unreadable or corrupt: the pose is skipped later
        return None


def _check_sizes(sources: Sequence[_Source], camera: Camera) -> None:
    """Refuse the first image whose size is not the camera's, before anything is detected.

    Raises
    ------
    InputImageError
        Names the file and both sizes.
    """
    for src in sources:
        for image in (src.on, src.off):
            size = None if image is None else _image_size(image)
            if size is not None and size != (camera.width, camera.height):
                name = str(image) if isinstance(image, Path) else src.name
                raise InputImageError(
                    f"{name}: image is {size[0]}x{size[1]} but the rig's camera is "
                    f"{camera.width}x{camera.height}; calibrate the camera at this resolution "
                    "or give images of the rig's size")


def _load(src: _Source) -> tuple[NDArray[np.uint8], NDArray[np.uint8] | None]:
    on = load_image(src.on) if isinstance(src.on, Path) else np.asarray(src.on)
    off = None if src.off is None else (load_image(src.off) if isinstance(src.off, Path)
                                        else np.asarray(src.off))
    return on, off


def _run_color(sources: Sequence[_Source], config: LaserCalibConfig) -> ColorChoice:
    """The run's laser colour: the option's, or a vote over the first poses' images."""
    if config.color != "auto":
        return ColorChoice("white" if config.color == "gray" else config.color, "option", {})
    detector = config.stripe or StripeConfig()
    choices = []
    for src in sources[:_COLOR_POSES]:
        on, off = _load(src)
        if off is None or off.shape == on.shape:  # a mismatch is the pose's own error, later
            choices.append(choose_color(on, off=off, config=detector, name=src.name))
    return combine_choices(choices, name=f"{len(choices)} stripe image(s)")


def _board_box(corners: NDArray[np.float64], board: Checkerboard,
               shape: tuple[int, ...]) -> tuple[int, int, int, int]:
    """``(v0, v1, u0, u1)``: the inner corners' bounding box grown by a square on every side.

    The printed pattern reaches one square beyond the inner corners, where centres still count.
    """
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    square = float(np.max((hi - lo) / (max(board.cols, board.rows) - 1)))
    u0, v0 = np.floor(lo - square).astype(int)
    u1, v1 = np.ceil(hi + square).astype(int)
    h, w = shape[:2]
    return max(v0, 0), min(v1, h), max(u0, 0), min(u1, w)


def _count_inside(uv: NDArray[np.float64], box: tuple[int, int, int, int]) -> int:
    v0, v1, u0, u1 = box
    return int(np.count_nonzero((uv[:, 0] >= u0) & (uv[:, 0] < u1) & (uv[:, 1] >= v0)
                                & (uv[:, 1] < v1)))


def _stripe_hint(on: NDArray[np.uint8], off: NDArray[np.uint8] | None, cfg: StripeConfig,
                 box: tuple[int, int, int, int], near: int, found: int) -> str:
    """Why the detector found few centres on the board: the first cause the images show."""
    v0, v1, u0, u1 = box
    if v1 - v0 < 3 or u1 - u0 < 3:
        return "the board is at the image's edge"
    used = "white" if cfg.color == "gray" else cfg.color
    seen = choose_color(on, off=off, config=cfg, region=box)
    if seen.source != "fallback" and seen.color != used:
        crop = on[v0:v1, u0:u1]
        white = np.all(crop >= _SATURATED_DN, axis=2) if crop.ndim == 3 else crop >= _SATURATED_DN
        across = max(white.any(axis=0).mean(), white.any(axis=1).mean())
        if seen.color == "white" and across >= 0.3:
            return (f"saturated: the stripe is white (every channel at {_SATURATED_DN}+) across "
                    f"{100 * across:.0f} % of the board, so its colour is lost; lower the "
                    "exposure or the laser power, or give --color white")
        return (f"wrong colour: on the board the stripe looks {seen.color}, not {used}; give "
                f"--color {seen.color}")
    if found - near >= max(near, _MIN_BESIDE):
        return (f"off the board: {found - near} stripe centres found beside the board and "
                f"{near} on it; aim the stripe across the board")
    score = stripe_score(on, off=off, color=cfg.color)[v0:v1, u0:u1].astype(np.float32)
    rise, line = 0.0, 0.0
    for axis in (0, 1):  # per column (a horizontal stripe), then per row
        peak = np.argmax(score, axis=axis)
        along = float(np.mean(np.abs(np.diff(peak)) <= 2))
        if along > line:
            line = along
            rise = float(np.median(score.max(axis=axis) - np.median(score, axis=axis)))
    if line < 0.3:  # the brightest pixels scatter: no line on the board at all
        return "no stripe on the board: the laser sheet does not reach it (or the laser is off)"
    if rise < 2 * cfg.min_peak:
        return (f"too dim: the stripe rises about {rise:.0f} DN above the board (the detector "
                f"needs {cfg.min_peak:g} DN and {cfg.min_snr:g}x the noise); raise the laser "
                "power or darken the room")
    return ""


def _observe(src: _Source, board: Checkerboard, config: LaserCalibConfig,
             stripe_cfg: StripeConfig) -> StripeObservation | str:
    """Detect the board and the stripe of one pose; a reason string when it fails."""
    on, off = _load(src)
    if off is not None and off.shape != on.shape:
        return f"laser-on and laser-off images differ in size ({on.shape} vs {off.shape})"
    det = detect_stripe(on, off=off, config=stripe_cfg)
    uv = np.asarray(det.uv, dtype=np.float64).reshape(-1, 2)
    found = detect_board(on if off is None else off, board, config=config.board)
    if found is None:
        return "board not found" + ("" if off is not None else " (single image)")
    corners = np.asarray(found.corners_uv, dtype=np.float64)
    box = _board_box(corners, board, on.shape)
    near = _count_inside(uv, box)
    hint = ("" if near >= config.min_points_per_pose
            else _stripe_hint(on, off, stripe_cfg, box, near, len(uv)))
    if len(uv) == 0:
        return hint or "no laser stripe found"
    valid = None if off is not None else corners_clear_of_stripe(
        corners, found.half_window_px, uv)
    return StripeObservation(name=src.name, corners_uv=corners, stripe_uv=uv,
                             sigma_px=np.asarray(det.sigma_px, np.float64),
                             orientation=str(det.orientation), corner_valid=valid, hint=hint)


def calibrate_laser(
    stripe_inputs: str | os.PathLike[str] | Sequence[str | os.PathLike[str] | StripeImage],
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
    lasers, horizontal or vertical stripes (reported in ``quality.orientation``). Poses whose
    board is not found, whose corners fit badly, whose stripe misses the board, or whose twin is
    missing are skipped with a :class:`LasercalWarning` naming the file.

    Parameters
    ----------
    stripe_inputs : path, folder, glob, or sequence of paths and StripeImage
    camera : Camera
        Intrinsics, pinhole or fisheye (the plane is only as good as these).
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
        ``quality`` (:class:`LaserQuality`) holds the plane's parameters, their std (sampling
        error from the joint fit's covariance) and jackknife std, the centres' RMS distance from
        the plane, each pose's figures, the leave-one-pose-out miss, and the warnings.

    Raises
    ------
    InputImageError
        An image whose size is not the camera's (checked first, naming the file), too few
        usable poses (says how many and why), or unreadable inputs.
    DegenerateGeometryError
        Stripe points that span no plane (says what to capture instead).

    Notes
    -----
    Paper eq 10-14 (the plane), with the read-off of ``alpha``, ``d`` and roll of
    ``docs/conventions.md``.
    """
    skipped: list[tuple[str, str]] = []
    observations = []
    sources = _sources(stripe_inputs, config, skipped)
    _check_sizes(sources, camera)
    color = _run_color(sources, config)
    if color.source == "fallback":
        warnings.warn(f"laser colour: no stripe stood out in {color.frame}; detecting a red "
                      "laser (give --color)", LasercalWarning, stacklevel=2)
    stripe_cfg = replace(config.stripe or StripeConfig(), color=color.score)
    for src in sources:
        ob = _observe(src, board, config, stripe_cfg)
        if isinstance(ob, str):
            skipped.append((src.name, ob))
            warnings.warn(f"{src.name}: {ob}; pose skipped", LasercalWarning, stacklevel=2)
        else:
            observations.append(ob)
    result = calibrate_laser_observations(observations, camera, board, config=config, rng=rng,
                                          skipped=skipped, intrinsics_cov=intrinsics_cov,
                                          intrinsics_names=intrinsics_names)
    return replace(result, color=color)
