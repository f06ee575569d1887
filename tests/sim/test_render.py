"""Ground-truth renderer: the image agrees with its own truth, and with OpenCV's detector."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from tests.sim._render_helpers import (
    detect_corners,
    fronto_board_pose,
    level_camera_pose,
    obstacle_world,
    shadow_world,
    small_camera,
    vga_camera,
)

from lasercal.sim.datasets import random_board_poses
from lasercal.sim.render import Renderer, render_board_view, render_world_view
from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec, RenderConfig, paper_laser
from lasercal.scene import Checkerboard


@pytest.fixture(scope="module")
def small_renderer() -> Renderer:
    return Renderer(small_camera())


def _spacing_px(corners_uv: np.ndarray, board: Checkerboard) -> float:
    grid = corners_uv.reshape(board.rows, board.cols, 2)
    return float(np.median(np.linalg.norm(np.diff(grid, axis=1), axis=2)))


def test_opencv_corners_match_truth_on_rendered_boards():
    # The budget: 0.06 px RMS, 0.15 px worst. Contributions: cornerSubPix's own bias
    # toward pixel boundaries (~0.03 px RMS on ideal area-sampled corners), residual aliasing of
    # the 6x6 (edges 12x12) super-sample (~0.01 px) and sensor noise (~0.03 px).
    cam, board = vga_camera(), Checkerboard()
    renderer = Renderer(cam)
    poses = random_board_poses(cam, board, 4, distance_m=(0.35, 0.5), max_tilt_deg=30, rng=11)
    errors = []
    for i, T in enumerate(poses):
        view = renderer.board_view(None, board, T, rng=i)
        assert view.corners_in_image.all()
        found = detect_corners(view.image, board, _spacing_px(view.corners_uv_true, board))
        assert found is not None, f"OpenCV found no board in view {i}"
        errors.append(np.linalg.norm(found - view.corners_uv_true, axis=1))
    err = np.concatenate(errors)
    assert np.sqrt(np.mean(err**2)) < 0.06
    assert err.max() < 0.15


def test_stripe_truth_lies_on_plane_and_surface(small_renderer):
    board = Checkerboard()
    laser = paper_laser()
    view = small_renderer.board_view(laser, board, fronto_board_pose(board, 0.5, dy=0.04), rng=0)
    uv, p = view.stripe_uv_true, view.stripe_p_cam_true
    assert view.stripe_orientation == "horizontal"
    assert len(uv) > 100  # the board spans ~100 columns at 0.5 m with f = 300 px
    # one crossing per column on a plane, at integer columns
    assert np.all(np.diff(uv[:, 0]) > 0) and np.allclose(uv[:, 0], np.round(uv[:, 0]))
    # on the plane (regula falsi to 1e-7 m) and on the board (z of the board plane, 0.5 m)
    assert np.abs(laser.plane.signed_distance(p)).max() < 1e-7
    assert np.abs(p[:, 2] - 0.5).max() < 1e-6
    # the true plane's back-projection of the true centres gives the same points (< 1e-6 m)
    p_back, ok = laser.plane.intersect(small_renderer.rays(uv))
    assert ok.all() and np.abs(p_back - p).max() < 1e-6
    # and the depth map agrees: linear interpolation between the two rows around v (a plane's
    # depth is smooth along a column: curvature over one pixel is far below 0.1 mm)
    u, v = uv[:, 0].astype(int), uv[:, 1]
    v0 = np.floor(v).astype(int)
    z = view.depth_m[v0, u] * (v0 + 1 - v) + view.depth_m[v0 + 1, u] * (v - v0)
    assert np.abs(z - p[:, 2]).max() < 1e-4


def test_lit_pixels_back_project_onto_the_lit_surface(small_renderer):
    laser = paper_laser()
    view = small_renderer.world_view(laser, obstacle_world(), level_camera_pose(), rng=1)
    # lit pixels away from silhouettes (a lit edge pixel's centre may see the surface behind)
    sid = np.pad(view.surface_id, 1, mode="edge")
    same = np.all([sid[1 + dv:sid.shape[0] - 1 + dv, 1 + du:sid.shape[1] - 1 + du]
                   == view.surface_id for dv in (-1, 0, 1) for du in (-1, 0, 1)], axis=0)
    v, u = np.nonzero(view.lit & same)
    assert len(u) > 200 and (view.lit & ~same).sum() < 0.1 * view.lit.sum()
    rays = small_renderer.rays(np.column_stack([u, v]))
    p_surface = rays * view.depth_m[v, u][:, None]
    # each lit pixel centre sees a surface point inside the sheet: the lit threshold (0.05) is
    # at least exp(-2 * 3^2) of any peak the default power gives, so |s| < 3 w(r)
    r = np.linalg.norm(p_surface - laser.origin_cam, axis=1)
    s = laser.plane.signed_distance(p_surface)
    assert np.all(np.abs(s) < 3 * laser.half_width(r))
    # and each lit pixel is within the stripe's width of a true centre in its column (the
    # default sheet is at most ~4 mm wide, i.e. 1-2 px at these ranges; 6 px allows for the
    # grazing views of the cylinders' sides)
    centres = view.stripe_uv_true
    near = [np.min(np.abs(centres[centres[:, 0] == uu, 1] - vv), initial=np.inf)
            for uu, vv in zip(u, v, strict=True)]
    assert np.max(near) < 6.0


def test_laser_off_has_no_lit_pixels_and_shares_the_noise(small_renderer):
    board = Checkerboard()
    T = fronto_board_pose(board, 0.45, dy=0.03)
    on = small_renderer.board_view(paper_laser(), board, T, rng=5)
    off = small_renderer.board_view(paper_laser().off(), board, T, rng=5)
    assert off.lit.sum() == 0 and len(off.stripe_uv_true) == 0 and not off.laser_on
    assert on.lit.sum() > 100
    # same seed: identical sensor noise, so the twins differ only near the stripe
    diff = np.abs(on.image.astype(int) - off.image.astype(int)).max(axis=2)
    rows = np.abs(np.arange(diff.shape[0])[:, None] - on.stripe_uv_true[:, 1].mean())
    assert diff[np.broadcast_to(rows > 15, diff.shape)].max() == 0
    np.testing.assert_array_equal(on.depth_m, off.depth_m)


def test_same_seed_same_image_other_seed_other_noise(small_renderer):
    board = Checkerboard()
    T = fronto_board_pose(board, 0.5)
    a = small_renderer.board_view(paper_laser(), board, T, rng=3).image
    b = small_renderer.board_view(paper_laser(), board, T, rng=3).image
    c = small_renderer.board_view(paper_laser(), board, T, rng=4).image
    np.testing.assert_array_equal(a, b)
    assert np.mean(a != c) > 0.3  # noise of ~1 DN changes most 8-bit values


def test_functional_api_matches_renderer():
    cam, board = small_camera(), Checkerboard()
    T = fronto_board_pose(board, 0.5)
    a = render_board_view(cam, None, board, T, rng=2)
    b = Renderer(cam).board_view(None, board, T, rng=2)
    np.testing.assert_array_equal(a.image, b.image)
    w = render_world_view(cam, paper_laser(), obstacle_world(), level_camera_pose(),
                          config=DEFAULT_RENDER.fast(), rng=2)
    assert w.image.shape == (240, 320, 3) and w.corners_uv_true is None


def test_shadows_where_the_emitter_is_occluded():
    cam = small_camera()
    world, T = shadow_world(), level_camera_pose()
    with_shadows = Renderer(cam).world_view(paper_laser(), world, T, rng=0)
    no_shadows = Renderer(cam, config=replace(DEFAULT_RENDER, shadows=False)).world_view(
        paper_laser(), world, T, rng=0)
    # the box (0.14 m high at 0.8 m) hides the wall's stripe from the emitter (0.19 m above the
    # floor) but not from the camera (0.25 m): a visible gap in the wall's stripe
    wall = with_shadows.surface_names.index("wall0")
    gap = with_shadows.shadow & (with_shadows.surface_id == wall)
    assert gap.sum() > 20
    assert not with_shadows.lit[gap].any() and no_shadows.lit[gap].mean() > 0.5
    assert len(with_shadows.stripe_uv_true) < len(no_shadows.stripe_uv_true)
    assert no_shadows.shadow.sum() == 0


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


def test_fast_mode_keeps_a_clipped_stripe_core_at_full_scale():
    # a navigation laser (power 60) clips the stripe core on obstacles; in quality mode its
    # signal is far above full scale, so noise cannot pull it below 255, and fast mode must
    # agree: a clipped value with noise on it reads 250-254 and hides the saturation the
    # stripe detector keys on
    cam = small_camera()
    world, T = obstacle_world(), level_camera_pose(0.1, 0.05, 0.1)
    laser = paper_laser(power=60.0)
    q = Renderer(cam).world_view(laser, world, T, rng=0).image[..., 0]
    f = Renderer(cam, config=DEFAULT_RENDER.fast()).world_view(laser, world, T, rng=0).image
    red = f[..., 0]
    assert (q == 255).sum() > 100 and (red == 255).sum() > 100
    # near-full-scale values are rare in both: only the flanks of the clipped core pass there
    for img in (q, red):
        assert np.sum((img >= 250) & (img < 255)) < 0.2 * np.sum(img == 255)


def test_stripe_centroid_matches_truth_without_speckle(small_renderer):
    # noiseless, no speckle, unsaturated: the on - off profile of a fronto-parallel white
    # surface is a symmetric Gaussian about the truth (asymmetry only from the sheet's 5 degree
    # tilt across ~1 px: < 0.05 px)
    cfg = replace(DEFAULT_RENDER.noiseless(), gamma=1.0)
    renderer = Renderer(small_renderer.camera, config=cfg)
    board = Checkerboard(white=0.85, black=0.85)  # a plain white target
    laser = paper_laser(power=0.2)
    T = fronto_board_pose(board, 0.5, dy=0.04)
    on = renderer.board_view(laser, board, T, rng=0)
    off = renderer.board_view(laser.off(), board, T, rng=0)
    diff = on.image[..., 0].astype(float) - off.image[..., 0].astype(float)
    assert on.image[..., 0].max() < 255
    u = on.stripe_uv_true[:, 0].astype(int)
    v_true = on.stripe_uv_true[:, 1]
    rows = np.arange(diff.shape[0])[:, None]
    win = np.abs(rows - v_true[None, :]) < 8
    prof = np.where(win, np.clip(diff[:, u], 0, None), 0)
    centroid = (prof * rows).sum(axis=0) / prof.sum(axis=0)
    # 8-bit quantisation of a ~40 DN peak moves a centroid by ~0.02 px
    assert np.abs(centroid - v_true).max() < 0.08


def test_ripple_is_a_distortion_the_camera_model_lacks(small_renderer):
    board = Checkerboard()
    T = fronto_board_pose(board, 0.4)
    rippled = Renderer(small_renderer.camera, config=DEFAULT_RENDER.unmodelled())
    view = rippled.board_view(None, board, T, rng=0)
    p = board.corners_board() @ T[:3, :3].T + T[:3, 3]
    model_uv = small_renderer.camera.project(p)
    shift = np.linalg.norm(view.corners_uv_true - model_uv, axis=1)
    # the ripple moves points by up to its amplitude (0.05 px), never more
    assert 0.02 < shift.max() <= rippled.config.ripple_px + 1e-9
    # rays() inverts project() exactly
    uv = np.array([[3.0, 4.0], [160.2, 119.7], [310.0, 230.0]])
    np.testing.assert_allclose(rippled.project(rippled.rays(uv))[0], uv, atol=1e-9)
    # the defaults have no ripple: the true rig is exactly the camera model
    np.testing.assert_allclose(small_renderer.project(p)[0], model_uv, atol=1e-9)


def test_fan_limits_the_stripe(small_renderer):
    board = Checkerboard()
    T = fronto_board_pose(board, 0.5, dy=0.04)
    wide = small_renderer.board_view(paper_laser(), board, T, rng=0)
    narrow = small_renderer.board_view(paper_laser(fan_deg=10.0), board, T, rng=0)
    # a 10 degree fan at 0.5 m covers +-44 mm, i.e. +-26 px of the 300 px focal length
    x = narrow.stripe_p_cam_true[:, 0]
    assert np.abs(x).max() < 0.5 * np.tan(np.deg2rad(5.0)) + 1e-3
    assert len(narrow.stripe_uv_true) < 0.7 * len(wide.stripe_uv_true)


def test_bad_arguments_are_refused():
    board = Checkerboard()
    with pytest.raises(ValueError, match="T_cam_board"):
        render_board_view(small_camera(), None, board, np.eye(3))
    with pytest.raises(ValueError, match="speckle_contrast"):
        RenderConfig(speckle_contrast=1.5)
    with pytest.raises(ValueError, match="mode"):
        RenderConfig(mode="slow")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="thickness_m"):
        paper_laser(thickness_m=0.0)
    with pytest.raises(ValueError, match="origin_cam"):
        LaserSpec(plane=paper_laser().plane, origin_cam=[0.0, np.nan, 0.0])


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


def test_fast_mode_with_the_laser_missing_everything():
    # the sheet tilted up into an empty sky: no lit pixel, no colour, no stripe
    cam = small_camera()
    renderer = Renderer(cam, config=DEFAULT_RENDER.fast())
    view = renderer.world_view(paper_laser(tilt_deg=-20.0), obstacle_world(),
                               level_camera_pose(-5.0, 0.0, np.pi), rng=0)
    assert view.lit.sum() == 0 and len(view.stripe_uv_true) == 0
    assert view.image.std() > 0.5  # still an image (noise, floor)


def test_stripe_truth_survives_a_crossing_whose_bracket_loses_the_surface():
    # a pose of the bundled Fig. 11 world where the regula falsi for one true stripe crossing
    # met a ray that misses the surface (sheet distance NaN): the refined position went NaN,
    # and indexing the ray table with it raised IndexError
    from lasercal.frames import T_world_robot
    from lasercal.sim.loop import default_sim_rig, scaled_camera
    from lasercal.io.worldfile import load_world
    from lasercal.sim.worlds import world_path

    rig = default_sim_rig()
    cam = scaled_camera(rig.camera, 0.5)
    world = load_world(world_path("paper_fig11"))
    T = T_world_robot(1.28804614, 0.47914253, 0.22037412) @ rig.mount.T_robot_cam
    view = Renderer(cam, config=DEFAULT_RENDER.fast()).world_view(
        LaserSpec(plane=rig.laser, power=60.0), world, T, rng=0)
    uv = view.stripe_uv_true
    assert len(uv) > 100 and np.all(np.isfinite(uv))
    assert np.all((uv >= -0.5) & (uv <= np.array([cam.width, cam.height]) - 0.5))
