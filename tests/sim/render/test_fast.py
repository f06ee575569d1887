"""Fast mode (the simulator's renderer): quality mode's truth, one cached ray per pixel."""

from __future__ import annotations

import numpy as np
from tests.sim._render_helpers import level_camera_pose, obstacle_world, small_camera

from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser


def test_fast_mode_agrees_with_quality_mode():
    cam = small_camera()
    world, T = obstacle_world(), level_camera_pose(0.1, 0.05, 0.1)
    q = Renderer(cam).world_view(paper_laser(), world, T, rng=0)
    f = Renderer(cam, config=DEFAULT_RENDER.fast()).world_view(paper_laser(), world, T, rng=0)
    both = np.isfinite(q.depth_m)
    np.testing.assert_array_equal(both, np.isfinite(f.depth_m))
    # float32 ray casting: relative depth error ~1e-6
    assert np.max(np.abs(f.depth_m[both] - q.depth_m[both]) / q.depth_m[both]) < 1e-4
    # the truth stripe is computed in float64 from exact rays in both modes
    np.testing.assert_allclose(f.stripe_uv_true, q.stripe_uv_true, atol=1e-6)
    # lit masks differ only on the mask's edge (super-sampled vs centre-sampled radiance)
    assert np.mean(f.lit != q.lit) < 0.002
    # same look: without noise and speckle the images differ only at edges (aliasing of the
    # fast mode's one sample per pixel) and by float32 rounding
    cfg = DEFAULT_RENDER.noiseless()
    qn = Renderer(cam, config=cfg).world_view(paper_laser(), world, T, rng=0).image.astype(int)
    fn = Renderer(cam, config=cfg.fast()).world_view(paper_laser(), world, T, rng=0).image
    diff = np.abs(fn.astype(int) - qn)
    assert np.median(diff) == 0 and diff.mean() < 0.5


def test_fast_mode_drives_through_a_world_without_warnings():
    # a robot driving and turning past the obstacles, some very close: silhouettes, shadows and
    # the band near the sheet at every distance (pytest turns any numpy warning into an error)
    cam = small_camera()
    renderer = Renderer(cam, config=DEFAULT_RENDER.fast())
    world = obstacle_world()
    n_lit = []
    for i in range(12):
        T = level_camera_pose(0.08 * i, 0.02 * i, 0.15 * np.sin(0.5 * i))
        view = renderer.world_view(paper_laser(), world, T, rng=i)
        assert view.image.dtype == np.uint8 and np.isfinite(view.stripe_uv_true).all()
        n_lit.append(int(view.lit.sum()))
    assert min(n_lit) > 50  # the sheet always meets an obstacle or the floor


def test_fast_mode_caches_do_not_change_a_view():
    # the floor and sheet-band caches persist between views (kept across poses of one camera
    # height, rebuilt for another height or laser): a view rendered from reused caches is the
    # same as one from a fresh renderer
    cam = small_camera()
    world, T = obstacle_world(), level_camera_pose(0.3, -0.1, 0.2)
    used = Renderer(cam, config=DEFAULT_RENDER.fast())
    used.world_view(paper_laser(), world, level_camera_pose(height_m=0.3), rng=1)
    used.world_view(paper_laser(tilt_deg=8.0), world, level_camera_pose(0.0, 0.2, -0.3), rng=2)
    used.world_view(paper_laser(), world, level_camera_pose(0.5, 0.0, 0.4), rng=2)
    a = used.world_view(paper_laser(), world, T, rng=3)
    b = Renderer(cam, config=DEFAULT_RENDER.fast()).world_view(paper_laser(), world, T, rng=3)
    for name in ("image", "depth_m", "lit", "shadow", "surface_id", "stripe_uv_true"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_fast_mode_with_the_laser_missing_everything():
    # the sheet tilted up into an empty sky: no lit pixel, no colour, no stripe
    cam = small_camera()
    renderer = Renderer(cam, config=DEFAULT_RENDER.fast())
    view = renderer.world_view(paper_laser(tilt_deg=-20.0), obstacle_world(),
                               level_camera_pose(-5.0, 0.0, np.pi), rng=0)
    assert view.lit.sum() == 0 and len(view.stripe_uv_true) == 0
    assert view.image.std() > 0.5  # still an image (noise, floor)
