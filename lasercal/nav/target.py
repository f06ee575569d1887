"""The target marker (paper Sec 3): colour filtering, connected components, floor position.

The paper finds "the target point marked by color labels" by colour filtering and connected
components labelling. lasercal thresholds hue, saturation and value in HSV (OpenCV's 8-bit HSV:
hue 0..179), keeps the largest 8-connected component of at least ``min_area_px`` pixels, and
places it on the floor through the camera model: the ray through the blob's bottom-centre meets
the floor plane (:meth:`lasercal.frames.Mount.floor_plane_cam`) where the post stands; the post's
centre is ``post_radius_m`` further along the horizontal bearing.

How it fails: the default hue window (green) is far from the red laser (hue near 0 or 179), and
pixels whose red channel dominates are rejected explicitly, so the stripe crossing the marker
does not split or shift it beyond the stripe's own few rows. A marker whose foot is hidden (below
the image, behind an obstacle) has a bearing but no reliable range: ``foot_visible`` is False and
``position_robot`` is None, and the policy uses the remembered position instead.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import cast  # cv2's stubs give no dtype (MatLike)

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.camera import Camera
from lasercal.errors import ConfigError, InputImageError
from lasercal.frames import Mount, apply_transform

__all__ = ["TargetConfig", "TargetDetection", "detect_target"]


@dataclass(frozen=True)
class TargetConfig:
    """Colour window and size of the target marker.

    Parameters
    ----------
    hue_range : (2,) int
        OpenCV hue window (0..179, a window with ``lo > hi`` wraps through red). The default
        35..85 is green (the default :class:`lasercal.scene.Target` colour has hue about 57).
    sat_min, val_min : int
        Minimum saturation and value, 0..255 (dark or washed-out pixels have no reliable hue).
    min_area_px : int
        Smallest blob accepted, pixels.
    post_radius_m : float
        Radius of the marker post: its centre lies this far beyond its visible front.
    reject_red : bool
        Reject pixels whose red channel exceeds both others (the laser), whatever the hue window.
    bridge_px : int
        Height of a vertical closing applied to the mask before labelling, pixels: bridges the
        rows where the laser stripe crosses the marker, which would otherwise cut the post in
        two and put the foot of the upper part far behind the real one.
    """

    hue_range: tuple[int, int] = (35, 85)
    sat_min: int = 80
    val_min: int = 40
    min_area_px: int = 20
    post_radius_m: float = 0.08
    reject_red: bool = True
    bridge_px: int = 7

    def __post_init__(self) -> None:
        lo, hi = self.hue_range
        if not (0 <= lo <= 179 and 0 <= hi <= 179):
            raise ConfigError(f"TargetConfig.hue_range: expected two values in 0..179, got "
                             f"{self.hue_range}")
        if not (0 <= self.sat_min <= 255 and 0 <= self.val_min <= 255):
            raise ConfigError("TargetConfig.sat_min/val_min: expected values in 0..255")
        if self.min_area_px < 1 or self.post_radius_m < 0 or self.bridge_px < 0:
            raise ConfigError("TargetConfig: min_area_px must be >= 1, post_radius_m and "
                             "bridge_px >= 0")


@dataclass(frozen=True)
class TargetDetection:
    """The marker found in one image.

    Parameters
    ----------
    center_uv : (2,) tuple
        Centroid of the blob, pixels (column, row).
    foot_uv : (2,) tuple
        Bottom-centre of the blob: where a post meets the floor, pixels.
    area_px : int
        Blob size.
    bbox : (4,) tuple
        ``(u0, v0, width, height)`` of the blob, pixels.
    bearing_rad : float
        Robot-frame bearing of the centroid ray (left positive).
    foot_visible : bool
        The blob does not touch the image's bottom edge (its foot is in view).
    position_robot : (2,) tuple or None
        Floor position ``(x, y)`` of the post's centre in the robot frame, metres; None if the foot
        is not visible or its ray misses the floor.
    """

    center_uv: tuple[float, float]
    foot_uv: tuple[float, float]
    area_px: int
    bbox: tuple[int, int, int, int]
    bearing_rad: float
    foot_visible: bool
    position_robot: tuple[float, float] | None


def _mask(image: NDArray[np.uint8], config: TargetConfig) -> NDArray[np.uint8]:
    """The marker's pixels (255) in the colour window, closed vertically by ``bridge_px``."""
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    lo, hi = config.hue_range
    s, v = config.sat_min, config.val_min
    if lo <= hi:
        mask = cv2.inRange(hsv, (lo, s, v), (hi, 255, 255))
    else:  # the window wraps through red
        mask = cv2.bitwise_or(cv2.inRange(hsv, (lo, s, v), (255, 255, 255)),
                              cv2.inRange(hsv, (0, s, v), (hi, 255, 255)))
    u0, v0, w, h = cv2.boundingRect(mask)
    if config.reject_red and w:  # only where the colour window holds pixels: the box of them
        box = (slice(v0, v0 + h), slice(u0, u0 + w))
        r, g, b = cv2.split(image[box])
        red = cv2.bitwise_and(cv2.compare(r, g, cv2.CMP_GT), cv2.compare(r, b, cv2.CMP_GT))
        mask[box] = cv2.bitwise_and(mask[box], cv2.bitwise_not(red))
    if config.bridge_px <= 1:
        return cast("NDArray[np.uint8]", mask)
    kernel = np.ones((int(config.bridge_px), 1), np.uint8)
    return cast("NDArray[np.uint8]", cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel))


