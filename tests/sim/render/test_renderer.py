"""The Renderer and the view functions: one API for both modes, laser-off twins, refusals."""

from __future__ import annotations

import numpy as np
import pytest
from tests.sim._render_helpers import (
    fronto_board_pose,
    level_camera_pose,
    obstacle_world,
    small_camera,
)

from lasercal.errors import ConfigError
from lasercal.scene import Checkerboard
from lasercal.sim.render import Renderer, render_board_view, render_world_view
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser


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


def test_functional_api_matches_renderer():
    cam, board = small_camera(), Checkerboard()
    T = fronto_board_pose(board, 0.5)
    a = render_board_view(cam, None, board, T, rng=2)
    b = Renderer(cam).board_view(None, board, T, rng=2)
    np.testing.assert_array_equal(a.image, b.image)
    w = render_world_view(cam, paper_laser(), obstacle_world(), level_camera_pose(),
                          config=DEFAULT_RENDER.fast(), rng=2)
    assert w.image.shape == (240, 320, 3) and w.corners_uv_true is None


def test_fast_mode_renders_a_camera_looking_down_like_quality_mode():
    # fast mode turns the scene about z with the camera's heading; a camera looking straight
    # down has none, so it takes the general path (float32, one sample per pixel)
    cam = small_camera()
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = (1.0, 0.3, 1.5)
    f = Renderer(cam, config=DEFAULT_RENDER.fast()).world_view(None, obstacle_world(), T, rng=0)
    q = Renderer(cam).world_view(None, obstacle_world(), T, rng=0)
    assert np.mean(f.surface_id != q.surface_id) < 1e-3  # float32 may flip a silhouette pixel
    ok = np.isfinite(q.depth_m) & np.isfinite(f.depth_m)
    assert np.max(np.abs(f.depth_m[ok] - q.depth_m[ok]) / q.depth_m[ok]) < 1e-4


def test_bad_transforms_are_refused():
    board = Checkerboard()
    with pytest.raises(ConfigError, match="T_cam_board: expected a finite 4x4"):
        render_board_view(small_camera(), None, board, np.eye(3))
    skewed = np.eye(4)
    skewed[0, 1] = 0.1
    with pytest.raises(ConfigError, match="T_world_cam: the rotation part is not orthonormal"):
        Renderer(small_camera()).world_view(None, obstacle_world(), skewed)
