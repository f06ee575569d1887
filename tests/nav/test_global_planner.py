import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.nav.global_planner import (
    GridConfig,
    cost_grid,
    lookahead_point,
    path_blocked,
    plan_path,
)

RADIUS = 0.2
OPEN = GridConfig(cost_scale=0.0)   # no inflation cost: the path is the geometric shortest


def wall(x, y0, y1, step=0.02):
    """Returns along a wall across x = const, odometry frame."""
    return np.column_stack([np.full(round((y1 - y0) / step) + 1, x),
                            np.linspace(y0, y1, round((y1 - y0) / step) + 1)])


def length(xy):
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def min_distance(xy, pts):
    return float(np.min(np.hypot(xy[:, None, 0] - pts[None, :, 0],
                                 xy[:, None, 1] - pts[None, :, 1])))


def test_lethal_cells_are_those_within_the_radius_and_the_cost_decays_beyond():
    g = cost_grid([[1.0, 0.0]], (0.0, 0.0), (2.0, 0.0), robot_radius_m=RADIUS)
    rows, cols = np.indices(g.lethal.shape)
    centres = g.centres(rows.ravel(), cols.ravel())
    d = np.hypot(centres[:, 0] - 1.0, centres[:, 1]).reshape(g.lethal.shape)
    # the point lies on a cell centre, so the grid's distances are exact (ties at the radius
    # fall either way by rounding)
    clear = np.abs(d - RADIUS) > 1e-9
    assert np.array_equal(g.lethal[clear], (d < RADIUS)[clear]) and g.lethal.sum() > 40
    assert np.all(np.isinf(g.cost[g.lethal]))
    cfg = GridConfig()
    ring = (d > RADIUS + 0.01) & (d < RADIUS + cfg.inflation_m - 0.01)
    # exponential decay with distance beyond the radius, zero past the inflation distance
    expected = cfg.cost_scale * np.exp(-(d[ring] - RADIUS) / cfg.decay_m)
    assert np.allclose(g.cost[ring], expected, rtol=0.0, atol=1e-12)
    assert np.all(g.cost[d > RADIUS + cfg.inflation_m + 0.01] == 0.0)


def test_path_goes_round_a_wall_at_the_robot_radius_and_is_near_the_shortest():
    pts = wall(1.0, -0.5, 0.5)
    g = cost_grid(pts, (0.0, 0.0), (2.0, 0.0), robot_radius_m=RADIUS, config=OPEN)
    p = plan_path(g, (0.0, 0.0), (2.0, 0.0))
    assert p.reaches_goal
    assert np.allclose(p.xy[0], (0.0, 0.0)) and np.allclose(p.xy[-1], (2.0, 0.0))
    assert min_distance(p.xy, pts) >= RADIUS
    # shortest: through the inflated wall end (1, +-0.7), 2 * hypot(1, 0.7) = 2.44 m; an
    # 8-connected grid path is at most 1 / cos(22.5 deg) = 8.2 % longer, plus a cell
    best = 2 * np.hypot(1.0, 0.7)
    assert best - 0.05 <= length(p.xy) <= best * 1.083 + 0.05
    assert p.cost == pytest.approx(length(p.xy), rel=1e-9)   # no inflation cost: cost is length


def test_inflation_cost_keeps_the_path_in_the_middle_of_a_wide_gap():
    # two walls along x = 1 with a 1.2 m gap between y = -0.6 and 0.6, the goal off-centre
    pts = np.concatenate([wall(1.0, -2.0, -0.6), wall(1.0, 0.6, 2.0)])
    start, goal = (0.0, 0.3), (2.0, 0.3)
    through = plan_path(cost_grid(pts, start, goal, robot_radius_m=RADIUS), start, goal).xy
    y_gap = through[np.argmin(np.abs(through[:, 0] - 1.0)), 1]
    # the open grid would cross at y = 0.3, 0.3 m from a wall's end; with inflation the
    # crossing moves toward the middle of the gap
    assert abs(y_gap) < 0.2
    shortest = plan_path(cost_grid(pts, start, goal, robot_radius_m=RADIUS, config=OPEN),
                         start, goal).xy
    assert shortest[np.argmin(np.abs(shortest[:, 0] - 1.0)), 1] == pytest.approx(0.3)


def test_an_enclosed_goal_gives_the_path_to_the_nearest_reachable_cell():
    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    ring = np.column_stack([2.0 + 0.5 * np.cos(a), 0.5 * np.sin(a)])   # a pen around the goal
    g = cost_grid(ring, (0.0, 0.0), (2.0, 0.0), robot_radius_m=RADIUS)
    p = plan_path(g, (0.0, 0.0), (2.0, 0.0))
    assert not p.reaches_goal
    # outside the pen's inflated wall (0.5 + 0.2 from its centre), at most a cell beyond
    assert 0.7 <= np.hypot(p.xy[-1, 0] - 2.0, p.xy[-1, 1]) <= 0.7 + g.cell_m * 1.5


def test_a_robot_inside_the_inflation_starts_from_the_nearest_free_cell():
    pts = wall(0.1, -0.5, 0.5)      # 0.1 m ahead: the robot's own cell is lethal
    g = cost_grid(pts, (0.0, 0.0), (2.0, 0.0), robot_radius_m=RADIUS)
    assert g.lethal[g.cell_of((0.0, 0.0))]
    p = plan_path(g, (0.0, 0.0), (2.0, 0.0))
    assert p.reaches_goal and not g.lethal[g.cell_of(p.xy[0])]
    assert np.hypot(*p.xy[0]) <= 0.1 + g.cell_m


def test_lookahead_and_blocked_path():
    path = np.column_stack([np.linspace(0, 3, 61), np.zeros(61)])
    assert lookahead_point(path, (1.0, 0.2), 0.8)[0] == pytest.approx(np.sqrt(0.8**2 - 0.04) + 1,
                                                                       abs=0.05)
    assert np.array_equal(lookahead_point(path, (2.9, 0.0), 0.8), path[-1])
    blocked = dict(robot_radius_m=RADIUS, check_m=1.0)
    assert not path_blocked(path, (0.0, 0.0), np.zeros((0, 2)), **blocked)
    assert path_blocked(path, (0.0, 0.0), [[0.8, 0.15]], **blocked)
    assert not path_blocked(path, (0.0, 0.0), [[0.8, 0.25]], **blocked)   # beside it
    assert not path_blocked(path, (0.0, 0.0), [[1.5, 0.0]], **blocked)    # beyond check_m


def test_refusals():
    with pytest.raises(ConfigError, match="cell_m"):
        GridConfig(cell_m=0.0)
    with pytest.raises(ConfigError, match="inflation_m"):
        GridConfig(inflation_m=-1.0)
    with pytest.raises(ConfigError, match="finite"):
        cost_grid([[np.nan, 0.0]], (0, 0), (1, 0), robot_radius_m=RADIUS)
    with pytest.raises(ConfigError, match="robot_radius_m"):
        cost_grid([[1.0, 0.0]], (0, 0), (1, 0), robot_radius_m=0.0)
