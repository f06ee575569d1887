"""Wedged between posts: the trail, the rocking count and the exact retrace."""

from dataclasses import replace

import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.io.sdf import robot_from_size
from lasercal.nav.control import ControlConfig
from lasercal.nav.kinematics import DriveSpec, dead_reckon, integrate_pose
from lasercal.nav.policy import PolicyConfig, PolicyState, decide, wheel_command
from lasercal.nav.retrace import (
    RetraceConfig,
    RetraceState,
    arc_to,
    record_pose,
    retrace_step,
    watch_rocking,
    wedge_points,
)
from lasercal.nav.table1 import Decision
from lasercal.scene import Cylinder, Target, World
from lasercal.sim.loop import SimConfig, for_robot, simulate

DT = 1.0 / 30.0
DRIVE = DriveSpec()


def _drive(pose, commands):
    """Poses after each (omega_l, omega_r) held for a frame, and the trail recorded on the way."""
    poses = dead_reckon(np.reshape(commands, (-1, 2)), DT, start=pose, drive=DRIVE)
    state = RetraceState()
    for p in poses:
        state = record_pose(state, p)
    return poses, state


def _retrace(state, pose, back_m=100.0, max_frames=5000):
    """Run the retrace to its end through wheel_command and the kinematics."""
    state = RetraceState(trail=state.trail, retracing=True, left_m=back_m)
    poses = [pose]
    for _ in range(max_frames):
        decision, state = retrace_step(state, pose)
        if decision is None:
            return np.array(poses), state
        assert decision.kind is Decision.RETRACE and decision.forward_scale == 0.0
        cmd = wheel_command(decision, drive=DRIVE, period_s=DT)
        limit = ControlConfig().max_wheel_speed_rad_s
        assert max(abs(cmd.omega_l), abs(cmd.omega_r)) <= limit * (1 + 1e-12)  # float rounding
        pose = integrate_pose(pose, cmd.omega_l, cmd.omega_r, DT, drive=DRIVE)
        poses.append(pose)
    raise AssertionError("the retrace did not end")


def test_the_arc_between_two_poses_of_one_command_is_that_command():
    rng = np.random.default_rng(3)
    for _ in range(200):
        start = rng.uniform(-3, 3, 3)
        wl, wr = rng.uniform(-10, 10, 2)
        end = integrate_pose(start, wl, wr, DT, drive=DRIVE)
        end_u = (end[0], end[1], start[2] + np.angle(np.exp(1j * (end[2] - start[2]))))
        dist, turn = arc_to(tuple(start), end_u)
        v = DRIVE.wheel_radius_m * (wl + wr) / 2
        w = DRIVE.wheel_radius_m * (wr - wl) / (2 * DRIVE.half_axle_m)
        assert dist == pytest.approx(v * DT, abs=1e-12)
        assert turn == pytest.approx(w * DT, abs=1e-12)
    # backward along a straight line; a turn in place
    assert arc_to((0.0, 0.0, 0.0), (-0.1, 0.0, 0.0)) == pytest.approx((-0.1, 0.0))
    assert arc_to((1.0, 2.0, 0.3), (1.0, 2.0, 7.0)) == (0.0, pytest.approx(6.7))


def test_turns_in_place_are_kept_as_their_net_turn():
    pose = np.array([0.0, 0.0, 0.0])
    left, right = (-3.0, 3.0), (3.0, -3.0)
    poses, state = _drive(pose, [(4.0, 4.0)] * 5 + [left] * 6 + [right] * 9 + [left] * 4)
    assert len(state.trail) == 6 + 1          # the start, five steps ahead, one net turn
    net = poses[-1][2] - poses[5][2]
    assert state.trail[-1][2] - state.trail[-2][2] == pytest.approx(net, abs=1e-12)
    # a full turn and more stays unwrapped
    _, spun = _drive(pose, [left] * 250)
    assert spun.trail[-1][2] > 2 * np.pi
    # standing still adds nothing
    _, still = _drive(pose, [(0.0, 0.0)] * 5)
    assert len(still.trail) == 1


def test_the_retrace_drives_back_exactly_along_the_trail():
    rng = np.random.default_rng(11)
    commands = []
    for _ in range(12):       # arcs, turns in place both ways, straight runs, a fast spin
        kind = rng.integers(4)
        n = int(rng.integers(3, 20))
        if kind == 0:
            commands += [tuple(rng.uniform(1, 10, 2))] * n
        elif kind == 1:
            s = rng.choice([-1, 1]) * rng.uniform(1, 6)
            commands += [(-s, s)] * n
        elif kind == 2:
            commands += [(6.0, 6.0)] * n
        else:
            commands += [(-10.0, 10.0)] * n
    start = np.array([0.5, -1.0, 0.7])
    ahead, state = _drive(start, commands)
    back, end = _retrace(state, ahead[-1])
    assert np.abs(back[-1] - start).max() < 1e-9 and not end.retracing and end.left_m == 0.0
    # every pose of the way back lies on the way there: a point of the arc of a recorded step
    there = ahead[:, :2]
    gaps = np.hypot(*(back[:, None, :2] - there[None]).transpose(2, 0, 1)).min(axis=1)
    assert gaps.max() < 0.02    # within one frame's step (the wheel limit halves a fast one)


def test_the_retrace_stops_after_back_m():
    poses, state = _drive(np.zeros(3), [(6.0, 6.0)] * 60)      # 0.6 m straight ahead
    back, _ = _retrace(state, poses[-1], back_m=0.25)
    travelled = poses[-1][0] - back[-1][0]
    assert 0.25 <= travelled < 0.25 + 0.011                       # ends on a trail pose


