"""The planners of the closed loop side by side: DWA alone stalls in a dead end, under a global
planner it goes round."""

from dataclasses import replace

import numpy as np
import pytest

from lasercal.scene import Target, Wall, World
from lasercal.sim.loop import PLANNERS, SimConfig, simulate

# a pocket 1.6 m deep and 1.4 m wide across the line to the target, open toward the robot;
# its back wall (x = 2.6) is beyond the laser's 2.17 m floor range from the start, so the robot
# sees the dead end only once inside. The walls hide the target until the robot is round them.
POCKET = World(walls=(Wall((2.6, -0.7), (2.6, 0.7), height=0.5),
                      Wall((1.0, 0.7), (2.6, 0.7), height=0.5),
                      Wall((1.0, -0.7), (2.6, -0.7), height=0.5)),
               target=Target((6.0, 0.0)))
TRUTH = SimConfig(sensor="truth", time_limit_s=30)


def test_planner_names():
    assert PLANNERS == ("table1", "dwa", "dwa-local")
    with pytest.raises(ValueError, match="table1, dwa, dwa-local"):
        SimConfig(planner="move_base")  # type: ignore[arg-type]


def test_dwa_alone_stalls_in_a_dead_end_that_dwa_under_a_global_planner_escapes():
    local = simulate(POCKET, config=replace(TRUTH, planner="dwa-local"))
    assert local.outcome == "timeout"
    x, y = local.poses[:, 0], local.poses[:, 1]
    # in the pocket, short of its back wall, and standing still for the last 10 s
    assert 1.0 < x[-1] < 2.6 - 0.2 and abs(y[-1]) < 0.7 - 0.2
    assert np.ptp(local.poses[local.t >= local.t[-1] - 10, :2], axis=0).max() < 0.01
    planned = simulate(POCKET, config=replace(TRUTH, planner="dwa"))
    assert planned.outcome == "reached"
    assert not any(e.kind == "collision" for e in planned.events)
    x, y = planned.poses[:, 0], planned.poses[:, 1]
    beside = (x > 1.0) & (x < 2.6)
    # round the pocket: alongside it, outside a side wall (0.7 m from the line plus the radius)
    assert np.abs(y[beside]).max() > 0.7 + 0.2
    assert set(planned.decisions) <= {"dwa", "recovery_rotate", "recovery_back_off", "arrived"}


def test_dwa_local_keeps_its_decision_names():
    res = simulate(World(target=Target((2.0, 0.3))),
                   config=replace(TRUTH, planner="dwa-local", time_limit_s=20))
    assert res.outcome == "reached" and set(res.decisions) <= {"dwa", "arrived"}
