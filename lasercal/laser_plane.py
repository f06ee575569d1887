"""The laser sheet as a plane in the camera frame, and the intersection of rays with it.

The paper (eq 5-14) models the sheet with two numbers, the tilt ``alpha`` about the camera x axis
and the baseline ``d``: ``n = [0, -cos a, sin a]``, ``k = -d cos a``, i.e. ``y = d + z tan a``.
A real sheet has a third degree of freedom, a roll about the optical axis, so lasercal stores the
general plane ``n . p = k`` (unit ``n``, frame C, metres) and reads ``alpha``, ``d`` and ``roll``
back from it (``docs/paper-errata.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError

__all__ = ["LaserPlane"]


@dataclass(frozen=True, eq=False)
class LaserPlane:
    """A plane ``n . p = k`` in frame C.

    Parameters
    ----------
    n : (3,) float array
        Normal; normalised on construction (``k`` is scaled with it).
    k : float
        Offset, metres.

    Examples
    --------
    >>> plane = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    >>> round(float(np.rad2deg(plane.tilt)), 6), round(plane.baseline, 6)
    (5.0, 0.06)
    """

    n: NDArray[np.float64]
    k: float

    def __post_init__(self) -> None:
        n = np.array(self.n, dtype=np.float64).ravel()
        if n.shape != (3,) or not np.all(np.isfinite(n)) or not np.isfinite(self.k):
            raise ConfigError(f"laser plane: expected a finite 3-vector normal and offset, got {n}")
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise ConfigError("laser plane: the normal is zero")
        n = n / norm
        n.setflags(write=False)
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "k", float(self.k) / norm)

    @classmethod
    def from_tilt_baseline(cls, tilt: float, baseline: float, roll: float = 0.0) -> LaserPlane:
        """The paper's plane (eq 10-14), optionally rolled about the optical axis.

        Parameters
        ----------
        tilt : float
            ``alpha``, radians; positive tilts the sheet down, toward the floor.
        baseline : float
            ``d``, metres; the plane's intercept on the camera's y axis (positive below the camera).
        roll : float
            Radians; ``asin(n_x)``, the angle the two-parameter model leaves out.

        Returns
        -------
        LaserPlane
            ``n = [sin r, -cos r cos a, cos r sin a]``, ``k = d n_y``; eq 10 and 12 at ``r = 0``.
        """
        n = np.array([np.sin(roll), -np.cos(roll) * np.cos(tilt), np.cos(roll) * np.sin(tilt)])
        return cls(n=n, k=float(baseline * n[1]))

    def _canonical(self) -> tuple[NDArray[np.float64], float]:
        """Normal and offset flipped so that ``n_y < 0`` (``docs/conventions.md``'s read-off)."""
        return (self.n, self.k) if self.n[1] < 0 else (-self.n, -self.k)

    @property
    def tilt(self) -> float:
        """``alpha = atan2(n_z, -n_y)`` with ``n_y < 0``, radians."""
        n, _ = self._canonical()
        return float(np.arctan2(n[2], -n[1]))

    @property
    def baseline(self) -> float:
        """``d = k / n_y`` with ``n_y < 0``, metres (infinite for a sheet containing the y axis)."""
        n, k = self._canonical()
        return float(k / n[1]) if abs(n[1]) > 1e-12 else float(np.inf)

    @property
    def roll(self) -> float:
        """``asin(n_x)`` with ``n_y < 0``, radians."""
        n, _ = self._canonical()
        return float(np.arcsin(np.clip(n[0], -1.0, 1.0)))

    def signed_distance(self, p_cam: ArrayLike) -> NDArray[np.float64]:
        """Signed distance ``n . p - k`` of points from the plane, metres.

        Parameters
        ----------
        p_cam : (N, 3) float array, metres, frame C

        Returns
        -------
        (N,) float array, metres
        """
        p = np.asarray(p_cam, dtype=np.float64)
        return p @ self.n - self.k

    def intersect(self, rays: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Points where rays from the camera centre meet the plane (corrected eq 16-18).

        ``p = (k / (n . r)) r``. A ray parallel to the sheet, or one that meets it behind the
        camera (``k / (n . r) <= 0``), has no point: its row is NaN and its ``valid`` is False.
        Unlike the printed eq 16-18 this never divides by ``tan alpha``: ``alpha = 0`` works.

        Parameters
        ----------
        rays : (N, 3) float array, frame C
            Ray directions (any scale; ``Camera.rays`` gives z = 1).

        Returns
        -------
        p_cam : (N, 3) float array, metres, frame C
        valid : (N,) bool array

        Examples
        --------
        >>> plane = LaserPlane.from_tilt_baseline(0.0, 0.06)      # alpha = 0: y = d
        >>> p, ok = plane.intersect([[0.0, 0.03, 1.0], [0.0, -0.01, 1.0]])
        >>> p[0].round(6).tolist(), ok.tolist()
        ([0.0, 0.06, 2.0], [True, False])
        """
        r = np.asarray(rays, dtype=np.float64)
        if r.ndim != 2 or r.shape[1] != 3:
            raise ConfigError(f"rays: expected shape (N, 3), got {r.shape}")
        denom = r @ self.n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = self.k / denom
        valid = np.isfinite(t) & (t > 0) & (np.abs(denom) > 1e-15)
        p = np.full(r.shape, np.nan)
        p[valid] = t[valid, None] * r[valid]
        return p, valid
