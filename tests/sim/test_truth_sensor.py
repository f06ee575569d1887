"""The exact laser sensor with the culled ray cast reads what casting every ray on every
primitive reads."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import lasercal.sim.sensors as sensors
from lasercal.camera import Camera
from lasercal.errors import ConfigError
from lasercal.scene import Box, Cylinder, Target, Wall, World
from lasercal.sim.loop import SimConfig, default_sim_rig, scaled_camera
from lasercal.sim.render.primitives import _no_cull, _trace, _world_prims


class _EveryRayEveryPrimitive:
    """A ray caster without culling or reach: each primitive in turn, every ray."""

    def __init__(self, world: World) -> None:
        self.prims = _world_prims(world)

    def __call__(self, origin, dirs, *, max_t=None):
        return _trace(self.prims, np.asarray(origin, float), np.asarray(dirs, float),
                      _no_cull)[0]


def test_truth_sensor_reads_the_same_as_without_culling(monkeypatch):
    rig = default_sim_rig()
    rig = replace(rig, camera=scaled_camera(rig.camera, 0.5))
    rng = np.random.default_rng(4)
    world = World(
        cylinders=tuple(Cylinder(tuple(rng.uniform(-3, 3, 2)), 0.075, 0.5) for _ in range(150)),
        boxes=(Box((1.0, 1.0), (0.4, 0.3, 0.5), 0.4),),
        walls=(Wall((-3.0, 3.0), (3.0, 3.0)),), target=Target((2.0, -1.0)))
    fast = sensors.TruthSensor(rig, world)
    monkeypatch.setattr(sensors, "RayCaster", _EveryRayEveryPrimitive)
    slow = sensors.TruthSensor(rig, world)
    n_points, n_target = 0, 0
    for _ in range(40):
        pose = np.array([*rng.uniform(-2.5, 2.5, 2), rng.uniform(-np.pi, np.pi)])
        a, b = fast(pose, rng), slow(pose, rng)
        np.testing.assert_array_equal(a.frame_map.points_robot, b.frame_map.points_robot)
        assert a.target_robot == b.target_robot
        n_points += len(a.frame_map.points_robot)
        n_target += a.target_robot is not None
    assert n_points > 2000 and n_target > 0


def test_row_norms_are_numpys_to_the_bit():
    v = np.random.default_rng(2).normal(size=(500, 3)) * [1.0, 1e-3, 1e3]
    np.testing.assert_array_equal(sensors._norm_rows(v), np.linalg.norm(v, axis=1))


@pytest.mark.parametrize("sensor", ["truth", "pipeline"])
def test_a_wide_camera_sees_the_stripe_only_within_the_laser_fan(sensor):
    # a 90 degree camera in a ring of posts 1 m away: the sheet lights them within the fan
    rig = default_sim_rig()
    rig = replace(rig, camera=scaled_camera(Camera.ideal(640, 480, 320.0, name="wide"), 0.5))
    ring = np.deg2rad(np.arange(-60.0, 61.0, 3.0))
    world = World(cylinders=tuple(Cylinder((float(np.cos(a)), float(np.sin(a))), 0.05, 0.6)
                                  for a in ring))
    widest = {}
    for fan in (70.0, 100.0):
        read = (sensors.TruthSensor(rig, world, fan_deg=fan) if sensor == "truth" else
                sensors.PipelineSensor(rig, world, laser_power=60.0, laser_fan_deg=fan,
                                       stripe_preset="fast"))
        fm = read(np.zeros(3), np.random.default_rng(0)).frame_map
        seen = fm.scan_hit & ~fm.scan_floor
        widest[fan] = np.degrees(np.abs(fm.scan_bearing_rad[seen]).max())
    assert widest[70.0] < 36.0              # half the fan
    assert widest[100.0] > 42.0             # the camera's half angle, 45 degrees, nearly
    with pytest.raises(ConfigError, match="laser_fan_deg"):
        SimConfig(laser_fan_deg=0.0)
