"""Seeded random worlds for the navigation benchmarks.

:func:`random_world` scatters cylinders and boxes between side walls, kept apart so that a path
is almost always open. :func:`barn_like_world` lays out a world as the BARN benchmark's are
(Perille et al., 2020): a corridor lined with posts and a field of posts grown by a cellular
automaton, for a Jackal-sized robot. BARN's own 300 worlds are not bundled (ten are in
``../shared/data/barn_sample``); these are fields of the same kind, for as many held-out
worlds as a study needs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import convolve

from lasercal.errors import ConfigError
from lasercal.io.sdf import ROBOT_PRESETS, robot_from_size
from lasercal.nav.global_planner import GridConfig, cost_grid, plan_path
from lasercal.scene import Box, Cylinder, RobotSpec, Target, Wall, World
from lasercal.sim.metrics import passage_radius_m

__all__ = ["barn_like_world", "random_world"]

# BARN's layout, as its sample worlds have it: posts on a grid of 0.15 m cells, column i at
# x = 0.15 i - 4.575 and row j at y = 0.15 j + 0.075; side walls in columns 1 and 30 over rows
# 0-63, the closed end in row 0, the field in columns 2-29 of rows 34-63
_CELL_M, _POST_R_M, _POST_H_M = 0.15, 0.075, 1.0
_X0, _Y0 = -4.575, 0.075
_ROWS, _FIELD_ROWS, _FIELD_COLS = 64, 30, 28
_BARN_START, _BARN_GOAL = (-2.25, 3.0, np.pi / 2), (-2.25, 13.0)
_NEIGHBOURS = np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]])


def random_world(
    rng: int | np.random.Generator | None,
    *,
    n_cylinders: int = 10,
    n_boxes: int = 2,
    walls: bool = True,
    length_m: float = 6.0,
    width_m: float = 3.0,
    clear_m: float = 0.6,
) -> World:
    """A BARN-style field: random cylinders and boxes between a start and a target, side walls.

    The robot starts at the origin facing +x; the target is ``length_m`` ahead with a small
    random lateral offset. Obstacles keep ``clear_m`` from the start, the target and each other
    (so a path about ``clear_m`` wide exists between any two, wider than the 0.4 m robot),
    which makes the field hard but, unlike a dense random field, almost always passable.

    Parameters
    ----------
    rng : int, Generator or None
        Seed.
    n_cylinders, n_boxes : int
        Obstacles to place (fewer if no room is found).
    walls : bool
        Enclose the field: side walls at ``y = +-width_m / 2``, end walls 0.7 m behind the start
        and 0.8 m beyond the target.
    length_m, width_m : float
        Field size, metres.
    clear_m : float
        Minimum free distance between obstacles, and from the start and target.

    Returns
    -------
    World
    """
    g = np.random.default_rng(rng)
    target = (length_m, float(g.uniform(-0.3, 0.3) * width_m / 2))
    placed: list[tuple[float, float, float]] = []  # (x, y, bounding radius)
    cylinders, boxes = [], []
    for kind in ["c"] * n_cylinders + ["b"] * n_boxes:
        for _ in range(50):
            x = float(g.uniform(0.8, length_m - 0.6))
            y = float(g.uniform(-width_m / 2 + 0.3, width_m / 2 - 0.3))
            if kind == "c":
                r = float(g.uniform(0.08, 0.3))
            else:
                sx, sy = float(g.uniform(0.2, 0.6)), float(g.uniform(0.2, 0.6))
                r = float(np.hypot(sx, sy) / 2)
            far = all(np.hypot(x - px, y - py) >= r + pr + clear_m for px, py, pr in placed)
            if far and np.hypot(x, y) >= r + clear_m and \
                    np.hypot(x - target[0], y - target[1]) >= r + clear_m:
                placed.append((x, y, r))
                if kind == "c":
                    cylinders.append(Cylinder((x, y), r, height=float(g.uniform(0.4, 1.0))))
                else:
                    boxes.append(Box((x, y), (sx, sy, float(g.uniform(0.3, 0.8))),
                                     yaw=float(g.uniform(0, np.pi))))
                break
    wall_list: tuple[Wall, ...] = ()
    if walls:
        x0, x1, y1 = -0.7, length_m + 0.8, width_m / 2
        wall_list = (Wall((x0, y1), (x1, y1)), Wall((x0, -y1), (x1, -y1)),
                     Wall((x0, -y1), (x0, y1)), Wall((x1, -y1), (x1, y1)))
    return World(cylinders=tuple(cylinders), boxes=tuple(boxes), walls=wall_list,
                 target=Target(target), robot=RobotSpec())


def barn_like_world(rng: int | np.random.Generator | None, *,
                    fill: tuple[float, float] = (0.25, 0.40),
                    rounds: tuple[int, int] = (1, 2), min_passage_m: float = 0.35,
                    max_tries: int = 1000) -> World:
    """A world laid out as BARN's: a corridor lined with posts, a field grown by an automaton.

    The layout is that of the BARN benchmark's sample worlds: posts 0.075 m in radius and 1 m
    tall on a 0.15 m grid; a row of posts along each side of a corridor 4.35 m wide
    (x = -4.425 .. -0.075, y = 0.075 .. 9.525) and across its closed end; the field in the
    corridor's last 30 rows (y >= 5.175); a Jackal at (-2.25, 3) facing +y, and the goal at
    (-2.25, 13), beyond the open end. The field is this function's own cellular automaton
    (BARN's generator is not in the sample): each of its 30 x 28 cells holds a post with
    probability ``fill`` (drawn per world), then, ``rounds`` times (drawn per world), a cell
    fills where 5 or more of its 8 neighbours are filled and stays filled where 4 or more
    are, the side walls counting as filled. A field is kept when a circle of
    ``min_passage_m`` can get from the start to the goal
    (:func:`lasercal.sim.metrics.passage_radius_m`), as BARN keeps the worlds a Jackal can
    cross; else the next field is drawn. With the defaults, seeds 0-59 give fields 3-24 %
    filled (median 10 %) and passages of 0.35-1 m; the sample's are 4-19 % and 0.38-1 m.

    The reference path (for BARN's metric) is the shortest route on a 5 cm grid that keeps the
    robot's half-width clear of the posts, to within a cell
    (:func:`lasercal.nav.global_planner.plan_path`): 10-11.2 m long for seeds 0-59. BARN's
    own follows its 0.15 m cells and is 10.4-12.1 m long in the sample, so a run here scores
    a little lower in BARN's metric for the same time.

    Parameters
    ----------
    rng : int, Generator or None
        Seed.
    fill : (low, high)
        Range of the probability that a cell starts filled.
    rounds : (low, high)
        Range (inclusive) of the automaton's rounds.
    min_passage_m : float
        Radius of the circle that must get through, metres.
    max_tries : int
        Fields drawn at most before giving up.

    Returns
    -------
    World

    Raises
    ------
    ConfigError
        If no field of ``max_tries`` lets the circle through.

    Examples
    --------
    >>> w = barn_like_world(0)
    >>> len(w.cylinders) > 156, w.robot.width_m, w.target.position   # 156 posts of walls
    (True, 0.43, (-2.25, 13.0))
    """
    g = np.random.default_rng(rng)
    robot = robot_from_size(*ROBOT_PRESETS["jackal"], start=_BARN_START)
    for _ in range(max_tries):
        field = _grow_field(g, float(g.uniform(*fill)), int(g.integers(rounds[0], rounds[1] + 1)))
        world = World(cylinders=_posts(field), target=Target(_BARN_GOAL), robot=robot)
        if passage_radius_m(world) >= min_passage_m:
            return replace(world, reference_path=_reference_path(world))
    raise ConfigError(f"barn_like_world: no field of {max_tries} lets a circle of "
                      f"{min_passage_m} m through (fill {fill}, rounds {rounds})")


def _grow_field(g: np.random.Generator, fill: float, rounds: int) -> NDArray[np.bool_]:
    """The field's cells (rows along +y): filled at random, then smoothed ``rounds`` times."""
    cells = g.uniform(size=(_FIELD_ROWS, _FIELD_COLS)) < fill
    for _ in range(rounds):
        walled = np.pad(cells, ((1, 1), (1, 1)), constant_values=True)  # the side walls
        walled[0, 1:-1] = False  # the corridor before the field, between its walls
        walled[-1] = False  # beyond the field: the walls end with it
        n = convolve(walled.astype(np.int_), _NEIGHBOURS, mode="constant")[1:-1, 1:-1]
        cells = np.where(cells, n >= 4, n >= 5)
    return cells


def _posts(field: NDArray[np.bool_]) -> tuple[Cylinder, ...]:
    """The walls' posts and the field's, as cylinders (frame W)."""
    rows = np.arange(_ROWS)
    ij = [np.column_stack([np.full(_ROWS, 1), rows]), np.column_stack([np.full(_ROWS, 30), rows]),
          np.column_stack([np.arange(2, 30), np.zeros(_FIELD_COLS, np.int_)])]
    fj, fi = np.nonzero(field)
    ij.append(np.column_stack([fi + 2, fj + _ROWS - _FIELD_ROWS]))
    xy = np.vstack(ij) * _CELL_M + np.array([_X0, _Y0])
    return tuple(Cylinder((float(x), float(y)), _POST_R_M, height=_POST_H_M) for x, y in xy)


def _reference_path(world: World) -> tuple[tuple[float, float], ...]:
    """Waypoints of the shortest route keeping the robot's half-width off the posts."""
    assert world.target is not None
    centres = np.array([c.center for c in world.cylinders])
    start, goal = world.robot.start[:2], world.target.position
    grid = cost_grid(centres, start, goal, robot_radius_m=_POST_R_M + world.robot.width_m / 2,
                     config=GridConfig(cell_m=0.05, inflation_m=0.0, cost_scale=0.0))
    path = plan_path(grid, start, goal)
    return tuple((round(float(x), 4), round(float(y), 4)) for x, y in path.xy[::4])
