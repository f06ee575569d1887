"""A 2-D occupancy grid from planar range returns, and its ROS ``map_server`` files.

Each return is a ray on the floor plane from the sensor to where the stripe was seen. Cells the
ray crosses before its end are observed free; the end cell is occupied if the return was an
obstacle, free if it was the floor (the sheet reached the floor: nothing in between). Columns
without a return add nothing: a missing stripe is not free space (``docs/paper-errata.md``). Every
cell counts its free and occupied observations over all frames; a cell is occupied when at least
``occupied_ratio`` of its observations are hits, free when observed otherwise, unknown when never
observed.

The rays are marched with numpy (samples every half cell along every ray at once), not with a
per-cell Python loop.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError
from lasercal.io.atomic import atomic_write_bytes, atomic_write_text

__all__ = ["FREE", "OCCUPIED", "UNKNOWN", "OccupancyConfig", "OccupancyGrid", "occupancy_grid",
           "save_occupancy"]

UNKNOWN, FREE, OCCUPIED = -1, 0, 100
_RAYS_PER_CHUNK = 4096  # rays marched at once: a few hundred samples each


@dataclass(frozen=True)
class OccupancyConfig:
    """Tunables of the occupancy grid.

    Attributes
    ----------
    resolution_m : float
        Cell size, metres.
    margin_m : float
        Border added around the rays' bounding box.
    occupied_ratio : float
        A cell is occupied when ``hits / (hits + free) >= occupied_ratio``.
    max_cells : int
        Refuse grids with more cells than this along a side (a sign of a wrong pose or unit).
    """

    resolution_m: float = 0.02
    margin_m: float = 0.2
    occupied_ratio: float = 0.5
    max_cells: int = 5000

    def __post_init__(self) -> None:
        if not (self.resolution_m > 0 and self.margin_m >= 0 and 0 < self.occupied_ratio <= 1):
            raise ConfigError("OccupancyConfig: want resolution_m > 0, margin_m >= 0 and "
                             f"0 < occupied_ratio <= 1, got {self}")


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Occupancy grid on the floor, world frame; ``cells[iy, ix]``, row 0 at the smallest y.

    Attributes
    ----------
    cells : (H, W) int8 array
        -1 unknown, 0 free, 100 occupied (ROS ``nav_msgs/OccupancyGrid`` values).
    hits, free : (H, W) int32 arrays
        Occupied and free observations per cell.
    resolution_m : float
    origin_xy : (2,) float array
        World position of the lower-left corner of cell (0, 0), metres.
    """

    cells: NDArray[np.int8]
    hits: NDArray[np.int32]
    free: NDArray[np.int32]
    resolution_m: float
    origin_xy: NDArray[np.float64]

    def cell_of(self, xy: ArrayLike) -> NDArray[np.intp]:
        """``(ix, iy)`` of the cells holding world points ``xy`` (N, 2), metres."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        return np.floor((xy - self.origin_xy) / self.resolution_m).astype(np.intp)

    def image(self) -> NDArray[np.uint8]:
        """The grid as a ``map_server`` image, top row at the largest y.

        Returns
        -------
        (H, W) uint8 array
            0 occupied, 254 free, 205 unknown.
        """
        img = np.full(self.cells.shape, 205, dtype=np.uint8)
        img[self.cells == FREE] = 254
        img[self.cells == OCCUPIED] = 0
        return np.ascontiguousarray(img[::-1])


def _march(origins: NDArray[np.float64], ends: NDArray[np.float64], stop: NDArray[np.float64],
           step: float) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Sample points every ``step`` along each segment, up to ``length - stop``, with ray ids."""
    d = ends - origins
    length = np.hypot(d[:, 0], d[:, 1])
    n = np.maximum(np.floor((length - stop) / step).astype(np.intp) + 1, 0)
    total = int(n.sum())
    if total == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.intp)
    ray = np.repeat(np.arange(len(n)), n)
    first = np.cumsum(n) - n
    t = (np.arange(total) - first[ray]) * step
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(length[:, None] > 0, d / length[:, None], 0.0)
    return origins[ray] + unit[ray] * t[:, None], ray


