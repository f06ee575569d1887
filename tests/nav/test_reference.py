import numpy as np
import pytest

from lasercal.nav.kinematics import body_velocity
from lasercal.nav.reference import DWAConfig, dwa_command, scan_points
from lasercal.sensing.localmap import FrameMap


def scan(ranges, floor):
    n = len(ranges)
    bearing = np.linspace(0.45, -0.45, n)
    r = np.asarray(ranges, float)
    hit = np.isfinite(r)
    return FrameMap(obstacles=(), free_range_m=2.17, scan_bearing_rad=bearing, scan_range_m=r,
                    scan_hit=hit, scan_floor=np.asarray(floor, bool) & hit,
                    points_robot=np.zeros((0, 3)), point_floor=np.zeros(0, bool),
                    scan_index=np.arange(n))


def test_scan_points_keep_obstacles_and_blind_columns_only():
    fm = scan([2.0, 1.0, np.inf, 2.0], [True, False, False, True])
    pts = scan_points(fm, blind_range_m=0.4)
    assert pts.shape == (2, 2)
    assert np.hypot(*pts[0]) == pytest.approx(1.0) and np.hypot(*pts[1]) == pytest.approx(0.4)


def test_free_floor_drives_toward_the_goal():
    fm = scan(np.full(64, 2.17), np.ones(64, bool))
    res = dwa_command(fm, (3.0, 0.0), (0.3, 0.0))
    assert res.v_m_s > 0.3 and abs(res.omega_rad_s) < 0.05
    res = dwa_command(fm, (1.0, 1.0), (0.2, 0.0))
    assert res.omega_rad_s > 0                        # goal on the left


def test_obstacle_ahead_slows_or_steers_and_never_picks_a_colliding_arc():
    r = np.full(64, 2.17)
    floor = np.ones(64, bool)
    r[16:48], floor[16:48] = 0.8, False              # a wall 0.8 m ahead across the middle
    fm = scan(r, floor)
    # 0.35 m free beyond the footprint: braking from 0.35 m/s at 1 m/s^2 needs 6 cm, so arcs
    # are admissible (DWA brakes later, within its window of 0.033 m/s per frame)
    res = dwa_command(fm, (3.0, 0.0), (0.35, 0.0), config=DWAConfig())
    assert res.n_admissible > 0 and res.v_m_s <= 0.35 + 1.0 / 30 + 1e-9
    v, _ = body_velocity(res.command.omega_l, res.command.omega_r)
    assert float(v) == pytest.approx(res.v_m_s, abs=1e-9)
    # 0.3 m ahead: 5 cm beyond the footprint, less than the 5 cm margin: no arc can brake in
    # time from 0.35 m/s, so the robot stops and turns in place
    r[16:48] = 0.3
    res = dwa_command(scan(r, floor), (3.0, 0.0), (0.35, 0.0))
    assert res.n_admissible == 0 and res.v_m_s == 0.0


def test_remembered_points_block_a_turn_toward_them():
    from lasercal.nav.reference import remember_points

    fm = scan(np.full(64, 2.17), np.ones(64, bool))
    free = dwa_command(fm, (1.0, 1.0), (0.2, 0.0))
    assert free.n_admissible == 7 * 21
    # unseen points just ahead-left: arcs that reach them before braking are dropped
    beside = np.array([[0.3, y] for y in np.linspace(0.1, 0.4, 20)])
    res = dwa_command(fm, (1.0, 1.0), (0.2, 0.0), memory_robot=beside)
    assert res.n_admissible < free.n_admissible
    assert res.v_m_s < free.v_m_s                                         # it brakes
    xy, age = remember_points(np.zeros((0, 2)), np.zeros(0, int),
                              scan([0.5] * 8, [False] * 8), (1.0, 0.0, np.pi / 2), stride=1)
    assert xy.shape == (8, 2) and np.all(xy[:, 1] > 0.4)                 # in front, i.e. +y
    xy2, _ = remember_points(xy, age, None, (5.0, 0.0, 0.0))
    assert len(xy2) == 0                                                   # out of range


def test_arrival_and_no_stripe():
    fm = scan(np.full(8, 2.0), np.ones(8, bool))
    assert dwa_command(fm, (0.32, 0.0)).arrived
    res = dwa_command(None, (2.0, -1.0))
    assert res.v_m_s == 0.0 and res.omega_rad_s < 0
