import numpy as np
import pytest

from lasercal.frames import Mount
from lasercal.nav.control import ControlConfig, saturate, setpoint_command, turn_command
from lasercal.nav.kinematics import body_velocity


def test_turn_signs_follow_eq21():
    left, right = turn_command("left"), turn_command("right")
    # mu = -1 turns left: [g1 - g2, g1 + g2]
    assert (left.omega_l, left.omega_r) == (2.0 - 3.0, 2.0 + 3.0)
    assert body_velocity(left.omega_l, left.omega_r)[1] > 0
    assert body_velocity(right.omega_l, right.omega_r)[1] < 0
    spin = turn_command("left", forward_scale=0.0)
    assert spin.omega_l == -spin.omega_r


def test_setpoint_heading_sign_and_stop_distance():
    c = setpoint_command([1.0, 0.4], d_s=0.0)
    assert body_velocity(c.omega_l, c.omega_r)[1] > 0      # goal on the left turns left
    c = setpoint_command([1.0, -0.4], d_s=0.0)
    assert body_velocity(c.omega_l, c.omega_r)[1] < 0
    c = setpoint_command([0.3, 0.0], d_s=0.3)               # at d_s: e_d = 0, e_theta = 0
    assert (c.omega_l, c.omega_r) == (0.0, 0.0)
    c = setpoint_command([0.8, 0.0], d_s=0.3)
    assert c.omega_l == c.omega_r == pytest.approx(6.0 * 0.5)


def test_goal_from_camera_frame_is_not_mirrored():
    # A goal 0.5 m to the right in camera x (x_c > 0) is robot y < 0: the robot must turn right.
    goal_r = Mount(height_m=0.25).cam_to_robot([[0.5, 0.25, 2.0]])[0]
    c = setpoint_command(goal_r[:2], d_s=0.3)
    assert body_velocity(c.omega_l, c.omega_r)[1] < 0


def test_saturation_scales_both_wheels_and_keeps_the_ratio():
    raw_l, raw_r = 6.0 * 3.7 - 7.0 * 0.5, 6.0 * 3.7 + 7.0 * 0.5
    c = setpoint_command([4.0 * np.cos(0.5), 4.0 * np.sin(0.5)], d_s=0.3)
    assert max(abs(c.omega_l), abs(c.omega_r)) == pytest.approx(10.0)
    assert c.omega_l / c.omega_r == pytest.approx(raw_l / raw_r, rel=1e-12)
    s = saturate(-30.0, 15.0, 10.0)
    assert (s.omega_l, s.omega_r) == (-10.0, 5.0)
    assert saturate(1.0, 2.0, 10.0) == saturate(1.0, 2.0, 3.0)


def test_refusals():
    with pytest.raises(ValueError, match="direction"):
        turn_command("up")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="goal_robot"):
        setpoint_command([1.0, np.nan])
    with pytest.raises(ValueError, match="limit"):
        saturate(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="g3"):
        ControlConfig(g3=-1.0)
