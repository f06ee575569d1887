"""Camera with OpenCV's lens models: projection of points and back-projection of pixels.

Two lens models: ``pinhole``, OpenCV's ``projectPoints`` model (radial, tangential and thin-prism
distortion of the pinhole image), and ``fisheye``, OpenCV's ``cv2.fisheye`` model (the
equidistant projection with four radial terms, for wide-angle lenses; ROS calls it
``equidistant``).

Frame C is OpenCV's: x right, y down, z forward, metres. Pixels are ``uv`` = (column, row) with
integer pixel centres, so the top-left pixel's centre is (0, 0). See ``docs/conventions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError

__all__ = ["DISTORTION_LENGTHS", "Camera"]

#: Lengths of OpenCV's distortion vector that lasercal accepts: plumb_bob (5), rational (8) and
#: rational with thin prism (12). The 14-term tilted model is not supported.
DISTORTION_LENGTHS = (5, 8, 12)
_LENS_MODELS = ("pinhole", "fisheye")
_NO_OVERFLOW = 1e150  # normalised coordinates below this: no product in _distort overflows


def _as_points(a: ArrayLike, name: str, dim: int) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == dim:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ConfigError(f"{name}: expected shape (N, {dim}), got {np.shape(a)}")
    return arr


@dataclass(frozen=True, eq=False)
class Camera:
    """Intrinsics, distortion and image size of one camera.

    Parameters
    ----------
    K : (3, 3) float array
        Camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, pixels (skew must be 0).
    dist : (5,), (8,) or (12,) float array; (4,) for a fisheye lens
        OpenCV distortion ``k1, k2, p1, p2, k3[, k4, k5, k6[, s1, s2, s3, s4]]``; for a fisheye
        lens ``k1, k2, k3, k4`` of ``theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8)``.
    width, height : int
        Image size in pixels.
    name : str
        Free-form camera name (``camera_name`` in the rig file).
    lens_model : {"pinhole", "fisheye"}
        Which of OpenCV's models ``dist`` belongs to.

    Examples
    --------
    >>> cam = Camera.ideal(640, 480, f=600.0)
    >>> cam.project([[0.0, 0.0, 1.0]]).round(3).tolist()
    [[319.5, 239.5]]
    """

    K: NDArray[np.float64]
    dist: NDArray[np.float64] = field(default_factory=lambda: np.zeros(5))
    width: int = 640
    height: int = 480
    name: str = "camera"
    lens_model: str = "pinhole"

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64)
        dist = np.array(self.dist, dtype=np.float64).ravel()
        if self.lens_model not in _LENS_MODELS:
            raise ConfigError(f"lens_model: expected one of {', '.join(_LENS_MODELS)}, got "
                              f"{self.lens_model!r}")
        fisheye = self.lens_model == "fisheye"
        n_min = 4 if fisheye else 5
        if dist.size < n_min:
            dist = np.concatenate([dist, np.zeros(n_min - dist.size)])
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ConfigError(f"K: expected a finite 3x3 matrix, got shape {K.shape}")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or K[0, 1] != 0 or np.any(K[2] != (0, 0, 1)):
            raise ConfigError("K: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        if fisheye and (dist.size != 4 or not np.all(np.isfinite(dist))):
            raise ConfigError(f"dist: a fisheye lens has 4 finite coefficients k1..k4, got "
                              f"{dist.size}")
        if not fisheye and (dist.size not in DISTORTION_LENGTHS
                            or not np.all(np.isfinite(dist))):
            raise ConfigError(f"dist: expected 5, 8 or 12 finite coefficients, got {dist.size}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ConfigError(f"image size: expected positive, got {self.width}x{self.height}")
        K.setflags(write=False)
        dist.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def ideal(
        cls,
        width: int,
        height: int,
        f: float,
        *,
        dist: ArrayLike | None = None,
        name: str = "camera",
        lens_model: str = "pinhole",
    ) -> Camera:
        """Camera with square pixels and the principal point at the image centre.

        Parameters
        ----------
        width, height : int
            Image size in pixels.
        f : float
            Focal length in pixels (``fx = fy = f``).
        dist : array-like, optional
            Distortion coefficients; zero by default.
        name : str
            Camera name.
        lens_model : {"pinhole", "fisheye"}
            The lens model (a fisheye lens with zero coefficients is the equidistant model).

        Returns
        -------
        Camera
        """
        K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], dtype=float)
        n = 4 if lens_model == "fisheye" else 5
        return cls(K=K, dist=np.zeros(n) if dist is None else np.asarray(dist), width=width,
                   height=height, name=name, lens_model=lens_model)

    @property
    def fx(self) -> float:
        """Focal length along u, pixels."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along v, pixels."""
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        """Principal point column, pixels."""
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        """Principal point row, pixels."""
        return float(self.K[1, 2])

    @property
    def distortion_model(self) -> str:
        """ROS name of the distortion model: plumb_bob, rational_polynomial or equidistant."""
        if self.lens_model == "fisheye":
            return "equidistant"
        return "plumb_bob" if self.dist.size == 5 else "rational_polynomial"

    def distort(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Apply lens distortion to undistorted normalised coordinates.

        Parameters
        ----------
        xy : (N, 2) float array
            Undistorted normalised coordinates ``(x/z, y/z)``.

        Returns
        -------
        (N, 2) float array
            Distorted normalised coordinates, OpenCV's model (``cv2.fisheye``'s for a fisheye
            lens).
        """
        xy = _as_points(xy, "xy", 2)
        if self.lens_model == "fisheye":
            return _distort_fisheye(xy, self.dist)
        return _distort(xy, self.dist)[0]

    def project(self, p_cam: ArrayLike) -> NDArray[np.float64]:
        """Project points in frame C to pixels.

        Parameters
        ----------
        p_cam : (N, 3) float array, metres, frame C
            Points; every one must lie in front of the camera (z > 0).

        Returns
        -------
        uv : (N, 2) float array, pixels

        Raises
        ------
        ValueError
            If a point has z <= 0 (use :meth:`project_masked` for mixed sets).
        """
        p = _as_points(p_cam, "p_cam", 3)
        if np.any(p[:, 2] <= 0):
            raise ConfigError("p_cam: points with z <= 0 have no image; use project_masked")
        return self._project(p)

    def project_masked(self, p_cam: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Project points, some of which may lie behind the camera.

        Parameters
        ----------
        p_cam : (N, 3) float array, metres, frame C

        Returns
        -------
        uv : (N, 2) float array, pixels; rows where ``valid`` is False are NaN.
        valid : (N,) bool array
            True where z > 0.
        """
        p = _as_points(p_cam, "p_cam", 3)
        valid = p[:, 2] > 0
        if valid.all():
            return self._project(p), valid
        uv = np.full((p.shape[0], 2), np.nan)
        uv[valid] = self._project(p[valid])
        return uv, valid

    @cached_property
    def _no_distortion(self) -> bool:
        """A pinhole lens whose coefficients are all +0.0: OpenCV's model is the identity."""
        return (self.lens_model == "pinhole" and not np.any(self.dist)
                and not np.any(np.signbit(self.dist)))

    def _project(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        xy = p[:, :2] / p[:, 2:3]
        if self._no_distortion and xy.size and np.abs(xy).max() < _NO_OVERFLOW:
            # _distort with all coefficients +0.0 adds only +0.0 terms to x and y (no product
            # overflows below _NO_OVERFLOW): the same numbers, -0.0 turned +0.0 as there
            xd = xy + 0.0
        elif self.lens_model == "fisheye":
            xd = _distort_fisheye(xy, self.dist)
        else:
            xd = _distort(xy, self.dist)[0]
        uv = np.empty((xd.shape[0], 2))
        uv[:, 0] = self.fx * xd[:, 0] + self.cx
        uv[:, 1] = self.fy * xd[:, 1] + self.cy
        return uv

    def undistort(self, uv: ArrayLike, *, iterations: int = 20) -> NDArray[np.float64]:
        """Undistorted normalised coordinates of pixels (the inverse of :meth:`distort`).

        Newton's method on OpenCV's model with its analytic Jacobian: unlike the fixed-point
        iteration behind ``cv2.undistortPoints``' default, it converges to 1e-12 within a few
        steps even at the corners of a lens with k1 = -0.3. A fisheye lens is inverted along
        the radius (Newton on ``theta_d(theta)``, as ``cv2.fisheye.undistortPoints``); pixels
        of directions 90 degrees or more off the axis have no ``(x/z, y/z)``: NaN.

        Parameters
        ----------
        uv : (N, 2) float array, pixels
        iterations : int
            Newton steps; the default is far more than needed.

        Returns
        -------
        (N, 2) float array
            ``(x/z, y/z)`` of the rays through the pixels.
        """
        uv = _as_points(uv, "uv", 2)
        target = np.column_stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy])
        if self.lens_model == "fisheye":
            return _undistort_fisheye(target, self.dist, iterations)
        if not np.any(self.dist) or target.shape[0] == 0:
            return target
        xy = target.copy()
        for _ in range(iterations):
            f, J = _distort(xy, self.dist, jacobian=True)
            assert J is not None, "jacobian=True returns the Jacobian"
            r = target - f
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            dx = (J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1]) / det
            dy = (-J[:, 1, 0] * r[:, 0] + J[:, 0, 0] * r[:, 1]) / det
            xy[:, 0] += dx
            xy[:, 1] += dy
            if np.max(np.abs(r)) < 1e-14:
                break
        return xy

    def rays(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Rays through pixels: undistorted, in frame C, scaled so that z = 1.

        Parameters
        ----------
        uv : (N, 2) float array, pixels

        Returns
        -------
        rays : (N, 3) float array, frame C, z = 1

        Examples
        --------
        >>> cam = Camera.ideal(640, 480, f=600.0, dist=[-0.3, 0.1, 0, 0, 0])
        >>> uv = [[10.0, 20.0], [600.0, 400.0]]
        >>> bool(np.allclose(cam.project(cam.rays(uv)), uv, atol=1e-6))
        True
        """
        xy = self.undistort(uv)
        return np.column_stack([xy, np.ones(len(xy))])

    def pixel_grid(self, *, step: float = 1.0, offset: float = 0.0) -> NDArray[np.float64]:
        """Pixel coordinates of a regular grid over the whole image, row-major.

        Parameters
        ----------
        step : float
            Grid spacing in pixels (``1/s`` for an s x s super-sample).
        offset : float
            Offset of the first sample from pixel (0, 0), pixels.

        Returns
        -------
        uv : (H', W', 2) float array, pixels; ``uv[v, u]`` is ``(u, v)``.
        """
        n_u = int(round(self.width / step))
        n_v = int(round(self.height / step))
        u = offset + step * np.arange(n_u)
        v = offset + step * np.arange(n_v)
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv], axis=-1)


def _distort(
    xy: NDArray[np.float64], dist: NDArray[np.float64], *, jacobian: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """OpenCV's distortion of normalised points and, optionally, its 2x2 Jacobian per point."""
    c = np.zeros(12)
    c[: dist.size] = dist
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = c
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    a = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    b = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    radial = a / b
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) + r2 * (s1 + s2 * r2)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y + r2 * (s3 + s4 * r2)
    out = np.column_stack([xd, yd])
    if not jacobian:
        return out, None
    da = k1 + r2 * (2 * k2 + 3 * k3 * r2)
    db = k4 + r2 * (2 * k5 + 3 * k6 * r2)
    dradial = (da * b - a * db) / (b * b)  # d radial / d r2
    ex = s1 + 2 * s2 * r2  # d (prism x) / d r2
    ey = s3 + 2 * s4 * r2
    J = np.empty((xy.shape[0], 2, 2))
    J[:, 0, 0] = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x + 2 * x * ex
    J[:, 0, 1] = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y + 2 * y * ex
    J[:, 1, 0] = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y + 2 * x * ey
    J[:, 1, 1] = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x + 2 * y * ey
    return out, J


