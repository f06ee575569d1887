"""Fast mode's culled, gathered views against every obstacle traced on every pixel, one by one."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from tests.sim._render_helpers import level_camera_pose

from lasercal.camera import Camera
from lasercal.errors import ConfigError
from lasercal.scene import Box, Cylinder, Target, Wall, World
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser
from lasercal.sim.render.fast import _FastWorld

FAST = DEFAULT_RENDER.fast()
LASER = paper_laser(power=60.0)
FIELDS = ("image", "depth_m", "surface_id", "lit", "shadow", "stripe_uv_true",
          "stripe_p_cam_true")


def _world(rng: np.random.Generator, n_cyl: int) -> World:
    return World(
        boxes=tuple(Box(tuple(rng.uniform(-3, 3, 2)), tuple(rng.uniform(0.05, 0.8, 3)),
                        rng.uniform(-3, 3)) for _ in range(rng.integers(0, 4))),
        cylinders=tuple(Cylinder(tuple(rng.uniform(-3, 3, 2)), rng.uniform(0.03, 0.4),
                                 rng.uniform(0.05, 1.2)) for _ in range(n_cyl)),
        walls=tuple(Wall(tuple(rng.uniform(-3, 3, 2)), tuple(rng.uniform(-3, 3, 2)),
                         rng.uniform(0.1, 1.0)) for _ in range(rng.integers(0, 3))),
        target=Target(tuple(rng.uniform(-2, 2, 2))))


def _pair(camera: Camera) -> tuple[Renderer, Renderer]:
    """The renderer as the simulator uses it, and one whose fast mode culls nothing."""
    culled, reference = Renderer(camera, config=FAST), Renderer(camera, config=FAST)
    reference._fast = _FastWorld(reference._field, reference.config, cull=False)
    return culled, reference


@pytest.mark.parametrize("camera", [Camera.ideal(160, 120, 150.0),
                                    Camera.ideal(160, 120, 150.0, dist=[-0.1, 0.02, 0, 0, 0])],
                         ids=["ideal", "distorted"])
def test_culled_views_are_the_reference_views_bit_for_bit(camera):
    # random cluttered worlds, the robot anywhere (beside, behind, inside obstacles' boxes):
    # every pixel's hit, shade, laser light and noise as if every obstacle were traced
    culled, reference = _pair(camera)
    rng = np.random.default_rng(3)
    for _ in range(8):
        world = _world(rng, int(rng.integers(0, 40)))
        for j in range(4):
            T = level_camera_pose(*rng.uniform(-2.5, 2.5, 2), rng.uniform(-np.pi, np.pi))
            a = culled.world_view(LASER if j % 2 else None, world, T, rng=j)
            b = reference.world_view(LASER if j % 2 else None, world, T, rng=j)
            for name in FIELDS:
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
            assert a.surface_names == b.surface_names


def test_a_dense_forest_renders_the_same():
    # BARN-like: 250 cylinders of 7.5 cm in a 9 m x 4.5 m field, some behind the camera;
    # nearest first, the ones hidden behind them are skipped
    rng = np.random.default_rng(5)
    centres = rng.uniform((-1.0, -2.25), (9.0, 2.25), (250, 2))
    centres = centres[np.hypot(*(centres - (0.0, 0.0)).T) > 0.3]
    world = World(cylinders=tuple(Cylinder(tuple(c), 0.075, 0.5) for c in centres),
                  target=Target((8.0, 0.5)))
    culled, reference = _pair(Camera.ideal(160, 120, 150.0))
    for theta in (0.0, 0.3, -0.5):
        T = level_camera_pose(0.0, 0.0, theta)
        a = culled.world_view(LASER, world, T, rng=1)
        b = reference.world_view(LASER, world, T, rng=1)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert len(np.unique(a.surface_id)) > 8  # many cylinders in view, as intended


@pytest.mark.parametrize("camera", [Camera.ideal(160, 120, 150.0),
                                    Camera.ideal(160, 120, 150.0, dist=[-0.2, 0.05, 0, 0, 0])],
                         ids=["ideal", "distorted"])
def test_each_obstacle_lies_inside_its_pixel_rectangle(camera):
    # the rectangles are the cull: an obstacle's pixels outside its rectangle would be lost
    # (a pinhole's are grown by one pixel only, cylinders' drawn about an octagon)
    rng = np.random.default_rng(9)
    _, reference = _pair(camera)
    fast = reference._fast
    assert fast is not None
    n_checked = 0
    for _ in range(10):
        world = _world(rng, 30)
        T = level_camera_pose(*rng.uniform(-2.5, 2.5, 2), rng.uniform(-np.pi, np.pi))
        pid = reference.world_view(None, world, T, rng=0).surface_id
        _, _, rects, _, _ = fast._turned_frame(None, world, T)
        for i in np.unique(pid[pid > 0]):
            vv, uu = np.nonzero(pid == i)
            v0, v1, u0, u1 = rects[i - 1]
            assert v0 <= vv.min() and vv.max() < v1 and u0 <= uu.min() and uu.max() < u1
            n_checked += 1
    assert n_checked > 30


def _noise_free():
    return replace(FAST, full_well_e=np.inf, read_noise=0.0)  # speckle kept


def test_row_limited_render_keeps_its_rows_and_the_targets():
    world = World(cylinders=(Cylinder((1.2, -0.3), 0.15, 0.6), Cylinder((2.0, 0.5), 0.2, 0.9)),
                  target=Target((3.0, 0.2)))
    renderer = Renderer(Camera.ideal(160, 120, 150.0), config=_noise_free())
    T = level_camera_pose(0.0, 0.0, 0.05)
    full = renderer.world_view(LASER, world, T, rng=4)
    part = renderer.world_view(LASER, world, T, rng=4, rows=(70, 120))
    # without sensor noise the kept rows are the full render's, bit for bit
    np.testing.assert_array_equal(part.image[70:], full.image[70:])
    np.testing.assert_array_equal(part.depth_m[70:], full.depth_m[70:])
    np.testing.assert_array_equal(part.stripe_uv_true, full.stripe_uv_true)
    # the target's rows too, though above the kept rows; far above, a flat background
    tv = np.flatnonzero(np.any(full.surface_id == len(full.surface_names) - 1, axis=1))
    assert tv[0] < 70
    np.testing.assert_array_equal(part.image[tv[0]:], full.image[tv[0]:])
    flat = slice(0, tv[0] - 12)  # the target's rectangle's margin and the blur's reach above
    assert np.all(np.isinf(part.depth_m[flat])) and np.all(part.surface_id[flat] < 0)
    assert np.any(np.isfinite(full.depth_m[flat]))  # the full render sees obstacles there
    assert len(np.unique(part.image[flat].reshape(-1, 3), axis=0)) == 1


def test_row_limited_render_gives_the_pipeline_the_same_stripe():
    from lasercal.sensing.pipeline import FramePipeline
    from lasercal.sim.loop import default_sim_rig, scaled_camera
    from lasercal.sim.sensors import PipelineSensor

    rig = default_sim_rig()
    rig = replace(rig, camera=scaled_camera(rig.camera, 0.5))
    world = World(cylinders=(Cylinder((1.5, -0.2), 0.25, 0.6), Cylinder((2.2, 0.6), 0.3, 0.9)),
                  walls=(Wall((3.5, -2.0), (3.5, 2.0)),), target=Target((3.0, -0.5)))
    sensor = PipelineSensor(rig, world, render=_noise_free(), laser_power=60.0,
                            stripe_preset="fast", rows_only=True)
    assert sensor.rows == FramePipeline(rig, preset="fast").region[:2]
    full = PipelineSensor(rig, world, render=_noise_free(), laser_power=60.0,
                          stripe_preset="fast")
    for k, pose in enumerate(((0.0, 0.0, 0.0), (0.6, 0.1, 0.3), (1.0, -0.4, -0.2))):
        a = full(np.array(pose), np.random.default_rng(k))
        b = sensor(np.array(pose), np.random.default_rng(k))
        assert a.image is not None and b.image is not None
        np.testing.assert_array_equal(a.frame_map.points_robot, b.frame_map.points_robot)
        assert len(a.frame_map.points_robot) > 100
        assert a.target_robot == b.target_robot


def test_row_limited_render_refusals():
    renderer = Renderer(Camera.ideal(64, 48, 60.0), config=FAST)
    T = level_camera_pose()
    with pytest.raises(ConfigError, match="rows: expected 0 <= v0 < v1 <= 48"):
        renderer.world_view(None, World(), T, rows=(30, 60))
    with pytest.raises(ConfigError, match="fast mode"):
        Renderer(Camera.ideal(64, 48, 60.0)).world_view(None, World(), T, rows=(10, 20))
