import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.nav.memory import (
    MemoryConfig,
    MemoryState,
    goal_bearing,
    goal_odom,
    points_in_robot,
    target_in_robot,
    update_memory,
)
from tests.nav._helpers import ORIGIN, fmap, ob, remembered

WIDTH, EXCLUSION = 0.4, 0.3


def update(state, frame_map, pose, target=None, config=None):
    return update_memory(state, frame_map, target, pose, robot_width_m=WIDTH,
                         target_exclusion_m=EXCLUSION, config=config or MemoryConfig())


def test_memory_is_one_point_per_cell_and_forgotten_after_travel():
    cfg = MemoryConfig(travel_m=1.0)
    fm = fmap(ob(0.3, -0.3, 0.7), n=256)           # 256 columns over 0.6 m: several per cell
    st = update(MemoryState(), fm, ORIGIN, config=cfg)
    cells = np.floor(st.xy / cfg.cell_m).astype(int)
    assert len(st.xy) > 10 and len(np.unique(cells, axis=0)) == len(st.xy)
    n0 = len(st.xy)
    # turning in place by 90 deg is 0.2 m * pi/2 = 0.31 m of "motion": remembered
    for k in range(1, 10):
        st = update(st, fmap(), (0.0, 0.0, k * np.pi / 18), config=cfg)
    assert len(st.xy) == n0 and st.travel_m == pytest.approx(0.2 * np.pi / 2)
    # then 0.8 m of travel: 1.11 m > travel_m, forgotten
    st = update(st, fmap(), (0.0, 0.8, np.pi / 2), config=cfg)
    assert len(st.xy) == 0


def test_memory_forgets_by_frames_and_range():
    fm = fmap(ob(0.3, -0.3, 0.7))
    st = update(MemoryState(), fm, ORIGIN, config=MemoryConfig(frames=3))
    assert len(st.xy) > 0 and np.all(st.age == 0)
    for _ in range(2):
        st = update(st, None, ORIGIN, config=MemoryConfig(frames=3))
    assert len(st.xy) > 0 and np.all(st.age == 2)
    assert len(update(st, None, ORIGIN, config=MemoryConfig(frames=3)).xy) == 0
    # 1 m on, the points 0.7 m ahead of the start are 0.3 m behind: within 0.5 m, beyond 0.25 m
    st = update(MemoryState(), fm, ORIGIN)
    assert len(update(st, None, (1.0, 0.0, 0.0), config=MemoryConfig(range_m=0.5)).xy) == len(st.xy)
    assert len(update(st, None, (1.0, 0.0, 0.0), config=MemoryConfig(
        range_m=0.25, map_range_m=0.25)).xy) == 0


def test_a_point_left_behind_leaves_the_checks_and_stays_on_the_map():
    cfg = MemoryConfig(range_m=0.5, map_range_m=1.5)
    st = update(MemoryState(), fmap(ob(0.3, -0.3, 0.7)), ORIGIN, config=cfg)
    n = len(st.xy)
    assert n > 0 and len(points_in_robot(st, ORIGIN)[0]) == n
    st = update(st, None, (1.3, 0.0, 0.0), config=cfg)       # 0.6-0.7 m behind
    assert len(st.xy) == n and len(points_in_robot(st, (1.3, 0.0, 0.0))[0]) == 0
    st = update(st, None, (0.7, 0.0, 0.0), config=cfg)       # back beside them: still out
    assert len(st.xy) == n and len(points_in_robot(st, (0.7, 0.0, 0.0))[0]) == 0
    assert len(update(st, None, (2.4, 0.0, 0.0), config=cfg).xy) == 0     # 1.7 m: forgotten


def test_only_returns_seen_within_reach_are_remembered():
    fm = fmap(ob(0.3, -0.3, 0.7))
    assert len(update(MemoryState(), fm, ORIGIN, config=MemoryConfig(seen_within_m=0.8)).xy) > 0
    assert len(update(MemoryState(), fm, ORIGIN, config=MemoryConfig(seen_within_m=0.6)).xy) == 0


