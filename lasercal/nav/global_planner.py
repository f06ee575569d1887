"""A global planner on the remembered obstacle map: an inflated cost grid and its shortest path.

What a ROS user's ``move_base`` does with ``navfn``: the obstacle returns remembered in the
odometry frame (:mod:`lasercal.nav.memory`) are rasterised on a square grid around the robot and
the goal; a cell whose centre is closer than the robot's radius to a return is *lethal* (the
footprint would overlap it); beyond, the cost decays exponentially over ``inflation_m`` (the
costmap's inflation layer), so that paths keep away from obstacles where there is room.
Unknown cells are free: the map holds only what the sensor has seen, and the planner is
optimistic about the rest (``navfn``'s ``allow_unknown``). The shortest path over the
8-connected grid is :func:`scipy.sparse.csgraph.dijkstra` on a graph built with numpy.

How it fails: the grid is as good as the memory. A return forgotten (out of range, or after
too much motion) is free again, and a path may lead back to it; a cell is lethal or not from
its centre, so a gap is judged to within half a cell.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import distance_transform_edt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from lasercal.errors import ConfigError, require_positive

__all__ = ["CostGrid", "GlobalPath", "GridConfig", "cost_grid", "lookahead_point",
           "path_blocked", "plan_path"]

# 8-connected moves, each edge once (the graph is undirected): right, up, up-right, up-left
_MOVES = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclass(frozen=True)
class GridConfig:
    """Size and costs of the planning grid.

    Parameters
    ----------
    cell_m : float
        Side of a square cell, metres.
    padding_m : float
        The grid reaches this far beyond the robot, the goal and every remembered return.
    inflation_m : float
        Beyond the lethal radius, the cost decays to zero over this distance, metres.
    cost_scale : float
        Cost at the lethal radius, relative to the length of a step (1: a step there costs
        twice a step in the open).
    decay_m : float
        e-folding length of the cost beyond the lethal radius, metres.
    """

    cell_m: float = 0.05
    padding_m: float = 1.0
    inflation_m: float = 0.5
    cost_scale: float = 5.0
    decay_m: float = 0.15

    def __post_init__(self) -> None:
        require_positive(self, "cell_m", "decay_m")
        for name in ("padding_m", "inflation_m", "cost_scale"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"GridConfig.{name}: expected >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class CostGrid:
    """An inflated occupancy grid in the odometry frame.

    Row ``i``, column ``j`` is the cell whose centre is ``origin + cell_m * (j, i)``.

    Parameters
    ----------
    origin : (2,) tuple
        Centre of cell ``(0, 0)``, odometry frame, metres.
    cell_m : float
    lethal : (H, W) bool array
        Cells whose centre is closer than the robot's radius to a return.
    cost : (H, W) float array
        Inflation cost (0 in the open, ``cost_scale`` at the lethal radius, inf when lethal).
    """

    origin: tuple[float, float]
    cell_m: float
    lethal: NDArray[np.bool_] = field(repr=False)
    cost: NDArray[np.float64] = field(repr=False)

    def cell_of(self, xy: ArrayLike) -> tuple[int, int]:
        """Row and column of the cell holding ``xy`` (clipped into the grid)."""
        p = np.asarray(xy, dtype=np.float64).ravel()
        j = int(np.clip(np.round((p[0] - self.origin[0]) / self.cell_m), 0,
                        self.lethal.shape[1] - 1))
        i = int(np.clip(np.round((p[1] - self.origin[1]) / self.cell_m), 0,
                        self.lethal.shape[0] - 1))
        return i, j

    def centres(self, rows: NDArray[np.int_], cols: NDArray[np.int_]) -> NDArray[np.float64]:
        """Cell centres (N, 2), odometry frame, metres."""
        return np.column_stack([self.origin[0] + self.cell_m * cols,
                                self.origin[1] + self.cell_m * rows])


@dataclass(frozen=True)
class GlobalPath:
    """A planned path.

    Parameters
    ----------
    xy : (N, 2) float array
        Cell centres from the robot's cell to the end, odometry frame, metres (N >= 1).
    reaches_goal : bool
        False when the goal's cell is unreachable: the path ends at the reachable cell
        nearest the goal.
    cost : float
        Path cost, metres of open floor.
    """

    xy: NDArray[np.float64] = field(repr=False)
    reaches_goal: bool
    cost: float


def cost_grid(
    points_xy: ArrayLike,
    robot_xy: ArrayLike,
    goal_xy: ArrayLike,
    *,
    robot_radius_m: float,
    config: GridConfig = GridConfig(),
) -> CostGrid:
    """Rasterise remembered returns and inflate them by the robot's radius.

    Parameters
    ----------
    points_xy : (M, 2) float array
        Obstacle returns, odometry frame, metres.
    robot_xy, goal_xy : (2,) float array
        The grid covers both, and every point, with ``config.padding_m`` to spare.
    robot_radius_m : float
        Lethal radius: a cell centre closer than this to a return is lethal.
    config : GridConfig

    Returns
    -------
    CostGrid

    Examples
    --------
    >>> g = cost_grid([[1.0, 0.0]], (0.0, 0.0), (2.0, 0.0), robot_radius_m=0.2)
    >>> bool(g.lethal[g.cell_of((1.0, 0.1))]), bool(g.lethal[g.cell_of((1.0, 0.3))])
    (True, False)
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    ends = np.asarray([robot_xy, goal_xy], dtype=np.float64).reshape(2, 2)
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(ends))):
        raise ConfigError("cost_grid: points, robot and goal must be finite")
    if not robot_radius_m > 0:
        raise ConfigError(f"cost_grid: robot_radius_m must be > 0, got {robot_radius_m}")
    cell, pad = config.cell_m, config.padding_m
    everything = np.concatenate([pts, ends])
    lo = np.floor((everything.min(0) - pad) / cell) * cell
    shape_wh = np.round((everything.max(0) + pad - lo) / cell).astype(int) + 1
    occupied = np.zeros((shape_wh[1], shape_wh[0]), dtype=bool)
    ij = np.round((pts - lo) / cell).astype(int)
    occupied[ij[:, 1], ij[:, 0]] = True
    dist = distance_transform_edt(~occupied) * cell if len(pts) else np.full(occupied.shape,
                                                                              np.inf)
    lethal = dist < robot_radius_m
    beyond = dist - robot_radius_m
    cost = np.where(beyond < config.inflation_m,
                    config.cost_scale * np.exp(-np.maximum(beyond, 0.0) / config.decay_m), 0.0)
    cost[lethal] = np.inf
    return CostGrid(origin=(float(lo[0]), float(lo[1])), cell_m=cell, lethal=lethal, cost=cost)


