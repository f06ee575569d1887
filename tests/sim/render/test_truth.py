"""True stripe centres: on the plane and on the surface, and where the image's stripe is."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from tests.sim._render_helpers import fronto_board_pose

from lasercal.scene import Checkerboard
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec, paper_laser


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


def test_stripe_truth_survives_a_crossing_whose_bracket_loses_the_surface():
    # a pose of the bundled Fig. 11 world where the regula falsi for one true stripe crossing
    # met a ray that misses the surface (sheet distance NaN): the refined position went NaN,
    # and indexing the ray table with it raised IndexError
    from lasercal.frames import T_world_robot
    from lasercal.io.worldfile import load_world
    from lasercal.sim.loop import default_sim_rig, scaled_camera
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
