from dataclasses import replace

import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.nav.dwa import (
    DWAPlannerConfig,
    DWAPlannerState,
    RecoveryConfig,
    dwa_planner_step,
)
from lasercal.nav.memory import MemoryConfig
from lasercal.nav.policy import PolicyConfig, PolicyState, decide
from tests.nav._helpers import ORIGIN, fmap, ob, remembered, wall_memory

CFG = DWAPlannerConfig()


def run(frames, target, state=None, pose=ORIGIN, config=CFG):
    """Steps at a fixed pose (the robot does not move): the planner's own decisions."""
    state = DWAPlannerState() if state is None else state
    steps = []
    for fm in frames:
        step, state = dwa_planner_step(fm, target, state, odom_pose=pose, config=config)
        steps.append(step)
    return steps, state


def test_open_floor_drives_toward_the_target_along_a_straight_path():
    steps, state = run([fmap()] * 3, (3.0, 0.0))
    assert [s.decision for s in steps] == ["dwa"] * 3
    assert steps[-1].v_m_s > 0 and abs(steps[-1].omega_rad_s) < 0.05
    path = state.path
    assert np.allclose(path[-1], (3.0, 0.0), atol=CFG.grid.cell_m)
    assert np.max(np.abs(path[:, 1])) < 1e-9                    # nothing in the way: straight


def test_a_remembered_wall_across_the_line_turns_the_robot_toward_the_path_round_it():
    # a wall 1 m ahead from y = -0.2 to 1.0 (seen earlier, out of view now): round its right end
    memory = remembered(wall_memory(-0.2, 1.0, 1.0, 1.06), heading_odom=0.0)
    state = DWAPlannerState(memory=memory, velocity=(0.2, 0.0))
    steps, state = run([fmap()] * 2, (3.0, 0.0), state=state)
    assert state.path[:, 1].min() < -0.2 - CFG.dwa.robot_radius_m     # round the right end
    assert steps[-1].decision == "dwa" and steps[-1].omega_rad_s < 0   # turning right


def test_arrival_stops_and_stays_stopped():
    steps, state = run([fmap()], (0.32, 0.0))
    assert steps[0].decision == "arrived" and steps[0].command.omega_l == 0.0
    steps, _ = run([fmap()], (3.0, 0.0), state=state)      # a target farther away later
    assert steps[0].decision == "arrived"


def test_no_admissible_velocity_rotates_toward_the_path_then_backs_off():
    # blind frames (no stripe at all): the DWA admits nothing, the target is ahead left
    cfg = DWAPlannerConfig(recovery=RecoveryConfig(turn_rad=0.49))
    steps, state = run([None] * 25, (2.0, 1.0), config=cfg)
    kinds = [s.decision for s in steps]
    # 0.49 rad at 0.75 rad/s and 30 Hz: 20 frames of rotation, left (toward the target)
    assert kinds[:20] == ["recovery_rotate"] * 20
    assert all(s.omega_rad_s > 0 and s.v_m_s == 0 for s in steps[:20])
    assert kinds[20:] == ["recovery_back_off"] * 5
    assert all(s.v_m_s == -cfg.recovery.back_speed_m_s for s in steps[20:])
    assert state.mode == "back_off"


def test_the_back_off_ends_after_its_distance_or_at_a_return_behind():
    cfg = DWAPlannerConfig()
    state = DWAPlannerState(mode="back_off", back_from=(0.0, 0.0), level=2)
    step, after = dwa_planner_step(None, (2.0, 0.0), state, odom_pose=(-0.31, 0.0, 0.0),
                                   config=cfg)
    assert step.v_m_s == 0.0 and after.mode == "track" and step.reason == "backed off"
    behind = remembered(np.array([[-0.3, 0.0]]), heading_odom=0.0)
    state = DWAPlannerState(memory=behind, mode="back_off", back_from=(0.0, 0.0), level=2)
    step, after = dwa_planner_step(None, (2.0, 0.0), state, odom_pose=ORIGIN, config=cfg)
    assert step.v_m_s == 0.0 and after.mode == "track" and "behind" in step.reason


def test_the_map_is_table1s_memory_kept_farther():
    # the same frames and poses through Table 1 and through the DWA planner: within Table 1's
    # map range the two remember the same returns; beyond it only the DWA planner does
    policy = PolicyConfig(memory=MemoryConfig(map_range_m=2.0))   # within the DWA's 4 m travel
    frames = [fmap(ob(0.3, -0.3, 0.8), n=128), fmap(), fmap(ob(0.5, 0.1, 0.7), n=128)]
    poses = [(0.0, 0.0, 0.0), (1.8, 0.0, 0.0), (3.5, 0.0, 0.0)]
    p_state, d_state = PolicyState(), DWAPlannerState()
    for fm, pose in zip(frames, poses, strict=True):
        _, p_state = decide(fm, None, p_state, odom_pose=pose, config=policy)
        _, d_state = dwa_planner_step(fm, None, d_state, odom_pose=pose, config=CFG)
    xy = d_state.memory.xy
    near = np.hypot(xy[:, 0] - 3.5, xy[:, 1]) < policy.memory.map_range_m
    assert len(p_state.memory.xy) > 5 and np.array_equal(xy[near], p_state.memory.xy)
    # the first obstacle, 2.7 m behind: forgotten by Table 1, on the DWA planner's map
    assert np.sum(~near) > 5 and np.allclose(xy[~near, 0], 0.8, atol=0.03)


def test_refusals():
    with pytest.raises(ConfigError, match="turn_rad_s"):
        RecoveryConfig(turn_rad_s=0.0)
    with pytest.raises(ConfigError, match="replan_frames"):
        DWAPlannerConfig(replan_frames=0)
    with pytest.raises(ConfigError, match="odom_pose"):
        dwa_planner_step(None, None, DWAPlannerState(), odom_pose=(0.0, np.nan, 0.0))


def test_a_few_dark_columns_are_unknown_a_missing_stripe_is_danger():
    # a Jackal-sized circle (0.333 m): a blind column's point at 0.4 m would stop every arc
    cfg = DWAPlannerConfig(dwa=replace(CFG.dwa, robot_radius_m=0.333))
    few = np.ones(64, bool)
    few[30] = False                                   # one dark column straight ahead
    steps, _ = run([fmap(hit=few)] * 3, (3.0, 0.0), config=cfg)
    assert [s.decision for s in steps] == ["dwa"] * 3
    # the window opens at its full acceleration, every arc admissible
    assert steps[-1].v_m_s == pytest.approx(3 * cfg.dwa.accel_m_s2 * cfg.dwa.period_s)
    assert steps[-1].reason == steps[0].reason
    # Table 1's rule: most of the corridor without a return is a missing stripe, and those
    # columns stand 0.4 m ahead: the robot creeps, on fewer arcs, and does not speed up
    most = np.ones(64, bool)
    most[20:44] = False
    blind, _ = run([fmap(hit=most)] * 3, (3.0, 0.0), config=cfg)
    assert all(s.v_m_s <= cfg.dwa.accel_m_s2 * cfg.dwa.period_s + 1e-12 for s in blind)
    n_arcs = [int(s.reason.split()[0]) for s in (*blind, steps[-1])]
    assert max(n_arcs[:3]) < n_arcs[3]
