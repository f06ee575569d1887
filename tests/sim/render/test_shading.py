"""Light and laser at the hits: the lit mask, the fan, and laser shadows."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from tests.sim._render_helpers import (
    fronto_board_pose,
    level_camera_pose,
    obstacle_world,
    shadow_world,
    small_camera,
)

from lasercal.scene import Checkerboard
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser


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


def test_fan_limits_the_stripe(small_renderer):
    board = Checkerboard()
    T = fronto_board_pose(board, 0.5, dy=0.04)
    wide = small_renderer.board_view(paper_laser(), board, T, rng=0)
    narrow = small_renderer.board_view(paper_laser(fan_deg=10.0), board, T, rng=0)
    # a 10 degree fan at 0.5 m covers +-44 mm, i.e. +-26 px of the 300 px focal length
    x = narrow.stripe_p_cam_true[:, 0]
    assert np.abs(x).max() < 0.5 * np.tan(np.deg2rad(5.0)) + 1e-3
    assert len(narrow.stripe_uv_true) < 0.7 * len(wide.stripe_uv_true)
