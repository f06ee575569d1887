from dataclasses import replace

import numpy as np
import pytest

from lasercal.nav.policy import (
    Decision,
    PolicyConfig,
    PolicyState,
    decide,
    table1,
    wheel_command,
)
from lasercal.sensing.localmap import FrameMap, Obstacle

ORIGIN = (0.0, 0.0, 0.0)


def ob(left, right, near, *, left_cut=False, right_cut=False):
    return Obstacle(left_m=left, right_m=right, near_m=near, width_m=left - right,
                    left_cut=left_cut, right_cut=right_cut, n_points=20)


def fmap(*obstacles, hit=None, n=64):
    """A FrameMap with a full floor return (or the given hit mask) and these obstacles.

    Each obstacle is a flat front at ``near_m`` from ``right_m`` to ``left_m``; the scan columns
    that look at it return it (not floor), as in a real frame.
    """
    bearing = np.linspace(0.45, -0.45, n)  # left to right, like image columns
    hit = np.ones(n, bool) if hit is None else np.asarray(hit)
    rng = np.where(hit, 2.0, np.inf)
    floor = hit.copy()
    for o in obstacles:
        on = hit & (o.near_m * np.tan(bearing) <= o.left_m) & (o.near_m * np.tan(bearing)
                                                                >= o.right_m)
        rng = np.where(on, o.near_m / np.cos(bearing), rng)
        floor &= ~on
    return FrameMap(obstacles=tuple(obstacles), free_range_m=2.17, scan_bearing_rad=bearing,
                    scan_range_m=rng, scan_hit=hit, scan_floor=floor,
                    points_robot=np.zeros((0, 3)), point_floor=np.zeros(0, bool),
                    scan_index=np.arange(n))