def occupancy_grid(origins: ArrayLike, ends: ArrayLike, occupied: ArrayLike, *,
                   config: OccupancyConfig | None = None) -> OccupancyGrid:
    """Occupancy grid from rays on the floor plane (free along each ray, hits occupied).

    Parameters
    ----------
    origins : (N, 2) float array, metres, world frame
        Sensor position of each ray.
    ends : (N, 2) float array, metres, world frame
        Where each ray's return is; must be finite (leave out columns with no return).
    occupied : (N,) bool array
        True where the return is an obstacle, False where it is the floor.
    config : OccupancyConfig, optional

    Returns
    -------
    OccupancyGrid

    Raises
    ------
    ValueError
        On mismatched shapes, non-finite ends, or a grid larger than ``config.max_cells``.

    Examples
    --------
    >>> g = occupancy_grid([[0.0, 0.0]], [[1.0, 0.0]], [True],
    ...                    config=OccupancyConfig(resolution_m=0.1, margin_m=0.0))
    >>> g.cells[g.cell_of([0.5, 0.0])[0, 1], g.cell_of([0.5, 0.0])[0, 0]].item()
    0
    >>> int((g.cells == 100).sum())
    1
    """
    cfg = OccupancyConfig() if config is None else config
    o = np.atleast_2d(np.asarray(origins, dtype=np.float64))
    e = np.atleast_2d(np.asarray(ends, dtype=np.float64))
    occ = np.asarray(occupied, dtype=bool).ravel()
    if o.shape != e.shape or o.shape[1:] != (2,) or occ.shape != (len(e),):
        raise ConfigError(f"origins {o.shape}, ends {e.shape}, occupied {occ.shape}: "
                         "want (N, 2), (N, 2) and (N,)")
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(e))):
        raise ConfigError("ends: expected finite points; leave out columns without a return")
    res = cfg.resolution_m
    allp = np.vstack([o, e]) if len(e) else np.zeros((1, 2))
    lo = np.floor((allp.min(axis=0) - cfg.margin_m) / res) * res
    shape_xy = np.ceil((allp.max(axis=0) + cfg.margin_m - lo) / res).astype(int) + 1
    if np.any(shape_xy > cfg.max_cells):
        raise ConfigError(f"occupancy grid of {shape_xy[0]}x{shape_xy[1]} cells exceeds "
                         f"max_cells={cfg.max_cells}: check the poses' units or raise resolution_m")
    w, h = int(shape_xy[0]), int(shape_xy[1])
    # free: stop one cell short of a hit (its own cell stays a hit), run to the end of floor rays
    stop = np.where(occ, res, 0.0)
    free = np.zeros((h, w), dtype=np.int32)
    for i in range(0, len(e), _RAYS_PER_CHUNK):    # bounded memory for long runs
        sl = slice(i, i + _RAYS_PER_CHUNK)
        samples, ray = _march(o[sl], e[sl], stop[sl], 0.5 * res)
        free += _count(samples, lo, res, w, h, ray=ray)
    hits = _count(e[occ], lo, res, w, h)
    free_only = _count(e[~occ], lo, res, w, h)
    free += free_only
    seen = hits + free
    cells = np.full((h, w), UNKNOWN, dtype=np.int8)
    cells[seen > 0] = FREE
    cells[(hits > 0) & (hits >= cfg.occupied_ratio * seen)] = OCCUPIED
    return OccupancyGrid(cells=cells, hits=hits, free=free, resolution_m=res, origin_xy=lo)


def _count(xy: NDArray[np.float64], lo: NDArray[np.float64], res: float, w: int, h: int, *,
           ray: NDArray[np.intp] | None = None) -> NDArray[np.int32]:
    """Observations per cell of points ``xy``; with ``ray`` ids, one per ray per cell."""
    if len(xy) == 0:
        return np.zeros((h, w), dtype=np.int32)
    ij = np.floor((xy - lo) / res).astype(np.intp)
    ij[:, 0] = np.clip(ij[:, 0], 0, w - 1)
    ij[:, 1] = np.clip(ij[:, 1], 0, h - 1)
    flat = ij[:, 1] * w + ij[:, 0]
    if ray is not None and flat.size > 1:    # samples run along each ray: drop repeats in a cell
        new = np.ones(flat.size, dtype=bool)
        new[1:] = (flat[1:] != flat[:-1]) | (ray[1:] != ray[:-1])
        flat = flat[new]
    return np.bincount(flat, minlength=w * h).astype(np.int32).reshape(h, w)


def save_occupancy(png_path: str | os.PathLike[str], grid: OccupancyGrid, *,
                   occupied_thresh: float = 0.65, free_thresh: float = 0.196) -> None:
    """Write ``NAME.png`` and ``NAME.yaml`` in ROS ``map_server`` form, each atomically.

    Parameters
    ----------
    png_path : path-like
        The image; the YAML goes beside it with the same stem.
    grid : OccupancyGrid
    occupied_thresh, free_thresh : float
        ``map_server`` thresholds (``negate: 0``: pixel 0 is occupied, 254 free, 205 unknown).

    Raises
    ------
    OSError
        If the folder cannot be written.
    """
    import cv2  # core dependency; imported here so that importing this module stays light

    png_path = Path(png_path)
    ok, buf = cv2.imencode(".png", grid.image())
    if not ok:
        raise OSError(f"{png_path}: PNG encoding failed")
    atomic_write_bytes(png_path, buf.tobytes())
    ox, oy = (float(v) for v in grid.origin_xy)
    text = (f"image: {png_path.name}\n"
            f"resolution: {grid.resolution_m:.6g}\n"
            f"origin: [{ox:.6f}, {oy:.6f}, 0.0]\n"
            "negate: 0\n"
            f"occupied_thresh: {occupied_thresh}\n"
            f"free_thresh: {free_thresh}\n"
            "mode: trinary\n")
    atomic_write_text(png_path.with_suffix(".yaml"), text)
