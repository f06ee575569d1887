"""The camera's ray field: the lens model, plus the distortions the camera model lacks.

Rays come from :meth:`lasercal.camera.Camera.rays`, so rendered images have exactly the camera
model's lens distortion. Two distortions the model does not have are applied after it, in
pixels: a radial ripple about the principal point (``RenderConfig.ripple_px``, a lens's
mid-spatial-frequency polishing error) and a sensor tilt (``RenderConfig.sensor_tilt_deg``,
OpenCV's ``tauX, tauY``). :class:`_RayField` caches the rays of every pixel centre and their
second-order Taylor expansion, which gives the rays of sub-pixel samples.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from lasercal.camera import Camera
from lasercal.sim.render.config import RenderConfig
from lasercal.sim.render.primitives import _Prim

__all__ = ["sensor_tilt_homography"]


def sensor_tilt_homography(camera: Camera, tilt_deg: tuple[float, float]) -> NDArray[np.float64]:
    """Pixel homography of a tilted sensor, OpenCV's ``tauX, tauY`` (14-term model).

    The sensor is rotated by ``tauX`` about x and ``tauY`` about y; OpenCV's tilt matrix keeps the
    principal ray fixed. Applied after the lens distortion: ``uv_sensor = H(uv_model)`` with
    ``H = K T(tau) K^-1``.

    Parameters
    ----------
    camera : Camera
    tilt_deg : (2,) floats
        ``tauX, tauY``, degrees.

    Returns
    -------
    (3, 3) float array

    Examples
    --------
    >>> cam = Camera.ideal(64, 48, f=60.0)
    >>> np.allclose(sensor_tilt_homography(cam, (0.0, 0.0)), np.eye(3))
    True
    """
    tx, ty = np.deg2rad(tilt_deg[0]), np.deg2rad(tilt_deg[1])
    Rx = np.array([[1, 0, 0], [0, np.cos(tx), np.sin(tx)], [0, -np.sin(tx), np.cos(tx)]])
    Ry = np.array([[np.cos(ty), 0, -np.sin(ty)], [0, 1, 0], [np.sin(ty), 0, np.cos(ty)]])
    R = Ry @ Rx
    P = np.array([[R[2, 2], 0, -R[0, 2]], [0, R[2, 2], -R[1, 2]], [0, 0, 1]])
    return camera.K @ (P @ R) @ np.linalg.inv(camera.K)


def _ripple(camera: Camera, uv: NDArray, amplitude_px: float, period: float) -> NDArray:
    """Radial ripple about the principal point: ``a sin(2 pi rho / period)`` px outward.

    ``rho`` is the normalised radius ``|((u - cx) / fx, (v - cy) / fy)|``. A mid-spatial-
    frequency lens error (polishing ripple): no low-order polynomial absorbs it.
    """
    if amplitude_px == 0:
        return uv
    du, dv = uv[:, 0] - camera.cx, uv[:, 1] - camera.cy
    rho = np.hypot(du / camera.fx, dv / camera.fy)
    r_px = np.hypot(du, dv)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(r_px > 1e-9, amplitude_px * np.sin(2 * np.pi * rho / period) / r_px, 0.0)
    return np.column_stack([uv[:, 0] + k * du, uv[:, 1] + k * dv])


def _apply_h(H: NDArray, uv: NDArray) -> NDArray:
    q = uv @ H[:, :2].T + H[:, 2]
    return q[:, :2] / q[:, 2:3]


class _RayField:
    """The rays of one camera's sensor pixels (ripple and sensor tilt included), cached.

    ``centres`` holds the ray of every pixel centre, row-major, in the mode's dtype (float32 in
    fast mode); ``_taylor`` the rays' x, y and their first and second derivatives at the
    centres (from the float64 rays of a grid padded by one pixel).
    """

    def __init__(self, camera: Camera, config: RenderConfig, dtype: type) -> None:
        self.camera, self.config = camera, config
        self._H = sensor_tilt_homography(camera, config.sensor_tilt_deg)
        self._H_inv = np.linalg.inv(self._H)
        W, H = camera.width, camera.height
        uu, vv = np.meshgrid(np.arange(-1.0, W + 1), np.arange(-1.0, H + 1))
        uv = np.column_stack([uu.ravel(), vv.ravel()])
        grid = self.exact_rays(uv).reshape(H + 2, W + 2, 3)  # padded by one pixel
        self.centres: NDArray = np.ascontiguousarray(grid[1:-1, 1:-1].reshape(-1, 3), dtype=dtype)
        xy = grid[..., :2]
        c = xy[1:-1, 1:-1]
        self._taylor = [a.reshape(-1, 2) for a in (  # ray xy and its derivatives at pixel centres
            c, (xy[1:-1, 2:] - xy[1:-1, :-2]) / 2, (xy[2:, 1:-1] - xy[:-2, 1:-1]) / 2,
            (xy[1:-1, 2:] - 2 * c + xy[1:-1, :-2]) / 2, (xy[2:, 1:-1] - 2 * c + xy[:-2, 1:-1]) / 2,
            (xy[2:, 2:] - xy[2:, :-2] - xy[:-2, 2:] + xy[:-2, :-2]) / 4)]
        self._xy_lim = (xy[..., 0].min(), xy[..., 0].max(), xy[..., 1].min(), xy[..., 1].max())
        # lines stay lines from normalised coordinates to the sensor (no lens distortion, no
        # ripple; a tilt is a homography): a rectangle's corners bound its image
        self._lines = (camera.lens_model == "pinhole" and not np.any(camera.dist)
                       and config.ripple_px == 0)

    def warp(self, uv_model: NDArray) -> NDArray:
        """Camera-model pixels to sensor pixels: radial ripple, then the sensor tilt."""
        return _apply_h(self._H, _ripple(self.camera, uv_model, self.config.ripple_px,
                                         self.config.ripple_period))

    def unwarp(self, uv_sensor: NDArray) -> NDArray:
        """Sensor pixels to camera-model pixels (the ripple inverted by fixed-point steps)."""
        uv = _apply_h(self._H_inv, uv_sensor)
        a, period = self.config.ripple_px, self.config.ripple_period
        if a == 0:
            return uv
        x = uv.copy()
        for _ in range(8):  # contraction factor 2 pi a / (period f) ~ 0.005
            x = uv - (_ripple(self.camera, x, a, period) - x)
        return x

    def exact_rays(self, uv_sensor: NDArray) -> NDArray:
        """Rays (N, 3), z = 1, of sensor pixels (N, 2): ripple and tilt undone, then the lens."""
        if len(uv_sensor) == 0:
            return np.zeros((0, 3))
        return self.camera.rays(self.unwarp(uv_sensor))

    def subpixel_rays(self, pix: NDArray, off: NDArray) -> NDArray:
        """Rays at ``pixel + offset`` (|offset| <= 0.5), second-order Taylor about the centre.

        The error is far below 1e-3 px even for k1 = -0.3.

        Parameters: ``pix`` (n,) flat pixel indices, ``off`` (n, m, 2) offsets; returns
        (n * m, 3) rays with z = 1.
        """
        c, du, dv, duu, dvv, duv = (a[pix][:, None, :] for a in self._taylor)
        a, b = off[..., :1], off[..., 1:]
        xy = c + du * a + dv * b + duu * a * a + dvv * b * b + duv * a * b
        return np.concatenate([xy, np.ones((*xy.shape[:2], 1))], axis=2).reshape(-1, 3)

    def rays_at(self, uv: NDArray) -> NDArray:
        """Rays at sub-pixel positions (Taylor expansion about the nearest pixel centre)."""
        W, H = self.camera.width, self.camera.height
        pix = np.clip(np.round(uv), 0, (W - 1, H - 1)).astype(np.int64)
        return self.subpixel_rays(pix[:, 1] * W + pix[:, 0], (uv - pix)[:, None, :])

    def pixel_rects(self, prims: Sequence[_Prim], R_S_cam: NDArray, o: NDArray
                    ) -> list[tuple[int, int, int, int] | None]:
        """Pixel rectangles ``(v0, v1, u0, u1)`` holding each primitive's image (None: all).

        :meth:`hull_rects` of each bounded primitive's bounding box; a box reaching behind the
        camera (or unbounded, the floor) gives None. ``R_S_cam`` and ``o`` are the camera's
        orientation and centre in the scene frame S.
        """
        rects: list[tuple[int, int, int, int] | None] = [None] * len(prims)
        bounded = [(i, b) for i, prim in enumerate(prims) if (b := prim.bounds()) is not None]
        if not bounded:
            return rects
        k = max(len(b) for _, b in bounded)  # pad with a repeated corner: the same hull
        corners = np.stack([np.vstack([b, np.repeat(b[:1], k - len(b), axis=0)])
                            for _, b in bounded])
        for (i, _), row in zip(bounded, self.hull_rects(corners, R_S_cam, o, clip=False),
                               strict=True):
            rects[i] = None if row[0] < 0 else (int(row[0]), int(row[1]), int(row[2]),
                                                int(row[3]))
        return rects

    def _outline_px(self, lo: NDArray, hi: NDArray) -> NDArray:
        """Camera-model pixels of the outlines of rectangles (m, 2) in normalised coordinates.

        Their corners where lines stay lines (the pinhole's matrix), else 17 points a side.
        """
        if self._lines:
            return _corners_px(self.camera, lo, hi)
        return self.camera.project(_outlines(lo, hi, 17))

    def sees(self, centres: NDArray, radii: NDArray, R_S_cam: NDArray, o: NDArray
             ) -> NDArray[np.bool_]:
        """Which spheres some pixel ray could meet at a ray parameter t > 0.

        A sphere wholly behind the camera (every point at z < -1 mm, frame C) or wholly
        outside one of the four planes through the camera centre that bound every pixel's ray
        cannot; the others may.

        Parameters
        ----------
        centres : (n, 3) float array, scene frame S
        radii : (n,) float array
        R_S_cam, o : (3, 3) and (3,) float arrays
            The camera's orientation and centre in frame S.

        Returns
        -------
        (n,) bool array
        """
        x, y, z = ((centres - o) @ R_S_cam).T
        x0, x1, y0, y1 = self._xy_lim
        out = z + radii < -1e-3
        for dist, k in (((x - x0 * z), x0), ((x1 * z - x), x1), ((y - y0 * z), y0),
                        ((y1 * z - y), y1)):
            out |= dist / np.hypot(1.0, k) < -radii
        return ~out

    def hull_rects(self, corners: NDArray, R_S_cam: NDArray, o: NDArray, *, clip: bool = True,
                   centres: bool = False) -> NDArray[np.int64]:
        """Pixel rectangles holding the images of convex hulls, one ``(v0, v1, u0, u1)`` each.

        The bounding box of the projected corners in undistorted normalised coordinates holds a
        hull's image exactly (perspective keeps convex hulls); its outline, 17 points a side
        (its corners where lines stay lines), is then distorted and tilted (one projection call
        for all hulls) and grown by 3-4 pixels; by one pixel with ``centres`` where lines stay
        lines (the corners bound the image exactly). Pixel rays
        (z = 1 in frame C) meet a point at z = t, so a hull wholly behind the camera (every
        corner at z < -1 mm) holds no hit at t > 0: with ``clip`` it gets the empty rectangle
        ``(0, 0, 0, 0)``, and a hull reaching behind the camera is clipped at z = 0: its corners
        in front bound it, and where an edge crosses z = 0 its image runs off to the side the
        crossing point lies on.

        Parameters
        ----------
        corners : (n, k, 3) float array
            Corners of each hull, scene frame S.
        R_S_cam, o : (3, 3) and (3,) float arrays
            The camera's orientation and centre in frame S.
        clip : bool
            False: a hull with a corner at z <= 1 mm gets the row ``(-1, -1, -1, -1)``
            (every pixel); with ``clip`` only a hull lying within 1 mm of z = 0 does, as
            ``(0, H, 0, W)``.
        centres : bool
            Only the pixel centres' rays will be traced in the rectangles (no sub-pixel
            samples).

        Returns
        -------
        (n, 4) int array
        """
        W, H = self.camera.width, self.camera.height
        out = np.zeros((len(corners), 4), np.int64)
        if len(corners) == 0:
            return out
        lo, hi, full = _hull_box((corners - o) @ R_S_cam, clip=clip)
        x0, x1, y0, y1 = self._xy_lim
        lo = np.maximum(lo, (x0, y0))
        hi = np.minimum(hi, (x1, y1))
        seen = ~full & (lo[:, 0] <= hi[:, 0]) & (lo[:, 1] <= hi[:, 1])
        out[full] = (0, H, 0, W) if clip else -1
        if np.any(seen):
            uv = self.warp(self._outline_px(lo[seen], hi[seen]))
            uv = uv.reshape(int(np.count_nonzero(seen)), -1, 2)
            grow = 1 if centres and self._lines else 3
            lo_uv = np.floor(uv.min(axis=1)).astype(np.int64) - grow
            hi_uv = np.ceil(uv.max(axis=1)).astype(np.int64) + grow + 1
            out[seen] = np.column_stack([np.maximum(lo_uv[:, 1], 0), np.minimum(hi_uv[:, 1], H),
                                         np.maximum(lo_uv[:, 0], 0), np.minimum(hi_uv[:, 0], W)])
        return out


def _corners_px(camera: Camera, lo: NDArray, hi: NDArray) -> NDArray:
    """Pixels (m 4, 2) of the corners of rectangles (m, 2) in normalised coordinates, no lens."""
    x = np.column_stack([lo[:, 0], hi[:, 0], lo[:, 0], hi[:, 0]]).ravel()
    y = np.column_stack([lo[:, 1], lo[:, 1], hi[:, 1], hi[:, 1]]).ravel()
    return np.column_stack([camera.fx * x + camera.cx, camera.fy * y + camera.cy])


def _outlines(lo: NDArray, hi: NDArray, n: int) -> NDArray:
    """``n`` points along each side of rectangles (m, 2) in normalised coordinates, (m 4 n, 3)."""
    s = np.linspace(0, 1, n)
    ex = lo[:, :1] + s * (hi[:, :1] - lo[:, :1])
    ey = lo[:, 1:] + s * (hi[:, 1:] - lo[:, 1:])
    x_lo, x_hi = np.broadcast_to(lo[:, :1], ex.shape), np.broadcast_to(hi[:, :1], ex.shape)
    y_lo, y_hi = np.broadcast_to(lo[:, 1:], ex.shape), np.broadcast_to(hi[:, 1:], ex.shape)
    e = np.concatenate([np.stack([ex, y_lo], -1), np.stack([ex, y_hi], -1),
                        np.stack([x_lo, ey], -1), np.stack([x_hi, ey], -1)], axis=1)
    return np.concatenate([e.reshape(-1, 2), np.ones((e.shape[0] * e.shape[1], 1))], axis=1)


def _hull_box(p: NDArray, *, clip: bool) -> tuple[NDArray, NDArray, NDArray]:
    """Bounding boxes ``lo, hi`` (n, 2), normalised coordinates, of hulls' parts in front.

    ``p`` (n, k, 3) holds the hulls' corners in frame C. ``full`` (n,) marks the hulls left
    unbounded (:meth:`_RayField.hull_rects`); a hull wholly behind gets an empty box.
    """
    z = p[..., 2]
    front = z > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = p[..., 0] / z, p[..., 1] / z  # (n, k) each: numpy reduces the last axis fastest
    lo = np.column_stack([np.where(front, x, np.inf).min(axis=1),
                          np.where(front, y, np.inf).min(axis=1)])
    hi = np.column_stack([np.where(front, x, -np.inf).max(axis=1),
                          np.where(front, y, -np.inf).max(axis=1)])
    z_lo, z_hi = z.min(axis=1), z.max(axis=1)  # faster than any / all along the short axis
    near = z_lo <= 1e-3
    if not clip:
        return lo, hi, near
    ahead = z_hi > 1e-3
    behind = z_hi < -1e-3
    lo[behind], hi[behind] = np.inf, -np.inf
    for i in np.flatnonzero(near & ahead):
        # where each edge (any pair of corners spans the hull's edges) crosses z = 0
        a, b = p[i][front[i]], p[i][~front[i]]
        s = a[:, None, 2] / (a[:, None, 2] - b[None, :, 2])
        q = a[:, None, :2] + s[..., None] * (b[None, :, :2] - a[:, None, :2])
        lo[i] = np.where(np.any(q < 1e-9, axis=(0, 1)), -np.inf, lo[i])
        hi[i] = np.where(np.any(q > -1e-9, axis=(0, 1)), np.inf, hi[i])
    return lo, hi, near & ~ahead & ~behind