def test_a_retrace_driven_to_its_end_hands_over_to_the_planned_path():
    # the last step begins with back_m spent; the frame after it is driven, guidance starts
    poses, trail = _drive(np.zeros(3), [(6.0, 6.0)] * 60)
    cfg = PolicyConfig(robot_length_m=0.5)
    state = PolicyState(retrace=replace(trail, retracing=True, left_m=0.25))
    pose, kinds = poses[-1], []
    for _ in range(100):
        decision, state = decide(None, None, state, odom_pose=pose, config=cfg)
        kinds.append(decision.kind)
        if decision.kind is not Decision.RETRACE:
            break
        cmd = wheel_command(decision, drive=DRIVE, period_s=DT)
        pose = integrate_pose(pose, cmd.omega_l, cmd.omega_r, DT, drive=DRIVE)
    assert kinds.count(Decision.RETRACE) == 25 and kinds[-1] is not Decision.RETRACE
    assert not state.retrace.retracing and state.retrace.guided_m == cfg.retrace.guide_m


def test_rocking_in_place_or_stalling_wedges_the_robot():
    cfg = RetraceConfig(flips=3, still_m=0.05, stall_frames=4)
    state, pose = RetraceState(), np.zeros(3)
    wedged = False
    for k in range(3):
        assert not wedged
        state, wedged = watch_rocking(state, pose + [0.01 * k, 0, 0], started=True,
                                      stopped=False, config=cfg)
        state, _ = watch_rocking(state, pose, started=False, stopped=False, config=cfg)
    assert wedged and state.retracing and state.left_m == cfg.back_m and state.flips == 0
    # moving on between the turns is no rocking
    state = RetraceState()
    for k in range(6):
        state, wedged = watch_rocking(state, pose + [0.06 * k, 0, 0], started=True,
                                      stopped=False, config=cfg)
        assert not wedged
    # four stops in a row wedge it; a frame between resets the count
    state = RetraceState()
    for stops in ([True] * 3 + [False] + [True] * 3):
        state, wedged = watch_rocking(state, pose, started=False, stopped=stops, config=cfg)
        assert not wedged
    state, wedged = watch_rocking(state, pose, started=False, stopped=True, config=cfg)
    assert wedged


def test_the_wedge_is_marked_along_the_front_edge():
    pts = wedge_points(np.array([1.0, 2.0, np.pi / 2]), robot_width_m=0.43, robot_length_m=0.5)
    assert np.allclose(pts[:, 1], 2.25) and pts[:, 0].min() == pytest.approx(1.0 - 0.215)
    assert pts[:, 0].max() == pytest.approx(1.0 + 0.215) and len(pts) == 10


def test_refusals():
    with pytest.raises(ConfigError, match="flips"):
        RetraceConfig(flips=0)
    with pytest.raises(ConfigError, match="back_m"):
        RetraceConfig(back_m=0.0)
    # with no trail there is nothing to retrace
    assert retrace_step(RetraceState(retracing=True, left_m=1.0), np.zeros(3))[0] is None


def _pocket(width=0.8, depth=0.8, x0=0.9):
    """Posts 15 cm apart lining a dead end on the line to the target, open toward the robot."""
    rows = np.arange(x0, x0 + depth, 0.15)
    posts = [(x, s * width / 2) for x in rows for s in (-1, 1)]
    posts += [(x0 + depth, y) for y in np.arange(-width / 2, width / 2 + 1e-9, 0.15)]
    return World(cylinders=tuple(Cylinder(p, 0.075, height=1.0) for p in posts),
                 target=Target((4.0, 0.0)), robot=robot_from_size(0.43, 0.508))


def test_wedged_in_a_dead_end_the_robot_backs_out_the_way_it_came_and_goes_round():
    # a Jackal (0.43 x 0.508 m, corners 0.333 m from its centre) fits in the pocket but cannot
    # turn in it: without the retrace it rocks there until the time runs out
    world = _pocket()
    cfg = for_robot(SimConfig(sensor="truth", time_limit_s=40, frame_scale=0.5), world.robot)
    stuck = simulate(world, config=replace(cfg, policy=replace(
        cfg.policy, retrace=RetraceConfig(flips=10**6, stall_frames=10**6))))
    assert stuck.outcome == "timeout" and stuck.poses[:, 0].max() < 1.0
    res = simulate(world, config=cfg)
    assert res.outcome == "reached"
    kinds = np.array(res.decisions)
    back = np.flatnonzero(kinds == "retrace")
    assert len(back) > 0
    # the first retrace drives over ground the robot covered on its way in
    first = back[: np.argmax(np.diff(back) > 1)] if (np.diff(back) > 1).any() else back
    way_in = res.poses[:first[0] + 1, :2]
    gaps = np.hypot(*(res.poses[first + 1, None, :2] - way_in[None]).transpose(2, 0, 1))
    assert gaps.min(axis=1).max() < 0.011     # within a frame's step of a pose on the way in
    assert res.poses[first[-1] + 1, 0] < res.poses[first[0], 0] - 0.5   # backed out 0.6 m


def test_a_round_robot_is_never_wedged():
    # without a length the sweep guard neither turns nor stops the robot, so nothing counts
    # toward a wedge: the robot meets the pocket's posts as Table 1 alone would
    world = _pocket()
    cfg = for_robot(SimConfig(sensor="truth", time_limit_s=15, frame_scale=0.5), world.robot)
    res = simulate(world, config=replace(cfg, policy=replace(cfg.policy, robot_length_m=None)))
    assert "retrace" not in res.decisions and len(res.decisions) > 30
