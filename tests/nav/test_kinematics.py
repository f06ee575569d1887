import numpy as np
import pytest

from lasercal.nav.kinematics import DriveSpec, body_velocity, dead_reckon, integrate_pose

DRIVE = DriveSpec()  # b = 0.05 m, s = 0.17 m


def test_body_velocity_is_the_corrected_eq19():
    # Equal wheels drive straight, opposite wheels turn in place: impossible with the printed
    # rank-1 eq 19, where speed and turn rate both follow omega_L + omega_R.
    v, w = body_velocity(4.0, 4.0, drive=DRIVE)
    assert v == pytest.approx(0.2) and w == pytest.approx(0.0)
    v, w = body_velocity(-3.0, 3.0, drive=DRIVE)
    assert v == pytest.approx(0.0)
    assert w == pytest.approx(0.05 * 6.0 / (2 * 0.17))
    J = np.array([np.ravel(body_velocity(1.0, 0.0)), np.ravel(body_velocity(0.0, 1.0))])
    assert np.linalg.matrix_rank(J) == 2


def test_straight_line_and_turn_in_place():
    p = integrate_pose([1.0, 2.0, np.pi / 2], 5.0, 5.0, 2.0)
    np.testing.assert_allclose(p, [1.0, 2.0 + 0.25 * 2.0, np.pi / 2], atol=1e-12)
    p = integrate_pose([1.0, 2.0, 0.0], -2.0, 2.0, 1.0)
    np.testing.assert_allclose(p[:2], [1.0, 2.0], atol=1e-12)
    assert p[2] == pytest.approx(0.05 * 4.0 / 0.34)


def test_exact_arc_matches_many_small_steps_and_keeps_radius():
    one = integrate_pose([0.0, 0.0, 0.3], 2.0, 6.0, 1.5)
    many = dead_reckon(np.tile([2.0, 6.0], (3000, 1)), 1.5 / 3000, start=[0.0, 0.0, 0.3])[-1]
    # exact arc integration: independent of the step, so equal to float precision
    np.testing.assert_allclose(one, many, atol=1e-9)
    v, w = body_velocity(2.0, 6.0)
    r = float(v / w)
    centre = np.array([0.0, 0.0]) + r * np.array([-np.sin(0.3), np.cos(0.3)])
    assert np.hypot(*(one[:2] - centre)) == pytest.approx(abs(r), abs=1e-12)


def test_theta_is_wrapped_and_left_turn_is_ccw():
    p = integrate_pose([0.0, 0.0, 3.0], 0.0, 10.0, 1.0)   # 3 + 1.47 rad wraps to -1.81
    assert p[2] == pytest.approx(3.0 + 0.5 / 0.34 - 2 * np.pi)
    q = integrate_pose([0.0, 0.0, 0.0], 2.0, 4.0, 0.5)
    assert q[1] > 0 and q[2] > 0


def test_refusals():
    with pytest.raises(ValueError, match="pose"):
        integrate_pose([0.0, 0.0], 1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="dt"):
        integrate_pose([0.0, 0.0, 0.0], 1.0, 1.0, -0.1)
    with pytest.raises(ValueError, match="wheel_speeds"):
        dead_reckon(np.zeros((3, 3)), 0.1)
    with pytest.raises(ValueError, match="wheel_radius_m"):
        DriveSpec(wheel_radius_m=0.0)