def _distort_fisheye(xy: NDArray[np.float64], dist: NDArray[np.float64]) -> NDArray[np.float64]:
    """``cv2.fisheye``'s distortion of normalised points: the radius ``r`` becomes ``theta_d``."""
    r = np.hypot(xy[:, 0], xy[:, 1])
    theta = np.arctan(r)
    t2 = theta * theta
    k1, k2, k3, k4 = dist
    theta_d = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(r > 1e-12, theta_d / r, 1.0)
    return xy * scale[:, None]


def _undistort_fisheye(xy_d: NDArray[np.float64], dist: NDArray[np.float64],
                       iterations: int) -> NDArray[np.float64]:
    """Inverse of :func:`_distort_fisheye`: Newton on ``theta_d(theta) = |xy_d|``.

    NaN where no angle below 90 degrees, before the polynomial folds back, gives ``theta_d``.
    """
    k1, k2, k3, k4 = dist

    def residual(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        t2 = theta * theta
        return theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - theta_d

    def slope(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        t2 = theta * theta
        return 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))

    theta_d = np.hypot(xy_d[:, 0], xy_d[:, 1])
    theta = theta_d.copy()
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(iterations):
            f = residual(theta)
            if np.max(np.abs(f), initial=0.0) < 1e-15:
                break
            theta = theta - f / slope(theta)
        # a root past the fold (theta_d falling with theta) is not the lens's
        bad = ~(np.abs(residual(theta)) <= 1e-9 * (1 + theta_d)) | ~(slope(theta) > 0)
        bad |= (theta < 0) | (theta >= np.pi / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(theta_d > 1e-12, np.tan(theta) / theta_d, 1.0)
    scale[bad] = np.nan
    return xy_d * scale[:, None]
