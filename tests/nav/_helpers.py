"""Hand-made local maps and remembered states for the policy's tests."""

import numpy as np

from lasercal.nav.detour import DetourState
from lasercal.nav.memory import MemoryState
from lasercal.nav.policy import PolicyConfig, PolicyState
from lasercal.nav.table1 import table1_decision
from lasercal.sensing.localmap import FrameMap, Obstacle

ORIGIN = (0.0, 0.0, 0.0)
WIDTH = PolicyConfig().robot_width_m


def table1(obstacles, **kw):
    """Table 1 for the policy's default robot width."""
    return table1_decision(obstacles, robot_width_m=WIDTH, **kw)


def ob(left, right, near, *, left_cut=False, right_cut=False):
    return Obstacle(left_m=left, right_m=right, near_m=near, width_m=left - right,
                    left_cut=left_cut, right_cut=right_cut, n_points=20)


def fmap(*obstacles, hit=None, n=64):
    """A FrameMap with a full floor return (or the given hit mask) and these obstacles.

    Each obstacle is a flat front at ``near_m`` from ``right_m`` to ``left_m``; the scan columns
    that look at it return it (not floor), as in a real frame.
    """
    bearing = np.linspace(0.45, -0.45, n)  # left to right, like image columns
    hit = np.ones(n, bool) if hit is None else np.asarray(hit)
    rng = np.where(hit, 2.0, np.inf)
    floor = hit.copy()
    for o in obstacles:
        on = hit & (o.near_m * np.tan(bearing) <= o.left_m) & (o.near_m * np.tan(bearing)
                                                                >= o.right_m)
        rng = np.where(on, o.near_m / np.cos(bearing), rng)
        floor &= ~on
    return FrameMap(obstacles=tuple(obstacles), free_range_m=2.17, scan_bearing_rad=bearing,
                    scan_range_m=rng, scan_hit=hit, scan_floor=floor,
                    points_robot=np.zeros((0, 3)), point_floor=np.zeros(0, bool),
                    scan_index=np.arange(n))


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


def wall_memory(y0, y1, x0, x1, step=0.03):
    """Remembered points filling a rectangle, odometry frame."""
    xs, ys = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.column_stack([xs.ravel(), ys.ravel()])


def remembered(mem, *, heading_odom=None):
    """A memory holding these points (odometry frame), seen this frame."""
    return MemoryState(xy=mem, age=np.zeros(len(mem), np.int_), seen_travel_m=np.zeros(len(mem)),
                       heading_odom=heading_odom)


def remembering(mem, *, heading_odom=None, **detour):
    """A policy state remembering these points, with the given detour state fields."""
    return PolicyState(memory=remembered(mem, heading_odom=heading_odom),
                       detour=DetourState(**detour))
