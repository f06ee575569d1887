"""A long robot's corners when it turns: the sweep check and the guard on the policy's turns."""

from dataclasses import replace

import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.io.sdf import ROBOT_PRESETS, read_sdf_world, robot_from_size
from lasercal.nav.sweep import SweepConfig, sweep_blocked, sweep_guard
from lasercal.nav.table1 import Decision, NavDecision
from lasercal.sim.loop import SimConfig, for_robot, simulate
from tests._paths import SHARED_DATA

W, L = 0.43, 0.508          # BARN's Jackal
SIZE = {"robot_width_m": W, "robot_length_m": L}
LEFT_REAR = np.array([[-0.2, 0.26]])     # clear of the body, beside its rear left corner
LEFT_FRONT = np.array([[0.2, 0.26]])


def test_a_turn_away_from_a_point_beside_swings_the_rear_corner_into_it():
    assert sweep_blocked(LEFT_REAR, -1.0, **SIZE)           # right turn: rear swings left
    assert not sweep_blocked(LEFT_REAR, 1.0, **SIZE)
    assert sweep_blocked(LEFT_FRONT, 1.0, **SIZE)           # left turn: front swings left
    assert not sweep_blocked(LEFT_FRONT, -1.0, **SIZE)
    # beyond the corners' circle nothing is struck, whichever way
    far = np.array([[0.0, 0.5], [-0.36, 0.2], [0.4, 0.0]])
    assert not sweep_blocked(far, 1.0, **SIZE) and not sweep_blocked(far, -1.0, **SIZE)
    assert not sweep_blocked(np.zeros((0, 2)), 1.0, **SIZE)
    # a longer check reaches points the default one does not
    side = np.array([[-0.05, 0.3]])
    assert not sweep_blocked(side, -1.0, **SIZE)
    assert sweep_blocked(side, -1.0, **SIZE, config=SweepConfig(rotation_rad=0.6))


def _turn(kind, forward=0.0):
    return NavDecision(kind, "Table 1", forward_scale=forward, detour="right")


def test_a_blocked_turn_goes_the_other_way_and_keeps_going_that_way():
    cfg = SweepConfig(rotation_rad=0.1)          # the rear corner strikes after 0.08 rad
    d, held, stopped = sweep_guard(_turn(Decision.TURN_RIGHT), LEFT_REAR, **SIZE, config=cfg)
    assert d.kind is Decision.TURN_LEFT and d.forward_scale == 0.0 and held == 1.0
    assert not stopped
    assert "the other way" in d.reason
    # 0.06 rad of left turn later the right turn asked for again is clear within 0.1 rad: the
    # guard keeps turning left rather than turn back
    a = 0.06
    moved = LEFT_REAR @ np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    assert not sweep_blocked(moved, -1.0, **SIZE, config=cfg)
    d, held, _ = sweep_guard(_turn(Decision.TURN_RIGHT), moved, held, **SIZE, config=cfg)
    assert d.kind is Decision.TURN_LEFT and held == 1.0 and "still the other way" in d.reason
    # once the decision asks for the turn being made, the guard lets go
    d, held, _ = sweep_guard(_turn(Decision.TURN_LEFT), moved, held, **SIZE, config=cfg)
    assert d.kind is Decision.TURN_LEFT and held == 0.0 and d.reason == "Table 1"
    # without the held turn it would turn back
    d, *_ = sweep_guard(_turn(Decision.TURN_RIGHT), moved, 0.0, **SIZE, config=cfg)
    assert d.kind is Decision.TURN_RIGHT


def test_both_turns_blocked_drive_straight_on_or_stop():
    boxed = np.vstack([LEFT_REAR, LEFT_FRONT])
    d, held, stopped = sweep_guard(_turn(Decision.TURN_RIGHT), boxed, **SIZE)
    assert d.kind is Decision.KEEP_HEADING and d.heading_error == 0.0 and d.forward_scale == 1.0
    assert held == 0.0 and "straight on" in d.reason and not stopped
    d, _, stopped = sweep_guard(_turn(Decision.TURN_RIGHT), np.vstack([boxed, [[0.4, 0.0]]]),
                                **SIZE)
    assert d.kind is Decision.KEEP_HEADING and d.forward_scale == 0.0 and "stop" in d.reason
    assert stopped


def test_steering_into_a_sweep_drives_straight():
    steer = NavDecision(Decision.KEEP_HEADING, "detour", heading_error=-0.4, forward_scale=1.0)
    d, *_ = sweep_guard(steer, LEFT_REAR, **SIZE)
    assert d.heading_error == 0.0 and d.forward_scale == 1.0
    assert sweep_guard(replace(steer, heading_error=0.4), LEFT_REAR, **SIZE)[0].heading_error \
        == 0.4


def test_a_round_robot_and_a_straight_decision_are_left_alone():
    right = _turn(Decision.TURN_RIGHT)
    guarded = sweep_guard(right, LEFT_REAR, robot_width_m=W, robot_length_m=None)
    assert guarded == (right, 0.0, False)
    straight = NavDecision(Decision.KEEP_HEADING, "clear", heading_error=0.0)
    assert sweep_guard(straight, LEFT_REAR, **SIZE) == (straight, 0.0, False)
    with pytest.raises(ConfigError, match="rotation_rad"):
        SweepConfig(rotation_rad=0.0)


BARN = SHARED_DATA / "barn_sample"


@pytest.mark.skipif(not BARN.is_dir(), reason="needs ../shared/data/barn_sample")
def test_in_a_barn_world_the_guard_keeps_the_corners_off_the_posts():
    # BARN world 275 on the exact scan: Table 1 without the length turns in place beside a
    # post and strikes it with a corner; with it the robot turns the other way, and strikes
    # nothing in the minute (it does not get through that minute: it retraces its way out of
    # the pocket and tries again, nav.retrace)
    robot = robot_from_size(*ROBOT_PRESETS["jackal"], start=(-2.25, 3.0, 1.5708))
    world = read_sdf_world(BARN / "world_275.world", robot=robot, goal=(-2.25, 13.0)).world
    cfg = for_robot(SimConfig(sensor="truth", time_limit_s=60), world.robot)
    blind = replace(cfg, policy=replace(cfg.policy, robot_length_m=None))
    hit = simulate(world, config=blind)
    assert hit.outcome == "collision"
    res = simulate(world, config=cfg)
    assert any("a corner would strike" in r or "still the other way" in r for r in res.reasons)
    assert res.outcome != "collision"
