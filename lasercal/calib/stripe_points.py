"""Stripe observations on board poses, turned into 3-D points of the laser sheet (frame C).

A pose's board corners give the board's pose (refined PnP, :func:`board_pose_from_corners`); in a
single laser-on image the corners whose refinement window the stripe reaches are left out
(:func:`corners_clear_of_stripe`). Stripe centres inside the board's printed pattern, on white
squares and away from square edges, are undistorted and intersected with the board plane
(:func:`stripe_points_on_board`): points of the laser sheet, which :mod:`lasercal.calib.plane_fit`
fits. :func:`stripe_board_poses` plans board poses whose stripe gives many such points (a capture
plan, and the tests' and benchmark's pose generator).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from lasercal.camera import Camera
from lasercal.errors import ConfigError, DegenerateGeometryError
from lasercal.frames import T_from_rvec_tvec
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard

__all__ = [
    "BoardPose",
    "StripeObservation",
    "StripePoints",
    "board_pose_from_corners",
    "corners_clear_of_stripe",
    "stripe_board_poses",
    "stripe_points_on_board",
    "stripe_points_on_board_plane",
]

#: Default distance of kept stripe centres from square edges and the pattern's border, metres.
_EDGE_GUARD_M = 1.5e-3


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
class StripeObservation:
    """What one pose contributes once detected: board corners and stripe centres (pixels).

    ``corners_uv`` (cols*rows, 2) OpenCV order, or None if the board was not found; ``stripe_uv``
    (M, 2) sub-pixel centres; ``sigma_px`` (M,) or None; ``orientation`` of the stripe;
    ``corner_valid`` (cols*rows,) bool or None (all): corners trusted for the pose; ``hint``:
    when few centres were found near the board, what the images suggest is wrong (wrong
    colour, saturated, too dim, off the board), for the message of a pose that is skipped.
    """

    name: str
    corners_uv: NDArray[np.float64] | None
    stripe_uv: NDArray[np.float64]
    sigma_px: NDArray[np.float64] | None = None
    orientation: str = "horizontal"
    corner_valid: NDArray[np.bool_] | None = None
    hint: str = ""


def board_pose_from_corners(
    corners_uv: ArrayLike, camera: Camera, board: Checkerboard, *,
    valid: ArrayLike | None = None,
) -> BoardPose:
    """Board pose from its detected inner corners: ``cv2.solvePnP`` then ``solvePnPRefineLM``.

    A fisheye camera's corners are undistorted with its own model for the PnP, and the pose is
    then refined on their pixel residuals through the fisheye projection (OpenCV's PnP knows
    only the pinhole model).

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
    ConfigError
        If the number of corners does not match the board, or fewer than 6 are valid.
    DegenerateGeometryError
        If ``cv2.solvePnP`` fails, or (fisheye) a corner has no ray.
    """
    uv_all = np.asarray(corners_uv, dtype=np.float64).reshape(-1, 2)
    obj_all = board.corners_board()
    if uv_all.shape[0] != obj_all.shape[0]:
        raise ConfigError(f"corners_uv: {uv_all.shape[0]} corners, board has {obj_all.shape[0]}")
    keep = np.ones(len(uv_all), bool) if valid is None else np.asarray(valid, bool).ravel()
    if keep.shape != (len(uv_all),) or keep.sum() < 6:
        raise ConfigError(f"valid: need a mask of {len(uv_all)} with at least 6 True")
    uv, obj = uv_all[keep], obj_all[keep]
    if camera.lens_model == "fisheye":
        T = _fisheye_pose(obj, uv, camera)
    else:
        ok, rvec, tvec = cv2.solvePnP(obj, uv, camera.K, camera.dist,
                                      flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise DegenerateGeometryError("solvePnP failed on the board corners")
        rvec, tvec = cv2.solvePnPRefineLM(obj, uv, camera.K, camera.dist, rvec, tvec)
        T = T_from_rvec_tvec(rvec, tvec)
    res = camera.project(obj @ T[:3, :3].T + T[:3, 3]) - uv
    rms = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
    return BoardPose(T_cam_board=T, corners_uv=uv_all, reproj_rms_px=rms, corner_valid=keep)


def _fisheye_pose(obj: NDArray[np.float64], uv: NDArray[np.float64], camera: Camera
                  ) -> NDArray[np.float64]:
    """``T_cam_board`` of a fisheye camera's corners: PnP on their rays, then LM in pixels.

    OpenCV's ``solvePnP`` knows only the pinhole model, so it is given the corners' undistorted
    normalised coordinates (the camera's own model) with an identity camera matrix; that pose
    is then refined on the pixel residuals through the fisheye projection, the objective
    ``solvePnPRefineLM`` has for a pinhole lens (corner noise is isotropic in the fisheye
    image, not in the undistorted one, whose scale grows off-axis).
    """
    xy = camera.undistort(uv)
    if not np.all(np.isfinite(xy)):
        raise DegenerateGeometryError("board corners 90 degrees or more off the fisheye's axis "
                                      "have no ray; keep the board nearer the image centre")
    eye = np.eye(3)
    ok, rvec, tvec = cv2.solvePnP(obj, xy, eye, None, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise DegenerateGeometryError("solvePnP failed on the board corners")

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        T = T_from_rvec_tvec(x[:3], x[3:])
        uv_hat, valid = camera.project_masked(obj @ T[:3, :3].T + T[:3, 3])
        # a trial pose with a corner behind the camera: a large, finite residual
        return np.where(valid[:, None], uv_hat - uv, 1e6).ravel()

    sol = least_squares(residuals, np.concatenate([np.ravel(rvec), np.ravel(tvec)]),
                        method="lm")
    return T_from_rvec_tvec(sol.x[:3], sol.x[3:])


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


def _on_board_mask(
    q: NDArray[np.float64], board: Checkerboard, *, white_only: bool, edge_guard_m: float
) -> NDArray[np.bool_]:
    """Board-frame points inside the pattern, away from square edges, on white squares if asked."""
    s, g = board.square_m, edge_guard_m
    x, y = q[:, 0], q[:, 1]
    inside = (x >= -s + g) & (x <= board.cols * s - g) & (y >= -s + g) & (y <= board.rows * s - g)
    fx, fy = np.mod(x, s), np.mod(y, s)
    away = (fx >= g) & (fx <= s - g) & (fy >= g) & (fy <= s - g)
    keep = inside & away
    if white_only:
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
    white_only: bool = True,
    edge_guard_m: float = _EDGE_GUARD_M,
) -> StripePoints:
    """Stripe centres inside the board's pattern, back-projected onto the board plane.

    The pixels are undistorted with the camera's model (rays ``Camera.rays``) and intersected with
    the board plane ``b . p = b . t`` (``b`` the board's z axis in C): ``p = (b.t / b.r) r``.
    Centres outside the printed pattern, near square edges, or (``white_only``) on black squares
    are dropped; what remains are points of the laser sheet in frame C.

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
    white_only : bool
        Keep only centres on white squares (see ``LaserCalibConfig.white_only``).
    edge_guard_m : float
        Drop centres closer than this to a square edge or the pattern's border, metres.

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
    keep[keep] = _on_board_mask(q[keep], board, white_only=white_only, edge_guard_m=edge_guard_m)
    n = int(keep.sum())
    return StripePoints(p_cam=p[keep], pose_id=np.full(n, pose_id, dtype=int), uv=uv[keep],
                        sigma_px=sig[keep])


def stripe_points_on_board_plane(uv: ArrayLike, camera: Camera, T_cam_board: ArrayLike
                                 ) -> NDArray[np.float64]:
    """Back-project pixels onto the board's plane (no masking).

    Unlike :func:`stripe_points_on_board`, no pixel is dropped: it re-projects centres already
    selected onto another estimate of their board's pose (PnP or refined).

    Parameters
    ----------
    uv : (N, 2) float array, pixels
        Observed (distorted) pixels.
    camera : Camera
    T_cam_board : (4, 4) float array
        Board pose, frame B to C.

    Returns
    -------
    (N, 3) float array, metres, frame C
    """
    T = np.asarray(T_cam_board, dtype=np.float64)
    rays = camera.rays(np.asarray(uv, dtype=np.float64).reshape(-1, 2))
    b, t = T[:3, 2], T[:3, 3]
    return ((b @ t) / (rays @ b))[:, None] * rays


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
    usable = _on_board_mask(np.column_stack([x, y]), board, white_only=True,
                            edge_guard_m=_EDGE_GUARD_M)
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
