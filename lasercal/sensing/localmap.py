"""One frame's local map: obstacles for Table 1, the free sensing range and a per-column scan.

The stripe's 3-D points (:mod:`lasercal.sensing.triangulate`) are moved into the robot frame with
the rig's mount (REP-103: x forward, y left, z up, origin on the floor). Points near the floor
(``|z| <= floor_tol_m``) are floor returns; points beyond ``max_range_m`` are dropped. The
remaining profile, ordered by scan column, is split wherever the range jumps or a few columns
have no obstacle return; each piece with enough points is an :class:`Obstacle` with its lateral
extremes, nearest distance and width, and flags on a side cut by the image edge (paper Sec 5:
its true extent is unknown).

The per-column scan (``scan_*``) is the stripe as a planar range scan for navigation: one entry
per image column (per row for a vertical stripe), the nearest return in that column, whether it
is floor, and ``inf`` where the column has no return at all. A missing return is not free
space: with ``alpha > 0`` the floor always returns a stripe out at ``free_range_m``, so a
missing one means a drop-off, a dark or specular surface, or something too close.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError, require_positive
from lasercal.rig import Rig
from lasercal.sensing.triangulate import Triangulated, require_laser

__all__ = ["FrameMap", "LocalMapConfig", "LocalMapper", "Obstacle", "frame_map", "free_range"]


@dataclass(frozen=True)
class LocalMapConfig:
    """Tunables of the local map.

    Attributes
    ----------
    floor_tol_m : float
        Points with robot ``z`` below this are floor (or below it). The sheet meets an obstacle
        at height ``h - d - x tan alpha``, so obstacles lower than this near ``free_range_m``
        read as floor; 1 cm is about ten times the height noise at 2 m for the paper's rig.
    max_range_m : float
        Horizontal range (from the robot origin) beyond which points are dropped.
    jump_abs_m, jump_rel : float
        A new obstacle starts where the range between neighbouring returns changes by more than
        ``jump_abs_m + jump_rel * range`` (plus the noise allowance of ``jump_sigmas``).
    jump_sigmas : float
        Both split thresholds grow by this many standard deviations of the difference of the
        two returns (from their ``sigma_z``), so depth noise at long range does not cut one
        surface into pieces.
    max_gap_m : float
        A new obstacle starts where neighbouring returns are further apart than this on the
        floor plane (whatever the columns in between). Far below any robot's width, so
        merging across such a gap never hides a passable one. A single return further than
        this from both neighbours, which are close to each other, is a spike (a speckle
        outlier) and is dropped rather than splitting the obstacle.
    min_points : int
        Pieces with fewer points are noise, not obstacles.
    edge_px : int
        A piece whose end column is within this many columns of the image edge is cut there.
    """

    floor_tol_m: float = 0.01
    max_range_m: float = 4.0
    jump_abs_m: float = 0.05
    jump_rel: float = 0.03
    jump_sigmas: float = 4.0
    max_gap_m: float = 0.08
    min_points: int = 4
    edge_px: int = 1

    def __post_init__(self) -> None:
        require_positive(self, "floor_tol_m", "max_range_m", "jump_abs_m", "max_gap_m")
        if self.jump_rel < 0 or self.jump_sigmas < 0 or self.min_points < 1 or self.edge_px < 0:
            raise ConfigError(
                "LocalMapConfig: want jump_rel, jump_sigmas, edge_px >= 0 and min_points >= 1")


@dataclass(frozen=True)
class Obstacle:
    """One obstacle of a frame's profile, robot frame (REP-103), metres.

    Attributes
    ----------
    left_m, right_m : float
        Robot ``y`` of the left and right extremes (y left positive: ``left_m >= right_m``). The
        paper's ``d_l``, ``d_r`` (Table 1) are these, signed.
    near_m : float
        Nearest forward distance ``x``.
    width_m : float
        ``left_m - right_m``.
    left_cut, right_cut : bool
        The side is cut by the image edge: the obstacle may extend beyond it.
    n_points : int
        Stripe points in the obstacle.
    """

    left_m: float
    right_m: float
    near_m: float
    width_m: float
    left_cut: bool
    right_cut: bool
    n_points: int

    def to_dict(self) -> dict[str, float | bool | int]:
        """JSON-able dictionary of the fields."""
        return {"left_m": self.left_m, "right_m": self.right_m, "near_m": self.near_m,
                "width_m": self.width_m, "left_cut": self.left_cut, "right_cut": self.right_cut,
                "n_points": self.n_points}


@dataclass(frozen=True, eq=False)
class FrameMap:
    """The local map of one frame, robot frame.

    Attributes
    ----------
    obstacles : tuple of Obstacle
        Left to right by bearing (the order along the stripe), so adjacent entries are
        neighbours in the profile; a far piece seen beside a near one can overlap it in ``y``.
    free_range_m : float
        Horizontal range from the robot origin at which the sheet meets the floor along the
        optical axis (``(h - d) / tan alpha`` for a level camera at the origin); inf if it never
        does.
    scan_bearing_rad : (W',) float array
        Robot-frame bearing (from the robot origin, left positive) of each scan column: of its
        return where it has one, else of where the sheet would meet the floor in that column.
    scan_range_m : (W',) float array
        Horizontal range of the column's nearest return; inf where none.
    scan_hit : (W',) bool array
        The column has a return (floor or obstacle).
    scan_floor : (W',) bool array
        The column's return is floor.
    points_robot : (N, 3) float array
        Every valid point of the frame within ``max_range_m``, robot frame.
    point_floor : (N,) bool array
        Which of ``points_robot`` are floor.
    scan_index : (W',) int array
        The image column (row for a vertical stripe) of each scan entry.
    frame : int
        Frame index.
    """

    obstacles: tuple[Obstacle, ...]
    free_range_m: float
    scan_bearing_rad: NDArray[np.float64]
    scan_range_m: NDArray[np.float64]
    scan_hit: NDArray[np.bool_]
    scan_floor: NDArray[np.bool_]
    points_robot: NDArray[np.float64]
    point_floor: NDArray[np.bool_]
    scan_index: NDArray[np.int_]
    frame: int = -1

    @property
    def no_return(self) -> NDArray[np.int_]:
        """Scan columns (image columns) without any return."""
        return self.scan_index[~self.scan_hit]

    @property
    def scan_obstacle(self) -> NDArray[np.bool_]:
        """Scan columns whose return is an obstacle (a hit that is not floor)."""
        return self.scan_hit & ~self.scan_floor


def free_range(rig: Rig) -> float:
    """Where the laser sheet meets the floor, straight ahead (``docs/paper-errata.md``, Table 1).

    Intersects three planes in the robot frame: the laser sheet, the floor ``z = 0`` and the
    vertical plane containing the optical axis. Works for any mount pitch and plane roll.

    Parameters
    ----------
    rig : Rig
        With a laser plane.

    Returns
    -------
    float
        Horizontal distance from the robot origin, metres; inf if the sheet meets the floor
        only behind the camera or not at all (``alpha <= 0`` for a level camera).

    Raises
    ------
    LasercalError
        If the rig has no laser plane.

    Examples
    --------
    >>> from lasercal.camera import Camera
    >>> from lasercal.laser_plane import LaserPlane
    >>> rig = Rig(Camera.ideal(640, 480, 600.0), LaserPlane.from_tilt_baseline(0.0875, 0.06))
    >>> round(free_range(rig), 4)  # (0.25 - 0.06) / tan(0.0875)
    2.1659
    """
    plane = require_laser(rig)
    T = rig.mount.T_robot_cam
    R, c = T[:3, :3], T[:3, 3]
    n_r = R @ plane.n
    k_r = plane.k + n_r @ c
    axis = R[:, 2]
    side = np.cross(axis, [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-9:
        return float("inf")  # camera looking straight down or up
    A = np.array([n_r, [0.0, 0.0, 1.0], side])
    b = np.array([k_r, 0.0, side @ c])
    if abs(np.linalg.det(A)) < 1e-12:
        return float("inf")
    p = np.linalg.solve(A, b)
    if (p - c) @ axis <= 0:
        return float("inf")
    return float(np.hypot(p[0], p[1]))


class LocalMapper:
    """Builds :class:`FrameMap` objects for one rig, with the per-rig geometry done once.

    Parameters
    ----------
    rig : Rig
        With a laser plane.
    config : LocalMapConfig
    orientation : {"horizontal", "vertical"}
        Stripe orientation: the scan runs over image columns (horizontal) or rows (vertical).

    Raises
    ------
    LasercalError
        If the rig has no laser plane.
    """

    def __init__(self, rig: Rig, *, config: LocalMapConfig | None = None,
                 orientation: str = "horizontal") -> None:
        self._plane = require_laser(rig)
        self.rig = rig
        self.config = LocalMapConfig() if config is None else config
        self.orientation = orientation
        self._axis = 0 if orientation == "horizontal" else 1
        T = rig.mount.T_robot_cam
        self._R, self._t = np.array(T[:3, :3]), np.array(T[:3, 3])
        self._RT = np.ascontiguousarray(self._R.T)
        cam = rig.camera
        self._n_cols = cam.width if self._axis == 0 else cam.height
        # Does a larger column index mean further right (smaller robot y)?
        self._index_goes_right = bool(self._R[1, self._axis] < 0)
        self.free_range_m = free_range(rig)
        self._bearing0 = self._floor_bearings()
        self._index = np.arange(self._n_cols)

    def _floor_bearings(self) -> NDArray[np.float64]:
        """Bearing of each column's expected return (the sheet on the floor), else its ray."""
        cam, plane = self.rig.camera, self._plane
        idx = np.arange(self._n_cols, dtype=float)
        other = np.full_like(idx, cam.cy if self._axis == 0 else cam.cx)
        uv = np.column_stack([idx, other] if self._axis == 0 else [other, idx])
        d_r = cam.rays(uv) @ self._R.T                      # ray directions, robot frame
        bearing = np.arctan2(d_r[:, 1], d_r[:, 0])
        # Where the sheet meets the floor in each column: walk the column to the floor line.
        n_f, k_f = self.rig.mount.floor_plane_cam()
        line = np.cross(plane.n, n_f)
        if np.linalg.norm(line) > 1e-9:
            A = np.array([plane.n, n_f, line])
            p0 = np.linalg.solve(A, np.array([plane.k, k_f, 0.0]))
            s = np.linspace(-20.0, 20.0, 4001)
            pts = p0 + s[:, None] * (line / np.linalg.norm(line))
            uv_f, vis = cam.project_masked(pts)
            if np.count_nonzero(vis) > 2:
                pr = pts[vis] @ self._R.T + self._t
                key = uv_f[vis, self._axis]
                order = np.argsort(key)
                b_f = np.arctan2(pr[order, 1], pr[order, 0])
                inside = (idx >= key[order][0]) & (idx <= key[order][-1])
                bearing = np.where(inside, np.interp(idx, key[order], b_f), bearing)
        return bearing

    def __call__(self, tri: Triangulated, uv: ArrayLike | None = None, *,
                 frame: int | None = None) -> FrameMap:
        """Local map of one frame; see :func:`frame_map`."""
        uv_arr = tri.uv if uv is None else np.asarray(uv, dtype=np.float64)
        if uv_arr.shape != (len(tri), 2):
            raise ConfigError(f"uv: expected shape ({len(tri)}, 2) to match tri, got "
                              f"{uv_arr.shape}")
        cfg = self.config
        ok = tri.valid
        if ok.all():
            p_r = tri.p_cam @ self._RT
            sig = tri.sigma_z
            col = np.rint(uv_arr[:, self._axis]).astype(np.intp)
        else:
            p_r = tri.p_cam[ok] @ self._RT
            sig = tri.sigma_z[ok]
            col = np.rint(uv_arr[ok, self._axis]).astype(np.intp)
        p_r += self._t
        x, y = p_r[:, 0], p_r[:, 1]
        rng = np.sqrt(x * x + y * y)
        keep = rng <= cfg.max_range_m
        increasing = col.size < 2 or bool((col[1:] > col[:-1]).all())
        lo, hi = (col[0], col[-1]) if increasing and col.size else (col.min(initial=0),
                                                                     col.max(initial=0))
        if lo < 0 or hi >= self._n_cols:
            keep &= (col >= 0) & (col < self._n_cols)
        if not keep.all():
            p_r, col, rng, sig = p_r[keep], col[keep], rng[keep], sig[keep]
        floor = p_r[:, 2] <= cfg.floor_tol_m
        sel = None if increasing else self._nearest_per_column(col, rng)
        if sel is not None:                         # several points in a column: keep nearest
            col_s, rng_s, p_s, floor_s, sig = col[sel], rng[sel], p_r[sel], floor[sel], sig[sel]
        else:
            col_s, rng_s, p_s, floor_s = col, rng, p_r, floor
        scan_range = np.full(self._n_cols, np.inf)
        scan_floor = np.zeros(self._n_cols, dtype=bool)
        scan_bearing = self._bearing0.copy()
        scan_range[col_s] = rng_s
        scan_floor[col_s] = floor_s
        scan_bearing[col_s] = np.arctan2(p_s[:, 1], p_s[:, 0])
        if floor_s.any():
            obst = ~floor_s
            col_s, rng_s, p_s, sig = col_s[obst], rng_s[obst], p_s[obst], sig[obst]
        obstacles = self._obstacles(col_s, rng_s, p_s, sig)
        return FrameMap(obstacles=obstacles, free_range_m=self.free_range_m,
                        scan_bearing_rad=scan_bearing, scan_range_m=scan_range,
                        scan_hit=np.isfinite(scan_range), scan_floor=scan_floor,
                        points_robot=p_r, point_floor=floor, scan_index=self._index,
                        frame=tri.frame if frame is None else int(frame))

    @staticmethod
    def _nearest_per_column(col: NDArray[np.intp],
                            rng: NDArray[np.float64]) -> NDArray[np.intp] | None:
        """Indices of the nearest point of each column, increasing column; None: all of them."""
        if col.size < 2 or (col[1:] > col[:-1]).all():
            return None                             # the detector's usual output: one per column
        order = np.lexsort((rng, col))
        first = np.ones(order.size, dtype=bool)
        first[1:] = col[order][1:] != col[order][:-1]
        return order[first]

    def _obstacles(self, col: NDArray[np.intp], rng: NDArray[np.float64],
                   p_r: NDArray[np.float64], sig: NDArray[np.float64]) -> tuple[Obstacle, ...]:
        """Split the obstacle profile (sorted by column) at range jumps and gaps."""
        cfg = self.config
        if col.size < cfg.min_points:
            return ()
        dist, noise = _steps(p_r, sig, cfg.jump_sigmas)
        far = dist > cfg.max_gap_m + noise
        spike = far[:-1] & far[1:]                  # far from both neighbours
        if spike.any():
            col, rng, p_r, sig = _drop_spikes(col, rng, p_r, sig, spike, cfg)
            dist, noise = _steps(p_r, sig, cfg.jump_sigmas)
            far = dist > cfg.max_gap_m + noise
        split = far | (np.abs(rng[1:] - rng[:-1]) > cfg.jump_abs_m + cfg.jump_rel * rng[1:] + noise)
        starts = np.flatnonzero(np.concatenate(([True], split)))
        counts = np.empty_like(starts)
        counts[:-1] = starts[1:] - starts[:-1]
        counts[-1] = col.size - starts[-1]
        near = np.minimum.reduceat(p_r[:, 0], starts)
        y_max = np.maximum.reduceat(p_r[:, 1], starts)
        y_min = np.minimum.reduceat(p_r[:, 1], starts)
        lo_cut = col[starts] <= cfg.edge_px
        hi_cut = col[starts + counts - 1] >= self._n_cols - 1 - cfg.edge_px
        left_cut, right_cut = (lo_cut, hi_cut) if self._index_goes_right else (hi_cut, lo_cut)
        big = counts >= cfg.min_points
        if not big.all():
            near, y_max, y_min, counts = near[big], y_max[big], y_min[big], counts[big]
            left_cut, right_cut = left_cut[big], right_cut[big]
        rows = zip(y_max.tolist(), y_min.tolist(), near.tolist(), left_cut.tolist(),
                   right_cut.tolist(), counts.tolist(), strict=True)
        out = [Obstacle(left_m=a, right_m=b, near_m=c, width_m=a - b, left_cut=lc, right_cut=rc,
                        n_points=n) for a, b, c, lc, rc, n in rows]
        # segments come in column order; report them left to right by bearing (image order),
        # which keeps neighbours in the profile adjacent (Table 1's gaps lie between them)
        return tuple(out) if self._index_goes_right else tuple(reversed(out))


def _steps(p_r: NDArray[np.float64], sig: NDArray[np.float64],
           k: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Floor-plane distance between neighbouring returns and ``k`` std of their difference."""
    dx = p_r[1:, 0] - p_r[:-1, 0]
    dy = p_r[1:, 1] - p_r[:-1, 1]
    s2 = sig * sig
    return np.sqrt(dx * dx + dy * dy), k * np.sqrt(s2[1:] + s2[:-1])


def _drop_spikes(col: NDArray[np.intp], rng: NDArray[np.float64], p_r: NDArray[np.float64],
                 sig: NDArray[np.float64], spike: NDArray[np.bool_], cfg: LocalMapConfig
                 ) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64],
                            NDArray[np.float64]]:
    """Drop returns far from both neighbours (``spike``, (N-2,)) when these are close."""
    d = p_r[2:, :2] - p_r[:-2, :2]
    near = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2) <= cfg.max_gap_m + cfg.jump_sigmas * np.sqrt(
        sig[2:] ** 2 + sig[:-2] ** 2)
    keep = np.ones(col.size, dtype=bool)
    keep[1:-1] = ~(spike & near)
    return col[keep], rng[keep], p_r[keep], sig[keep]


def frame_map(tri: Triangulated, uv: ArrayLike, rig: Rig, *,
              config: LocalMapConfig | None = None) -> FrameMap:
    """Obstacles, free range and per-column scan of one frame (paper Sec 4-5, Table 1's inputs).

    For many frames build a :class:`LocalMapper` once (``LocalMapper(rig, config=...)(tri)``):
    this function redoes the per-rig geometry on every call.

    Parameters
    ----------
    tri : Triangulated
        The frame's stripe points (:func:`lasercal.sensing.triangulate.triangulate`).
    uv : (N, 2) float array, pixels
        The stripe centres ``tri`` was made from (their integer column is the scan column).
    rig : Rig
        Camera, laser plane and mount.
    config : LocalMapConfig, optional

    Returns
    -------
    FrameMap
        Empty (no obstacles, no returns) for a frame without stripe points.

    Raises
    ------
    LasercalError
        If the rig has no laser plane.
    ValueError
        If ``uv`` does not match ``tri``.

    Examples
    --------
    >>> from lasercal.camera import Camera
    >>> from lasercal.laser_plane import LaserPlane
    >>> from lasercal.sensing.triangulate import triangulate
    >>> rig = Rig(Camera.ideal(640, 480, 600.0), LaserPlane.from_tilt_baseline(0.0875, 0.06))
    >>> empty = triangulate(np.zeros((0, 2)), rig)
    >>> fm = frame_map(empty, empty.uv, rig)
    >>> len(fm.obstacles), int(fm.scan_hit.sum()), round(fm.free_range_m, 3)
    (0, 0, 2.166)
    """
    mapper = LocalMapper(rig, config=config, orientation=tri.orientation)
    return mapper(tri, uv)
