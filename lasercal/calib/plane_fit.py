"""The laser plane from 3-D stripe points: RANSAC, then total least squares (paper eq 11-14).

The points (from :mod:`lasercal.calib.stripe_points`) are refused when they span no plane (all on
one 3-D line: :func:`check_plane_geometry`); RANSAC samples three points from three different
poses and keeps the plane with the most points within a distance of it; total least squares on
those inliers gives the plane (:func:`fit_laser_plane`), which
:mod:`lasercal.calib.plane_refine` then refines in the image.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError, DegenerateGeometryError, LasercalWarning
from lasercal.laser_plane import LaserPlane

__all__ = ["PlaneFit", "check_plane_geometry", "fit_laser_plane"]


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
    Plane of eq 11-14 in the general form ``n . p = k`` (``docs/paper-errata.md``).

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
