from dataclasses import replace

import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.nav.detour import (
    DetourConfig,
    DetourState,
    detour,
    end_detour,
    footprint_blocked,
    side_guard,
    way_is_free,
)
from lasercal.nav.memory import MemoryConfig, MemoryState
from lasercal.nav.policy import PolicyConfig, PolicyState, decide, wheel_command
from lasercal.nav.table1 import Decision, NavDecision
from tests.nav._helpers import (
    ORIGIN,
    WIDTH,
    fmap,
    ob,
    remembering,
    scan_with_obstacle,
    table1,
    wall_memory,
)

STEP = DetourConfig().heading_step_rad


def test_detour_commits_to_a_side_while_table1_flips():
    d, st = decide(fmap(ob(0.25, -0.15, 0.6)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and "Table 1's side" in d.reason
    assert st.detour.side == "right"
    # Table 1 alone now says left (d_l 0.15 < d_r 0.25), frame after frame: the detour stays right
    for _ in range(5):
        d, st = decide(fmap(ob(0.15, -0.25, 0.6)), None, st, odom_pose=ORIGIN)
        assert table1([ob(0.15, -0.25, 0.6)]).kind is Decision.TURN_LEFT
        assert d.kind is Decision.TURN_RIGHT and "committed to the right" in d.reason
        assert (d.d_l_bar, d.d_r_bar) == pytest.approx((0.15, 0.25))   # Table 1's quantities
    assert st.detour.side == "right"


def test_detour_steers_to_the_nearest_free_heading():
    # A 0.2 m front at 0.6 m: going right, its right end (0.6, -0.1) must lie 0.25 m left of
    # the heading line, 0.6 sin(a) - 0.1 cos(a) >= 0.25, a >= 33.5 deg: -35 deg on the 5 deg grid
    d, st = decide(fmap(ob(0.1, -0.1, 0.6)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and "heading -35 deg" in d.reason
    assert st.detour.heading == pytest.approx(-7 * STEP)
    # turned to within the tolerance: keep heading, steering with eq 22's heading term
    d, st = decide(fmap(), None, st, odom_pose=(0.0, 0.0, -0.55))
    assert d.kind is Decision.KEEP_HEADING and "detour right" in d.reason
    assert d.heading_error == pytest.approx(-7 * STEP + 0.55)


def test_detour_alone_on_the_same_front():
    # the same front as points: detour() without decide gives the same -35 deg heading
    y = np.linspace(-0.1, 0.1, 9)
    pts = np.column_stack([np.full_like(y, 0.6), y])
    raw = table1([ob(0.1, -0.1, 0.6)])
    d, st = detour(raw, DetourState(), bearing=0.0, odom_pose=np.zeros(3), pts=pts,
                   robot_width_m=WIDTH)
    assert d.kind is Decision.TURN_RIGHT and d.detour == "right" and d.forward_scale == 1.0
    assert st.side == "right" and st.heading == pytest.approx(-7 * STEP)
    assert st.trigger_from == (0.0, 0.0) and st.frames == 1
    # a coarser search lands on its grid: 3 steps of 0.2 rad (34 deg)
    _, coarse = detour(raw, DetourState(), bearing=0.0, odom_pose=np.zeros(3), pts=pts,
                       robot_width_m=WIDTH, config=DetourConfig(heading_step_rad=0.2))
    assert coarse.heading == pytest.approx(-0.6)


def test_every_decision_of_a_detour_carries_its_side():
    # the turn, then the steering with eq 22's heading term: one detour, one side
    d, st = decide(fmap(ob(0.1, -0.1, 0.6)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and d.detour == "right"
    d, st = decide(fmap(), None, st, odom_pose=(0.0, 0.0, -0.55))
    assert d.kind is Decision.KEEP_HEADING and d.detour == "right"
    assert d.as_dict()["detour"] == "right"
    # no detour: no side
    d, _ = decide(fmap(), None, PolicyState(), odom_pose=ORIGIN)
    assert d.detour is None


def test_goal_and_map_override_table1s_side():
    # Table 1 ties (d_l = d_r = 0.2): right. But a remembered block to the right (out of view)
    # pushes the right detour heading far out, while the left one is +45 deg: go left.
    st = remembering(wall_memory(-0.7, -0.3, 0.3, 0.9))
    d, st = decide(fmap(ob(0.2, -0.2, 0.6)), None, st, odom_pose=ORIGIN)
    assert table1([ob(0.2, -0.2, 0.6)]).kind is Decision.TURN_RIGHT
    assert d.kind is Decision.TURN_LEFT and "the goal and the map prefer it" in d.reason
    assert "heading +45 deg" in d.reason and st.detour.side == "left"
    # without the remembered block Table 1's side stands
    d, st = decide(fmap(ob(0.2, -0.2, 0.6)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and st.detour.side == "right"


def test_committed_side_flips_when_blocked():
    # committed to the left, but remembered points fill the whole left half-plane nearby
    st = remembering(wall_memory(0.3, 1.0, -0.8, 0.8), side="left", trigger_from=(0.0, 0.0))
    d, st = decide(fmap(ob(0.1, -0.1, 0.6)), None, st, odom_pose=ORIGIN)
    assert "committed side left blocked: flip" in d.reason
    assert st.detour.side == "right" and st.detour.flips == 1


def test_never_steer_toward_a_remembered_point_beside():
    # a point 0.30 m to the left, beside the robot (out of view): the way to the target ahead
    # is free, but eq 22 would curve the robot toward the point, so it steers away instead
    st = remembering(np.array([[0.05, 0.30]]), heading_odom=0.0)
    d, _ = decide(fmap(), (3.0, 0.1), st, odom_pose=ORIGIN)
    assert d.kind is Decision.KEEP_HEADING and "beside on the left" in d.reason
    assert d.heading_error == pytest.approx(-DetourConfig().side_steer_rad)
    cmd = wheel_command(d)
    assert cmd.omega_l > cmd.omega_r > 0                   # curving right, away from it
    # the same point on the other side does not stop the robot going to the target
    d, _ = decide(fmap(), (3.0, 0.1), remembering(np.array([[0.05, -0.30]])), odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET


def test_side_guard_alone():
    go = NavDecision(Decision.GO_TO_TARGET, "go", goal_robot=(3.0, 0.1), d_s=0.3)
    left, right = np.array([[0.05, 0.30]]), np.array([[0.05, -0.30]])
    away = side_guard(go, left, robot_width_m=WIDTH)
    assert away.kind is Decision.KEEP_HEADING and away.heading_error == pytest.approx(-0.15)
    assert side_guard(go, right, robot_width_m=WIDTH) is go            # steering away already
    both = side_guard(go, np.concatenate([left, right]), robot_width_m=WIDTH)
    assert both.heading_error == 0.0 and "both sides" in both.reason
    # a turn toward the point is made in place; beyond side_reach_m the point is not beside
    turn = side_guard(NavDecision(Decision.TURN_LEFT, "turn"), left, robot_width_m=WIDTH)
    assert turn.kind is Decision.TURN_LEFT and turn.forward_scale == 0.0
    far = side_guard(go, left, robot_width_m=WIDTH, config=DetourConfig(side_reach_m=0.01))
    assert far is go


def test_turn_in_place_when_a_point_is_close_ahead():
    d, _ = decide(fmap(ob(0.3, -0.1, 0.25)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT) and d.forward_scale == 0.0
    assert "in place" in d.reason


def test_footprint_check_straight_ahead():
    # half-width 0.2 + 0.02 m, 0.3 m long
    assert footprint_blocked(np.array([[0.2, 0.21]]), robot_width_m=WIDTH)
    assert not footprint_blocked(np.array([[0.2, 0.23]]), robot_width_m=WIDTH)
    assert not footprint_blocked(np.array([[0.35, 0.0]]), robot_width_m=WIDTH)
    assert not footprint_blocked(np.zeros((0, 2)), robot_width_m=WIDTH)


def test_schmitt_trigger_on_the_corridor_edge():
    # a point 0.235 m beside the line to the target, 0.5 m ahead: inside the full clearance
    # (0.25 m) but not inside the clearance less the slack (0.22 m)
    base = remembering(np.array([[0.5, 0.235]]), heading_odom=0.0)
    d, st = decide(fmap(), (3.0, 0.0), base, odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET and st.detour.side is None   # free travel goes on
    d, st = decide(fmap(), (3.0, 0.0), replace(base, detour=DetourState(side="right")),
                   odom_pose=ORIGIN)
    assert "detour right" in d.reason and st.detour.side == "right"    # a detour does not end
    # the same with way_is_free alone
    pts = np.array([[0.5, 0.235]])
    assert way_is_free(DetourState(), pts, 0.0, 3.0, robot_width_m=WIDTH)
    assert not way_is_free(DetourState(side="right"), pts, 0.0, 3.0, robot_width_m=WIDTH)
    assert way_is_free(DetourState(side="right"), pts, 0.0, 0.4, robot_width_m=WIDTH)  # short


def test_clearing_hold_then_fresh_choice_for_the_next_obstacle():
    cfg = PolicyConfig(detour=DetourConfig(clear_hold_m=0.3))
    _, st = decide(fmap(ob(0.1, -0.35, 0.6)), None, PolicyState(), odom_pose=ORIGIN,
                   config=cfg)
    assert st.detour.side == "left"
    # the front is clear and nothing is remembered in the way: the detour ends, heading kept
    st = replace(st, memory=replace(st.memory, xy=np.zeros((0, 2)), near=None,
                                    age=np.zeros(0, np.int_), seen_travel_m=np.zeros(0)))
    d, st = decide(fmap(), (3.0, -1.0), st, odom_pose=ORIGIN, config=cfg)
    assert d.kind is Decision.KEEP_HEADING and "clearing" in d.reason and st.detour.side is None
    d, st = decide(fmap(), None, st, odom_pose=(0.35, 0.0, 0.0), config=cfg)
    assert d.kind is Decision.GO_TO_TARGET
    # 0.7 m on, beyond commit_travel_m: the next obstacle gets Table 1's own choice
    d, st = decide(fmap(ob(0.35, -0.1, 0.6)), None, st, odom_pose=(0.7, 0, 0), config=cfg)
    assert d.kind is Decision.TURN_RIGHT and "Table 1's side" in d.reason


def test_end_detour_keeps_the_side():
    st = end_detour(DetourState(side="left", frames=4, heading=0.5, flips=1), np.array(ORIGIN),
                    clear=True)
    assert st == DetourState(last_side="left", clear_from=(0.0, 0.0))
    assert end_detour(DetourState(frames=3), np.array(ORIGIN), clear=True) == DetourState()


def test_remembered_obstacle_blocks_the_turn_back_to_the_target():
    cfg = PolicyConfig(memory=MemoryConfig(stride=1), detour=DetourConfig(clear_hold_m=0.0))
    # an obstacle 0.7 m ahead just left of the 0.25 m corridor: seen, remembered, not in front
    fm = scan_with_obstacle(0.32, 0.26, 0.7)
    assert fm.scan_obstacle.sum() >= 3
    d, st = decide(fm, None, PolicyState(), odom_pose=ORIGIN, config=cfg)
    assert d.kind is Decision.KEEP_HEADING
    # it is now out of view; the line to the target on the left passes 0.22 m from it, inside
    # the 0.25 m clearance: the robot goes round it rather than turning onto it
    d, st = decide(fmap(), (1.0, 0.6), st, odom_pose=(0.1, 0.0, 0.0), config=cfg)
    assert d.kind is not Decision.GO_TO_TARGET and "remembered obstacle toward the goal" in \
        d.reason
    assert st.detour.side in ("left", "right")
    # without the memory the same frame would turn toward the target
    d, _ = decide(fmap(), (1.0, 0.6), PolicyState(memory=MemoryState()),
                  odom_pose=(0.1, 0.0, 0.0), config=cfg)
    assert d.kind is Decision.GO_TO_TARGET


def test_refusals():
    with pytest.raises(ConfigError, match="heading_step_rad"):
        DetourConfig(heading_step_rad=1.0)
    with pytest.raises(ConfigError, match="clear_hold_m"):
        DetourConfig(clear_hold_m=-0.1)