def _graph(grid: CostGrid) -> csr_matrix:
    """The 8-connected grid over non-lethal cells, edges weighted by length times cost."""
    h, w = grid.lethal.shape
    index = np.arange(h * w).reshape(h, w)
    free = ~grid.lethal
    src, dst, weight = [], [], []
    for di, dj in _MOVES:
        rows = slice(0, h - di)
        a_cols = slice(max(0, -dj), w - max(0, dj))
        b_cols = slice(max(0, dj), w - max(0, -dj))
        a, b = (rows, a_cols), (slice(di, h), b_cols)
        ok = free[a] & free[b]
        step = grid.cell_m * np.hypot(di, dj)
        src.append(index[a][ok])
        dst.append(index[b][ok])
        weight.append(step * (1.0 + 0.5 * (grid.cost[a][ok] + grid.cost[b][ok])))
    return csr_matrix((np.concatenate(weight), (np.concatenate(src), np.concatenate(dst))),
                      shape=(h * w, h * w))


def _nearest_free(grid: CostGrid, cell: tuple[int, int]) -> tuple[int, int]:
    """The cell itself if not lethal, else the nearest non-lethal cell."""
    if not grid.lethal[cell] or grid.lethal.all():
        return cell
    _, (rows, cols) = distance_transform_edt(grid.lethal, return_indices=True)
    return int(rows[cell]), int(cols[cell])


