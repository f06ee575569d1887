import numpy as np
import pytest

import lasercal
from lasercal.errors import ConfigError
from lasercal.nav.detour import DetourConfig
from lasercal.nav.memory import MemoryConfig
from lasercal.nav.policy import (
    BlindConfig,
    Decision,
    PolicyConfig,
    PolicyState,
    decide,
    wheel_command,
)
from lasercal.nav.table1 import Table1Config
from tests.nav._helpers import ORIGIN, fmap, ob


def test_nothing_within_safe_distance_keeps_heading_or_goes_to_target():
    far = ob(0.3, -0.3, 1.2)                                # beyond the 0.8 m safe distance
    d, _ = decide(fmap(far), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.KEEP_HEADING
    d, _ = decide(fmap(far), (3.0, 0.5), PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET
    assert d.goal_robot == pytest.approx((3.0, 0.5)) and d.d_s == 0.3
    # Table 1's config reaches it through the policy's: with a 1.5 m safe distance it is in
    # front, and a detour starts on Table 1's side
    cfg = PolicyConfig(table1=Table1Config(safe_distance_m=1.5))
    d, _ = decide(fmap(far), (3.0, 0.5), PolicyState(), odom_pose=ORIGIN, config=cfg)
    assert d.detour == "right" and "Table 1's side" in d.reason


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
    cfg = PolicyConfig(blind=BlindConfig(slow_frames=2, stop_frames=4))
    st, kinds, scales = PolicyState(), [], []
    for _ in range(6):
        d, st = decide(None, None, st, odom_pose=ORIGIN, config=cfg)
        kinds.append(d.kind)
        scales.append(d.forward_scale)
    assert kinds[:4] == [Decision.KEEP_HEADING] * 4
    assert scales == [0.3, 0.3, 0.0, 0.0, 0.0, 0.0]
    assert kinds[4] in (Decision.TURN_LEFT, Decision.TURN_RIGHT)
    assert st.blind_frames == 6 and st.detour.side is not None
    slow = wheel_command(decide(None, None, PolicyState(), odom_pose=ORIGIN)[0])
    assert slow.omega_l == slow.omega_r == pytest.approx(6.0 * 0.3)
    spin = wheel_command(d)
    assert spin.omega_l == -spin.omega_r != 0.0
    # the stripe is back: the count starts over
    _, st = decide(fmap(), None, st, odom_pose=ORIGIN, config=cfg)
    assert st.blind_frames == 0


def test_no_return_in_the_corridor_is_danger_but_beside_it_is_not():
    n = 64
    hole = np.ones(n, bool)
    hole[28:36] = False                       # the middle columns, bearing within +-0.05 rad
    d, _ = decide(fmap(hit=hole, n=n), None, PolicyState(), odom_pose=ORIGIN)
    assert d.forward_scale < 1
    # the reason says where the stripe is missing, not that there is none (56 columns return)
    assert d.reason.startswith("no stripe in the corridor ahead (8 of its 12 scan columns dark)")
    assert decide(None, None, PolicyState(), odom_pose=ORIGIN)[0].reason.startswith(
        "no stripe detected:")
    side = np.ones(n, bool)
    side[:10] = False                         # far left columns only
    d, _ = decide(fmap(hit=side, n=n), None, PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.KEEP_HEADING and d.forward_scale == 1.0


def test_no_return_toward_the_target_is_its_marker():
    n = 64
    hole = np.ones(n, bool)
    hole[28:36] = False                       # the middle columns: the dark marker 2 m ahead
    d, _ = decide(fmap(hit=hole, n=n), (2.0, 0.0), PolicyState(), odom_pose=ORIGIN)
    assert d.kind is Decision.GO_TO_TARGET
    narrow = PolicyConfig(blind=BlindConfig(target_shadow_m=0.01))
    d, _ = decide(fmap(hit=hole, n=n), (2.0, 0.0), PolicyState(), odom_pose=ORIGIN,
                  config=narrow)
    assert "no stripe" in d.reason


def test_config_is_the_parts_configs():
    cfg = PolicyConfig()
    assert cfg.table1 == Table1Config() and cfg.memory == MemoryConfig()
    assert cfg.detour == DetourConfig() and cfg.blind == BlindConfig()
    assert lasercal.PolicyConfig is PolicyConfig and lasercal.decide is decide


def test_refusals():
    with pytest.raises(ConfigError, match="odom_pose"):
        decide(fmap(), None, PolicyState(), odom_pose=(0.0, 0.0))
    with pytest.raises(ConfigError, match="target_robot"):
        decide(fmap(), (1.0,), PolicyState(), odom_pose=ORIGIN)
    with pytest.raises(ConfigError, match="robot_width_m"):
        PolicyConfig(robot_width_m=0.0)
    with pytest.raises(ConfigError, match="d_s"):
        PolicyConfig(d_s=-0.1)
    with pytest.raises(ConfigError, match="speed_scale"):
        BlindConfig(speed_scale=1.5)