def test_nothing_within_safe_distance_keeps_heading_or_goes_to_target():
    far = ob(0.3, -0.3, 1.2)                                # beyond the 0.8 m safe distance
    assert table1([far]).kind is Decision.KEEP_HEADING
    d, _ = decide(fmap(far), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.KEEP_HEADING
    d, _ = decide(fmap(far), (3.0, 0.5), PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET
    assert d.goal_robot == pytest.approx((3.0, 0.5)) and d.d_s == 0.3


def test_turn_toward_the_shorter_detour():
    # d_l = 0.35 to clear on the left, d_r = 0.1 on the right: d_l >= d_r turns right
    d = table1([ob(0.35, -0.1, 0.6)])
    assert d.kind is Decision.TURN_RIGHT
    assert (d.d_l_bar, d.d_r_bar) == pytest.approx((0.35, 0.1))
    d = table1([ob(0.1, -0.35, 0.6)])
    assert d.kind is Decision.TURN_LEFT
    assert table1([ob(0.2, -0.2, 0.6)]).kind is Decision.TURN_RIGHT   # tie: d_l >= d_r


def test_obstacle_beside_the_corridor_does_not_trigger_avoidance():
    assert table1([ob(0.9, 0.5, 0.4)]).kind is Decision.KEEP_HEADING


def test_pass_gap_via_virtual_target_at_the_midpoint():
    # the left obstacle reaches into the corridor (0.2 < 0.25 m); the gap is 0.55 m wide
    left, right = ob(0.9, 0.2, 0.6), ob(-0.35, -0.9, 0.7)
    d = table1([right, left])
    assert d.kind is Decision.PASS_GAP
    assert d.d_p == pytest.approx(0.55)
    assert d.d_m == pytest.approx(0.075)
    assert d.goal_robot == pytest.approx((0.7 + 0.4, -0.075))
    assert d.sides == ((0.9, 0.2), (-0.35, -0.9))
    cmd = wheel_command(d)
    assert cmd.omega_l > cmd.omega_r > 0                     # eq 22 toward y = -0.075
    # both obstacles beside the corridor: nothing is in front, the robot keeps its heading
    assert table1([ob(0.9, 0.35, 0.6), ob(-0.3, -0.9, 0.7)]).kind is Decision.KEEP_HEADING


def test_gap_too_narrow_or_midpoint_outside_turns_instead():
    narrow = table1([ob(0.6, 0.15, 0.6), ob(-0.15, -0.5, 0.6)])   # 0.30 m < 0.40 m width
    assert narrow.kind is Decision.TURN_RIGHT
    # A 0.55 m gap whose midpoint (0.225 m right) is farther than d_l = 0.15: go round the left.
    d = table1([ob(0.15, 0.05, 0.6), ob(-0.5, -1.0, 0.6)])
    assert d.kind is Decision.TURN_LEFT
    assert np.isnan(d.d_m)  # no gap was taken


def test_cut_side_is_flagged():
    d = table1([ob(0.45, -0.1, 0.6, left_cut=True)])
    assert d.any_cut
    assert not table1([ob(0.45, -0.1, 0.6)]).any_cut


def test_detour_commits_to_a_side_while_table1_flips():
    d, st = decide(fmap(ob(0.25, -0.15, 0.6)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and "Table 1's side" in d.reason
    assert st.turn == "right"
    # Table 1 alone now says left (d_l 0.15 < d_r 0.25), frame after frame: the detour stays right
    for _ in range(5):
        d, st = decide(fmap(ob(0.15, -0.25, 0.6)), None, st, odom_pose=ORIGIN)
        assert table1([ob(0.15, -0.25, 0.6)]).kind is Decision.TURN_LEFT
        assert d.kind is Decision.TURN_RIGHT and "committed to the right" in d.reason
        assert (d.d_l_bar, d.d_r_bar) == pytest.approx((0.15, 0.25))   # Table 1's quantities
    assert st.turn == "right"


def test_detour_steers_to_the_nearest_free_heading():
    # A 0.2 m front at 0.6 m: going right, its right end (0.6, -0.1) must lie 0.25 m left of
    # the heading line, 0.6 sin(a) - 0.1 cos(a) >= 0.25, a >= 33.5 deg: -35 deg on the 5 deg grid
    step = PolicyConfig().heading_step_rad
    d, st = decide(fmap(ob(0.1, -0.1, 0.6)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and "heading -35 deg" in d.reason
    assert st.detour_heading == pytest.approx(-7 * step)
    # turned to within the tolerance: keep heading, steering with eq 22's heading term
    d, st = decide(fmap(), None, st, odom_pose=(0.0, 0.0, -0.55))
    assert d.kind is Decision.KEEP_HEADING and "detour right" in d.reason
    assert d.heading_error == pytest.approx(-7 * step + 0.55)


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


def wall_memory(y0, y1, x0, x1, step=0.03):
    """Remembered points filling a rectangle, odometry frame."""
    xs, ys = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.column_stack([xs.ravel(), ys.ravel()])


def remembering(mem, **kw):
    return PolicyState(memory_xy=mem, memory_age=np.zeros(len(mem), np.int_),
                       memory_travel=np.zeros(len(mem)), **kw)


def test_goal_and_map_override_table1s_side():
    # Table 1 ties (d_l = d_r = 0.2): right. But a remembered block to the right (out of view)
    # pushes the right detour heading far out, while the left one is +45 deg: go left.
    st = remembering(wall_memory(-0.7, -0.3, 0.3, 0.9))
    d, st = decide(fmap(ob(0.2, -0.2, 0.6)), None, st, odom_pose=ORIGIN)
    assert table1([ob(0.2, -0.2, 0.6)]).kind is Decision.TURN_RIGHT
    assert d.kind is Decision.TURN_LEFT and "the goal and the map prefer it" in d.reason
    assert "heading +45 deg" in d.reason and st.turn == "left"
    # without the remembered block Table 1's side stands
    d, st = decide(fmap(ob(0.2, -0.2, 0.6)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and st.turn == "right"


def test_committed_side_flips_when_blocked():
    # committed to the left, but remembered points fill the whole left half-plane nearby
    st = remembering(wall_memory(0.3, 1.0, -0.8, 0.8), turn="left", trigger_from=(0.0, 0.0))
    d, st = decide(fmap(ob(0.1, -0.1, 0.6)), None, st, odom_pose=ORIGIN)
    assert "committed side left blocked: flip" in d.reason
    assert st.turn == "right" and st.flips == 1


def test_never_steer_toward_a_remembered_point_beside():
    # a point 0.30 m to the left, beside the robot (out of view): the way to the target ahead
    # is free, but eq 22 would curve the robot toward the point, so it steers away instead
    st = remembering(np.array([[0.05, 0.30]]), heading_odom=0.0)
    d, _ = decide(fmap(), (3.0, 0.1), st, odom_pose=ORIGIN)
    assert d.kind is Decision.KEEP_HEADING and "beside on the left" in d.reason
    assert d.heading_error == pytest.approx(-PolicyConfig().side_steer_rad)
    cmd = wheel_command(d)
    assert cmd.omega_l > cmd.omega_r > 0                   # curving right, away from it
    # the same point on the other side does not stop the robot going to the target
    d, _ = decide(fmap(), (3.0, 0.1), remembering(np.array([[0.05, -0.30]])), odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET


def test_turn_in_place_when_a_point_is_close_ahead():
    d, _ = decide(fmap(ob(0.3, -0.1, 0.25)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind in (Decision.TURN_LEFT, Decision.TURN_RIGHT) and d.forward_scale == 0.0
    assert "in place" in d.reason


def test_schmitt_trigger_on_the_corridor_edge():
    # a point 0.235 m beside the line to the target, 0.5 m ahead: inside the full clearance
    # (0.25 m) but not inside the clearance less the slack (0.22 m)
    base = remembering(np.array([[0.5, 0.235]]), heading_odom=0.0)
    d, st = decide(fmap(), (3.0, 0.0), base, odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET and st.turn is None      # free travel goes on
    d, st = decide(fmap(), (3.0, 0.0), replace(base, turn="right"), odom_pose=ORIGIN)
    assert "detour right" in d.reason and st.turn == "right"       # a detour does not end


def test_clearing_hold_then_fresh_choice_for_the_next_obstacle():
    cfg = PolicyConfig(clear_hold_m=0.3)
    _, st = decide(fmap(ob(0.1, -0.35, 0.6)), None, PolicyState(), odom_pose=ORIGIN,
                   config=cfg)
    assert st.turn == "left"
    # the front is clear and nothing is remembered in the way: the detour ends, heading kept
    st = replace(st, memory_xy=np.zeros((0, 2)), memory_age=np.zeros(0, np.int_),
                 memory_travel=np.zeros(0))
    d, st = decide(fmap(), (3.0, -1.0), st, odom_pose=ORIGIN, config=cfg)
    assert d.kind is Decision.KEEP_HEADING and "clearing" in d.reason and st.turn is None
    d, st = decide(fmap(), None, st, odom_pose=(0.35, 0.0, 0.0), config=cfg)
    assert d.kind is Decision.GO_TO_TARGET
    # 0.7 m on, beyond commit_travel_m: the next obstacle gets Table 1's own choice
    d, st = decide(fmap(ob(0.35, -0.1, 0.6)), None, st, odom_pose=(0.7, 0, 0), config=cfg)
    assert d.kind is Decision.TURN_RIGHT and "Table 1's side" in d.reason


def test_memory_is_one_point_per_cell_and_forgotten_after_travel():
    cfg = PolicyConfig(memory_travel_m=1.0)
    fm = fmap(ob(0.3, -0.3, 0.7), n=256)           # 256 columns over 0.6 m: several per cell
    _, st = decide(fm, None, PolicyState(), odom_pose=ORIGIN, config=cfg)
    cells = np.floor(st.memory_xy / cfg.memory_cell_m).astype(int)
    assert len(st.memory_xy) > 10 and len(np.unique(cells, axis=0)) == len(st.memory_xy)
    n0 = len(st.memory_xy)
    # turning in place by 90 deg is 0.2 m * pi/2 = 0.31 m of "motion": remembered
    for k in range(1, 10):
        _, st = decide(fmap(), None, st, odom_pose=(0.0, 0.0, k * np.pi / 18), config=cfg)
    assert len(st.memory_xy) == n0 and st.travel_m == pytest.approx(0.2 * np.pi / 2)
    # then 0.8 m of travel: 1.11 m > memory_travel_m, forgotten
    _, st = decide(fmap(), None, st, odom_pose=(0.0, 0.8, np.pi / 2), config=cfg)
    assert len(st.memory_xy) == 0


def test_target_remembered_through_odometry():
    _, st = decide(fmap(), (2.0, 0.0), PolicyState(), odom_pose=ORIGIN)
    # turned left by 90 deg at (1, 0): the target (2, 0) in W is 1 m to the robot's right
    d, st = decide(fmap(), None, st, odom_pose=(1.0, 0.0, np.pi / 2))
    assert d.kind is Decision.GO_TO_TARGET
    assert d.goal_robot == pytest.approx((0.0, -1.0), abs=1e-12)


def test_arrived_stops_and_stays():
    d, st = decide(fmap(), (0.33, 0.0), PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.ARRIVED
    assert wheel_command(d).omega_l == wheel_command(d).omega_r == 0.0
    d, _ = decide(fmap(), None, st, odom_pose=ORIGIN)
    assert d.kind is Decision.ARRIVED


def test_target_post_is_not_an_obstacle():
    d, _ = decide(fmap(ob(0.08, -0.08, 0.62)), (0.7, 0.0), PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET


def test_missing_stripe_slows_then_stops_then_turns_in_place():
    cfg = PolicyConfig(blind_slow_frames=2, blind_stop_frames=4)
    st, kinds, scales = PolicyState(), [], []
    for _ in range(6):
        d, st = decide(None, None, st, odom_pose=ORIGIN, config=cfg)
        kinds.append(d.kind)
        scales.append(d.forward_scale)
    assert kinds[:4] == [Decision.KEEP_HEADING] * 4
    assert scales == [0.3, 0.3, 0.0, 0.0, 0.0, 0.0]
    assert kinds[4] in (Decision.TURN_LEFT, Decision.TURN_RIGHT)
    slow = wheel_command(decide(None, None, PolicyState(), odom_pose=ORIGIN)[0])
    assert slow.omega_l == slow.omega_r == pytest.approx(6.0 * 0.3)
    spin = wheel_command(d)
    assert spin.omega_l == -spin.omega_r != 0.0


def test_no_return_in_the_corridor_is_danger_but_beside_it_is_not():
    n = 64
    hole = np.ones(n, bool)
    hole[28:36] = False                       # the middle columns, bearing within +-0.05 rad
    d, _ = decide(fmap(hit=hole, n=n), None, PolicyState(), odom_pose=ORIGIN)
    assert "no stripe" in d.reason and d.forward_scale < 1
    side = np.ones(n, bool)
    side[:10] = False                         # far left columns only
    d, _ = decide(fmap(hit=side, n=n), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.KEEP_HEADING and d.forward_scale == 1.0


def test_as_dict_is_json_able_and_refusals():
    import json

    d = table1([ob(0.35, -0.1, 0.6)])
    out = json.loads(json.dumps(d.as_dict()))
    assert out["decision"] == "turn_right" and out["d_p"] is None
    with pytest.raises(ValueError, match="odom_pose"):
        decide(fmap(), None, PolicyState(), odom_pose=(0.0, 0.0))
    with pytest.raises(ValueError, match="target_robot"):
        decide(fmap(), (1.0,), PolicyState(), odom_pose=ORIGIN)
    with pytest.raises(ValueError, match="robot_width_m"):
        PolicyConfig(robot_width_m=0.0)


def scan_with_obstacle(y_left, y_right, x, n=64):
    """A FrameMap whose scan columns between bearings of y_left..y_right at range x are hits."""
    fm = fmap(ob(y_left, y_right, x), n=n)
    b = fm.scan_bearing_rad
    on = (x * np.tan(b) <= y_left) & (x * np.tan(b) >= y_right)
    rng = np.where(on, x / np.cos(b), fm.scan_range_m)
    return FrameMap(obstacles=fm.obstacles, free_range_m=2.17, scan_bearing_rad=b,
                    scan_range_m=rng, scan_hit=fm.scan_hit, scan_floor=fm.scan_hit & ~on,
                    points_robot=np.zeros((0, 3)), point_floor=np.zeros(0, bool),
                    scan_index=np.arange(n))


def test_remembered_obstacle_blocks_the_turn_back_to_the_target():
    cfg = PolicyConfig(clear_hold_m=0.0, memory_stride=1)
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
    assert st.turn in ("left", "right")
    # without the memory the same frame would turn toward the target
    d, _ = decide(fmap(), (1.0, 0.6), PolicyState(), odom_pose=(0.1, 0.0, 0.0), config=cfg)
    assert d.kind is Decision.GO_TO_TARGET