def _components(mask: NDArray[np.uint8]) -> tuple[int, NDArray, NDArray, NDArray, int, int]:
    """8-connected components of the mask's bounding box: count, labels, stats, centroids, origin.

    The box starts at even coordinates, so OpenCV's labelling (on 2 x 2 blocks) numbers the
    components as on the whole mask; stats and centroids are those of the box.
    """
    u0, v0, w, h = cv2.boundingRect(mask)
    if w == 0:
        return 0, np.zeros((0, 0), np.int32), np.zeros((0, 5), np.int32), np.zeros((0, 2)), 0, 0
    w, h, u0, v0 = w + u0 % 2, h + v0 % 2, u0 - u0 % 2, v0 - v0 % 2
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(
        mask[v0:v0 + h, u0:u0 + w], connectivity=8)
    return n, labels, stats, centroids, u0, v0


def _centroid(centroid_box: NDArray, area: int, u0: int, v0: int) -> tuple[float, float]:
    """A component's centroid in the image from its centroid in the box at ``(u0, v0)``.

    OpenCV divides integer coordinate sums by the area: the box's sums, recovered exactly
    (they are integers far below 2**52), shifted by the origin, divided again.
    """
    a = float(area)
    return (float((round(centroid_box[0] * a) + u0 * a) / a),
            float((round(centroid_box[1] * a) + v0 * a) / a))


def detect_target(
    image: NDArray[np.uint8],
    camera: Camera,
    *,
    mount: Mount | None = None,
    config: TargetConfig = TargetConfig(),
) -> TargetDetection | None:
    """Find the coloured target marker and place it on the floor (paper Sec 3).

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB image (convert OpenCV's BGR at the file edge).
    camera : Camera
        Intrinsics and distortion of the image.
    mount : Mount, optional
        Camera mount on the robot; ``Mount()`` by default.
    config : TargetConfig

    Returns
    -------
    TargetDetection or None
        None when no blob of ``min_area_px`` is found.

    Raises
    ------
    InputImageError
        If ``image`` is not (H, W, 3) uint8 or does not match the camera's size.

    Examples
    --------
    >>> img = np.zeros((48, 64, 3), np.uint8)
    >>> img[20:40, 30:36] = (10, 150, 25)
    >>> det = detect_target(img, Camera.ideal(64, 48, 60.0), mount=Mount(height_m=0.25))
    >>> det.foot_uv, det.area_px
    ((32.5, 39.5), 120)
    """
    mount = Mount() if mount is None else mount
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InputImageError(f"image: expected (H, W, 3) uint8 RGB, got {image.shape} "
                              f"{image.dtype}")
    if image.shape[:2] != (camera.height, camera.width):
        raise InputImageError(f"image: {image.shape[1]}x{image.shape[0]} does not match the "
                              f"camera's {camera.width}x{camera.height}; use these images' rig")
    n, labels, stats, centroids, bu, bv = _components(_mask(image, config))
    if n <= 1:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = int(stats[best, cv2.CC_STAT_AREA])
    if area < config.min_area_px:
        return None
    u0, v0, w, h = (int(stats[best, i]) for i in range(4))
    cols = np.flatnonzero(labels[v0 + h - 1, u0:u0 + w] == best) + (u0 + bu)
    u0, v0 = u0 + bu, v0 + bv
    foot = (float(cols.mean()), float(v0 + h) - 0.5)  # lower edge of the lowest pixel row
    center = _centroid(centroids[best], area, bu, bv)
    T_robot_cam, _, _ = _mount_frames(mount)
    d_c = T_robot_cam[:3, :3] @ camera.rays([center])[0]
    bearing = float(np.arctan2(d_c[1], d_c[0]))
    visible = v0 + h < camera.height
    position = _foot_on_floor(foot, camera, mount, config.post_radius_m) if visible else None
    return TargetDetection(center, foot, area, (u0, v0, w, h), bearing, bool(visible), position)


@functools.lru_cache(maxsize=16)
def _mount_frames(mount: Mount) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """A mount's ``T_robot_cam`` and floor plane in frame C (read-only), computed once."""
    T = mount.T_robot_cam
    n_f, k_f = mount.floor_plane_cam()
    T.setflags(write=False)
    n_f.setflags(write=False)
    return T, n_f, k_f


def _foot_on_floor(
    foot_uv: tuple[float, float], camera: Camera, mount: Mount, post_radius_m: float
) -> tuple[float, float] | None:
    """Floor point under the ray through the foot pixel, pushed back by the post radius."""
    ray = camera.rays([foot_uv])[0]
    T_robot_cam, n_f, k_f = _mount_frames(mount)
    denom = float(n_f @ ray)
    if abs(denom) < 1e-12 or k_f / denom <= 0:
        return None
    p_r = apply_transform(T_robot_cam, (k_f / denom) * ray[None, :])[0]  # mount.cam_to_robot
    cam_xy = T_robot_cam[:2, 3]
    d = p_r[:2] - cam_xy
    dist = float(np.hypot(*d))
    xy = p_r[:2] + (post_radius_m * d / dist if dist > 0 else 0.0)
    return float(xy[0]), float(xy[1])
