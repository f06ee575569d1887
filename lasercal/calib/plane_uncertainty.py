"""How far to trust the laser plane: its covariance, leave-one-pose-out, the intrinsics' share.

:func:`plane_params_cov` propagates the image-space fit's covariance of the plane's local
parameters to (tilt, baseline, roll): sampling error. :func:`plane_cov_from_intrinsics` adds what
the camera's own uncertainty does to the plane (each intrinsic perturbed by its sigma, the poses
re-solved and the plane refitted). :func:`leave_one_pose_out` predicts each pose's stripe from a
plane fitted without it, the check a user without ground truth has; :func:`jackknife_std` reads a
spread off those planes that also shows model error (a bent board, a wrong lens model).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.calib.plane_refine import (
    PlaneRefinement,
    refine_plane_fixed_poses,
    stripe_line_residuals_px,
)
from lasercal.calib.stripe_points import (
    BoardPose,
    StripePoints,
    board_pose_from_corners,
    stripe_points_on_board_plane,
)
from lasercal.camera import Camera
from lasercal.errors import ConfigError
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard

__all__ = [
    "PlaneStd",
    "jackknife_std",
    "leave_one_pose_out",
    "plane_cov_from_intrinsics",
    "plane_params_cov",
]

_DEG = 180.0 / np.pi


@dataclass(frozen=True)
class PlaneStd:
    """Standard deviations of the plane's parameters, in the rig file's units.

    ``normal_deg`` is the RMS angle error of the normal (both of its tangent directions).
    """

    tilt_deg: float
    baseline_m: float
    roll_deg: float
    normal_deg: float

    @classmethod
    def from_cov(cls, cov: NDArray[np.float64], normal_std_rad: float) -> PlaneStd:
        """From a covariance of (tilt_rad, baseline_m, roll_rad) and the normal's std.

        Parameters
        ----------
        cov : (3, 3) float array
            As :func:`plane_params_cov` returns it.
        normal_std_rad : float

        Returns
        -------
        PlaneStd
        """
        std = np.sqrt(np.clip(np.diag(cov), 0, None))
        return cls(tilt_deg=float(std[0] * _DEG), baseline_m=float(std[1]),
                   roll_deg=float(std[2] * _DEG), normal_deg=float(normal_std_rad * _DEG))

    def as_dict(self) -> dict[str, float]:
        """The JSON-able mapping ``{tilt_deg, baseline_m, roll_deg, normal_deg}``.

        Returns
        -------
        dict
        """
        return {"tilt_deg": self.tilt_deg, "baseline_m": self.baseline_m,
                "roll_deg": self.roll_deg, "normal_deg": self.normal_deg}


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
    T_pnp = [p.T_cam_board for p in poses]
    miss_px, miss_mm, planes = np.zeros(n_poses), np.zeros(n_poses), []
    for g in range(n_poses):
        keep = points.pose_id != g
        held = [replace(poses[i], T_cam_board=T_fit[i]) for i in range(n_poses)]
        plane = refine_plane_fixed_poses(start, points, held, camera, keep=keep)
        planes.append(plane)
        sel = points.pose_id == g
        T = poses[g].T_cam_board
        r = stripe_line_residuals_px(plane, points, T_pnp, camera)[sel]
        miss_px[g] = float(np.sqrt(np.mean(r**2)))
        p = stripe_points_on_board_plane(points.uv[sel], camera, T)
        miss_mm[g] = float(np.sqrt(np.mean(_dist_to_line_on_board(p, plane, T) ** 2)) * 1e3)
    return miss_px, miss_mm, planes


def _dist_to_line_on_board(p: NDArray[np.float64], plane: LaserPlane, T: NDArray[np.float64]
                           ) -> NDArray[np.float64]:
    """Distance (metres) of points on the board plane from the board/sheet intersection line."""
    b = T[:3, 2]
    direction = np.cross(plane.n, b)
    direction /= np.linalg.norm(direction)
    across = np.cross(b, direction)  # in the board plane, perpendicular to the line
    # signed distance along `across` to the sheet: (n.p - k) / (n . across)
    return (p @ plane.n - plane.k) / (plane.n @ across)


def jackknife_std(planes: Sequence[LaserPlane], plane: LaserPlane) -> PlaneStd:
    """Jackknife over poses of (tilt, baseline, roll, normal angle): a model-error-aware check.

    The spread of the leave-one-pose-out planes, scaled by ``(G - 1) / G``: it grows with
    anything that differs between poses (a bent board, a lens model that is off in one part of
    the image), not only with pixel noise.

    Parameters
    ----------
    planes : sequence of LaserPlane
        The planes fitted without each pose (:func:`leave_one_pose_out`).
    plane : LaserPlane
        The plane fitted to all poses (the normal's tangent directions are taken at it).

    Returns
    -------
    PlaneStd
    """
    n0 = plane.n if plane.n[1] < 0 else -plane.n
    vals = np.array([[p.tilt, p.baseline, p.roll] for p in planes])
    nn = np.array([p.n if p.n[1] < 0 else -p.n for p in planes])
    g = len(planes)
    scale = (g - 1) / g
    var = scale * np.sum((vals - vals.mean(axis=0)) ** 2, axis=0)
    dn = nn - nn.mean(axis=0)
    dn -= np.outer(dn @ n0, n0)
    var_n = scale * np.sum(dn**2)
    return PlaneStd(tilt_deg=float(np.sqrt(var[0]) * _DEG), baseline_m=float(np.sqrt(var[1])),
                    roll_deg=float(np.sqrt(var[2]) * _DEG),
                    normal_deg=float(np.sqrt(var_n) * _DEG))


_INTRINSIC_INDEX = {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}
_DIST_INDEX = {"k1": 0, "k2": 1, "p1": 2, "p2": 3, "k3": 4, "k4": 5, "k5": 6, "k6": 7}
#: ``cv2.fisheye``'s coefficients (``FISHEYE_PARAM_NAMES``' distortion names), in ``dist`` order
_FISHEYE_DIST_INDEX = {"k1": 0, "k2": 1, "k3": 2, "k4": 3}


def _camera_with(camera: Camera, name: str, delta: float) -> Camera:
    """The camera with one intrinsic parameter (OpenCV name) changed by ``delta``."""
    if camera.lens_model == "fisheye":
        return _fisheye_with(camera, name, delta)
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


def _fisheye_with(camera: Camera, name: str, delta: float) -> Camera:
    """:func:`_camera_with` of a fisheye lens: ``k1..k4`` are ``dist[0..3]``, the model kept."""
    K, dist = camera.K.copy(), camera.dist.copy()
    if name in _INTRINSIC_INDEX:
        K[_INTRINSIC_INDEX[name]] += delta
    elif name in _FISHEYE_DIST_INDEX:
        dist[_FISHEYE_DIST_INDEX[name]] += delta
    else:
        raise ConfigError(f"intrinsics_names: unknown parameter {name!r} of a fisheye lens; "
                          "expected fx, fy, cx, cy, k1..k4")
    return Camera(K=K, dist=dist, width=camera.width, height=camera.height, name=camera.name,
                  lens_model="fisheye")


def plane_cov_from_intrinsics(
    ref: PlaneRefinement,
    points: StripePoints,
    poses: Sequence[BoardPose],
    camera: Camera,
    board: Checkerboard,
    *,
    intrinsics_cov: ArrayLike,
    intrinsics_names: Sequence[str],
) -> NDArray[np.float64]:
    """The plane's local-parameter covariance due to the intrinsics' own: ``J C J^T``.

    ``J`` by central differences at +-1 sigma of each intrinsic: the board poses are re-solved
    (PnP) and the plane refitted in image space (:func:`refine_plane_fixed_poses`) with the
    perturbed camera. Add the result to ``ref.cov_nk`` before :func:`plane_params_cov`.

    Parameters
    ----------
    ref : PlaneRefinement
        The refined plane and its tangent basis.
    points : StripePoints
    poses : sequence of BoardPose
        PnP poses (their corners are re-solved with each perturbed camera).
    camera : Camera
    board : Checkerboard
    intrinsics_cov : (P, P) float array
        Covariance of the camera's fitted intrinsics (``IntrinsicsResult.cov``).
    intrinsics_names : sequence of str
        Their OpenCV names (``IntrinsicsResult.param_names``: fx, fy, cx, cy, k1, k2, p1, p2...;
        for a fisheye camera fx, fy, cx, cy, k1..k4, ``cv2.fisheye``'s coefficients).

    Returns
    -------
    (3, 3) float array
        Of (tangent a, tangent b, k) along ``ref.basis``, as ``ref.cov_nk``.

    Raises
    ------
    ConfigError
        A covariance that does not match the names, or an unknown name.
    """
    cov_int = np.asarray(intrinsics_cov, dtype=np.float64)
    names = list(intrinsics_names)
    if cov_int.shape != (len(names), len(names)):
        raise ConfigError(f"intrinsics_cov: shape {cov_int.shape} does not match "
                          f"intrinsics_names ({len(names)} names)")
    n0 = ref.plane.n if ref.plane.n[1] < 0 else -ref.plane.n
    k0 = ref.plane.k if ref.plane.n[1] < 0 else -ref.plane.k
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
            pl = refine_plane_fixed_poses(ref.plane, points, held, cam)
            n, k = (pl.n, pl.k) if pl.n[1] < 0 else (-pl.n, -pl.k)
            vals.append(np.array([(n - n0) @ ref.basis[0], (n - n0) @ ref.basis[1], k - k0]))
        J[:, j] = (vals[0] - vals[1]) / (2 * h)
    return J @ cov_int @ J.T