def test_a_planners_goal_is_the_target_else_ahead_along_the_start_heading():
    st = update(MemoryState(), fmap(), (1.0, 0.0, np.pi / 2))
    assert goal_odom(st, (2.0, 1.0, 0.0), 3.0) == pytest.approx((2.0, 4.0))   # start heading
    st = update(st, fmap(), (1.0, 0.0, np.pi / 2), target=(2.0, 0.0))
    assert goal_odom(st, (2.0, 1.0, 0.0), 3.0) == pytest.approx((1.0, 2.0))   # the target


def test_returns_at_the_target_are_not_remembered():
    fm = fmap(ob(0.08, -0.08, 0.62))                 # the marker post, 0.62 m ahead
    assert len(update(MemoryState(), fm, ORIGIN).xy) > 0
    assert len(update(MemoryState(), fm, ORIGIN, target=(0.7, 0.0)).xy) == 0


def test_target_remembered_through_odometry():
    st = update(MemoryState(), fmap(), ORIGIN, target=(2.0, 0.0))
    assert st.target_odom == pytest.approx((2.0, 0.0))
    # turned left by 90 deg at (1, 0): the target (2, 0) in W is 1 m to the robot's right
    st = update(st, fmap(), (1.0, 0.0, np.pi / 2))
    assert target_in_robot(st, (1.0, 0.0, np.pi / 2)) == pytest.approx((0.0, -1.0), abs=1e-12)
    assert target_in_robot(MemoryState(), ORIGIN) is None


def test_goal_bearing_is_the_target_else_the_start_heading():
    st = update(MemoryState(), fmap(), (0.0, 0.0, 0.3))
    assert st.heading_odom == pytest.approx(0.3)
    st = update(st, fmap(), (0.0, 0.0, 1.0))
    assert st.heading_odom == pytest.approx(0.3)             # the first frame's heading
    assert goal_bearing(st, None, (0.0, 0.0, 1.0)) == pytest.approx((-0.7, np.inf))
    # wrapped: the start heading seen from the opposite direction plus a little
    assert goal_bearing(st, None, (0.0, 0.0, 0.3 + np.pi + 0.1))[0] == pytest.approx(np.pi - 0.1)
    assert goal_bearing(st, (1.0, 1.0), (0.0, 0.0, 1.0)) == pytest.approx((np.pi / 4, 2 ** 0.5))


def test_points_in_robot_and_the_unseen_ones():
    st = update(remembered(np.array([[1.0, 0.0], [0.0, 1.0]])), fmap(), ORIGIN)
    pts, unseen = points_in_robot(st, (0.0, 0.0, np.pi / 2))
    # facing +y: (1, 0) is 1 m to the right, (0, 1) 1 m ahead
    assert pts[:2] == pytest.approx(np.array([[0.0, -1.0], [1.0, 0.0]]), abs=1e-12)
    assert st.view_rad == pytest.approx((-0.45, 0.45))
    assert unseen[:2].tolist() == [True, False]


def test_refusals():
    with pytest.raises(ConfigError, match="odom_pose"):
        update(MemoryState(), fmap(), (0.0, 0.0))
    with pytest.raises(ConfigError, match="target_robot"):
        update(MemoryState(), fmap(), ORIGIN, target=(1.0, np.nan))


def test_first_point_per_cell_is_that_of_unique_rows():
    from lasercal.nav.memory import _first_per_cell

    rng = np.random.default_rng(1)
    for n in (1, 2, 7, 300):
        for extreme in (0, -2**63, 2**31, -2**31 + 1):  # beyond the packing: the slow path
            cell = rng.integers(-4, 4, (n, 2))
            cell[-1, 0] = extreme or cell[-1, 0]
            _, expected = np.unique(cell, axis=0, return_index=True)
            np.testing.assert_array_equal(_first_per_cell(cell), np.sort(expected))
