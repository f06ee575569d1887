import numpy as np
import pytest

from lasercal.localmap import FrameMap, Obstacle
from lasercal.nav.policy import (
    Decision,
    PolicyConfig,
    PolicyState,
    decide,
    table1,
    wheel_command,
)

ORIGIN = (0.0, 0.0, 0.0)


def ob(left, right, near, *, left_cut=False, right_cut=False):
    return Obstacle(left_m=left, right_m=right, near_m=near, width_m=left - right,
                    left_cut=left_cut, right_cut=right_cut, n_points=20)


def fmap(*obstacles, hit=None, n=64):
    """A FrameMap with a full floor return (or the given hit mask) and these obstacles."""
    bearing = np.linspace(0.45, -0.45, n)  # left to right, like image columns
    hit = np.ones(n, bool) if hit is None else np.asarray(hit)
    rng = np.where(hit, 2.0, np.inf)
    return FrameMap(obstacles=tuple(obstacles), free_range_m=2.17, scan_bearing_rad=bearing,
                    scan_range_m=rng, scan_hit=hit, scan_floor=hit.copy(),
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


def test_hysteresis_keeps_the_turn_direction():
    cfg = PolicyConfig(hysteresis_m=0.25)
    d, st = decide(fmap(ob(0.25, -0.15, 0.6)), None, PolicyState(), odom_pose=ORIGIN,
                   config=cfg)
    assert d.kind is Decision.TURN_RIGHT
    # raw choice flips (d_l 0.15 < d_r 0.25) but by less than the hysteresis: still right
    for _ in range(5):
        d, st = decide(fmap(ob(0.15, -0.25, 0.6)), None, st, odom_pose=ORIGIN, config=cfg)
        assert d.kind is Decision.TURN_RIGHT
        assert "hysteresis" in d.reason
    d, st = decide(fmap(ob(0.05, -0.6, 0.6)), None, st, odom_pose=ORIGIN, config=cfg)
    assert d.kind is Decision.TURN_LEFT                        # wins by 0.55 m > 0.25 m


def test_clearing_then_fresh_choice_for_the_next_obstacle():
    cfg = PolicyConfig(clear_hold_m=0.3)
    _, st = decide(fmap(ob(0.1, -0.35, 0.6)), None, PolicyState(), odom_pose=ORIGIN,
                   config=cfg)
    d, st = decide(fmap(), (3.0, -1.0), st, odom_pose=ORIGIN, config=cfg)
    assert d.kind is Decision.KEEP_HEADING and "clearing" in d.reason
    d, st = decide(fmap(), None, st, odom_pose=(0.35, 0.0, 0.0), config=cfg)
    assert d.kind is Decision.GO_TO_TARGET
    d, st = decide(fmap(ob(0.35, -0.1, 0.6)), None, st, odom_pose=(0.4, 0, 0), config=cfg)
    assert d.kind is Decision.TURN_RIGHT and "hysteresis" not in d.reason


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


def test_close_obstacle_turns_in_place():
    d, _ = decide(fmap(ob(0.3, -0.1, 0.25)), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.TURN_RIGHT and d.forward_scale == 0.0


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
    # it is now out of view; the segment toward the target on the left passes 0.22 m from it,
    # less than half the width plus the 0.08 m guard margin; straight ahead passes 0.30 m away
    d, st = decide(fmap(), (1.0, 0.6), st, odom_pose=(0.1, 0.0, 0.0), config=cfg)
    assert d.kind is Decision.KEEP_HEADING and "remembered" in d.reason
    # without the memory the same frame would turn toward the target
    d, _ = decide(fmap(), (1.0, 0.6), PolicyState(), odom_pose=(0.1, 0.0, 0.0), config=cfg)
    assert d.kind is Decision.GO_TO_TARGET
