"""The camera's ray field: the lens model, plus the distortions the camera model lacks.

Rays come from :meth:`lasercal.camera.Camera.rays`, so rendered images have exactly the camera
model's lens distortion. Two distortions the model does not have are applied after it, in
pixels: a radial ripple about the principal point (``RenderConfig.ripple_px``, a lens's
mid-spatial-frequency polishing error) and a sensor tilt (``RenderConfig.sensor_tilt_deg``,
OpenCV's ``tauX, tauY``). :class:`_RayField` caches the rays of every pixel centre and their
second-order Taylor expansion, which gives the rays of sub-pixel samples.
"""

from __future__ import annotations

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

    def pixel_rects(self, prims: list[_Prim], R_S_cam: NDArray, o: NDArray
                    ) -> list[tuple[int, int, int, int] | None]:
        """Pixel rectangles ``(v0, v1, u0, u1)`` holding each primitive's image (None: all).

        The bounding box of the projected corners of a primitive's bounding box, in undistorted
        normalised coordinates, holds its image exactly (perspective keeps convex hulls); its
        outline is then distorted and tilted (one projection call for all primitives).
        ``R_S_cam`` and ``o`` are the camera's orientation and centre in the scene frame S.
        """
        W, H = self.camera.width, self.camera.height
        x0, x1, y0, y1 = self._xy_lim
        rects: list[tuple[int, int, int, int] | None] = []
        edges, owners = [], []
        s = np.linspace(0, 1, 17)
        for i, prim in enumerate(prims):
            b = prim.bounds()
            rects.append(None)
            if b is None:
                continue
            p = (b - o) @ R_S_cam
            if np.any(p[:, 2] <= 1e-3):
                continue
            xy = p[:, :2] / p[:, 2:3]
            lo = np.maximum(xy.min(axis=0), (x0, y0))
            hi = np.minimum(xy.max(axis=0), (x1, y1))
            if np.any(lo > hi):
                rects[i] = (0, 0, 0, 0)
                continue
            ex = lo[0] + s * (hi[0] - lo[0])
            ey = lo[1] + s * (hi[1] - lo[1])
            edges.append(np.concatenate([np.column_stack([ex, np.full(17, lo[1])]),
                                         np.column_stack([ex, np.full(17, hi[1])]),
                                         np.column_stack([np.full(17, lo[0]), ey]),
                                         np.column_stack([np.full(17, hi[0]), ey])]))
            owners.append(i)
        if not edges:
            return rects
        e = np.concatenate(edges)
        uv = self.warp(self.camera.project(np.column_stack([e, np.ones(len(e))])))
        uv = uv.reshape(len(owners), -1, 2)
        lo_uv = np.floor(uv.min(axis=1)).astype(int) - 3
        hi_uv = np.ceil(uv.max(axis=1)).astype(int) + 4
        for k, i in enumerate(owners):
            rects[i] = (max(lo_uv[k, 1], 0), min(hi_uv[k, 1], H), max(lo_uv[k, 0], 0),
                        min(hi_uv[k, 0], W))
        return rects
