import json

import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.nav.policy import wheel_command
from lasercal.nav.table1 import Decision, Table1Config, table1_decision
from tests.nav._helpers import ob, table1


def test_nothing_within_safe_distance_keeps_heading():
    far = ob(0.3, -0.3, 1.2)                                # beyond the 0.8 m safe distance
    assert table1([far]).kind is Decision.KEEP_HEADING
    # a longer safe distance takes it in: d_l = d_r = 0.3, a tie turns right
    assert table1([far], config=Table1Config(safe_distance_m=1.5)).kind is Decision.TURN_RIGHT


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
    # a robot 0.6 m wide sweeps 0.35 m on each side: the obstacle is in front, and its right
    # side is already clear (d_r = -0.3 < d_l = 0.9), so the robot turns right
    wide = table1_decision([ob(0.9, 0.3, 0.4)], robot_width_m=0.6)
    assert wide.kind is Decision.TURN_RIGHT and wide.d_r_bar == pytest.approx(-0.3)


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


def test_as_dict_is_json_able_and_refusals():
    d = table1([ob(0.35, -0.1, 0.6)])
    out = json.loads(json.dumps(d.as_dict()))
    assert out["decision"] == "turn_right" and out["d_p"] is None
    with pytest.raises(ConfigError, match="safe_distance_m"):
        Table1Config(safe_distance_m=0.0)