def plan_path(grid: CostGrid, start_xy: ArrayLike, goal_xy: ArrayLike) -> GlobalPath:
    """The cheapest path on the grid from the robot to the goal (Dijkstra).

    A robot whose cell is lethal (the map and the footprint disagree by a cell) starts from the
    nearest free cell; an unreachable goal gives the path to the reachable cell nearest it.

    Parameters
    ----------
    grid : CostGrid
    start_xy, goal_xy : (2,) float array
        Odometry frame, metres.

    Returns
    -------
    GlobalPath

    Examples
    --------
    >>> g = cost_grid([[1.0, y] for y in np.arange(-0.5, 0.51, 0.05)], (0.0, 0.0), (2.0, 0.0),
    ...               robot_radius_m=0.2)
    >>> p = plan_path(g, (0.0, 0.0), (2.0, 0.0))
    >>> p.reaches_goal, bool(np.abs(p.xy[:, 1]).max() > 0.7)   # round the wall's end
    (True, True)
    """
    h, w = grid.lethal.shape
    start = _nearest_free(grid, grid.cell_of(start_xy))
    goal = _nearest_free(grid, grid.cell_of(goal_xy))
    dist, pred = dijkstra(_graph(grid), directed=False, indices=start[0] * w + start[1],
                          return_predecessors=True)
    end = goal[0] * w + goal[1]
    reaches = bool(np.isfinite(dist[end]))
    if not reaches:   # the reachable cell nearest the goal
        reach = np.flatnonzero(np.isfinite(dist))
        gap = np.hypot(reach // w - goal[0], reach % w - goal[1])
        end = int(reach[np.argmin(gap)])
    cells = [end]
    while pred[cells[-1]] >= 0:
        cells.append(int(pred[cells[-1]]))
    flat = np.array(cells[::-1])
    return GlobalPath(xy=grid.centres(flat // w, flat % w), reaches_goal=reaches,
                      cost=float(dist[end]))


def lookahead_point(path_xy: ArrayLike, robot_xy: ArrayLike, lookahead_m: float
                    ) -> NDArray[np.float64]:
    """The first path point ``lookahead_m`` or farther from the robot, past its nearest point.

    Parameters
    ----------
    path_xy : (N, 2) float array
        Odometry frame, metres (N >= 1).
    robot_xy : (2,) float array
    lookahead_m : float

    Returns
    -------
    (2,) float array
        The path's last point when all of the rest is closer.

    Examples
    --------
    >>> lookahead_point([[0, 0], [0.5, 0], [1, 0], [1.5, 0]], (0.1, 0.0), 0.8).tolist()
    [1.0, 0.0]
    """
    path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    d = np.hypot(*(path - np.asarray(robot_xy, dtype=np.float64).ravel()).T)
    ahead = np.flatnonzero(d[int(np.argmin(d)):] >= lookahead_m) + int(np.argmin(d))
    return path[ahead[0]] if len(ahead) else path[-1]


def path_blocked(path_xy: ArrayLike, robot_xy: ArrayLike, points_xy: ArrayLike, *,
                 robot_radius_m: float, check_m: float) -> bool:
    """Whether a return lies within the robot's radius of the path's next ``check_m``.

    Parameters
    ----------
    path_xy : (N, 2) float array
    robot_xy : (2,) float array
    points_xy : (M, 2) float array
        Obstacle returns, the path's frame, metres.
    robot_radius_m, check_m : float
        Lethal radius; length of path checked from its point nearest the robot.

    Returns
    -------
    bool
    """
    path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return False
    k = int(np.argmin(np.hypot(*(path - np.asarray(robot_xy, dtype=np.float64).ravel()).T)))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path[k:], axis=0).T))])
    ahead = path[k:][s <= check_m]
    near = np.hypot(ahead[:, None, 0] - pts[None, :, 0], ahead[:, None, 1] - pts[None, :, 1])
    return bool(np.any(near < robot_radius_m))
