"""The ray field: the ripple and sensor tilt the camera model lacks, and their inverses."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from tests.sim._render_helpers import fronto_board_pose, small_camera

from lasercal.scene import Checkerboard
from lasercal.sim.render import Renderer, sensor_tilt_homography
from lasercal.sim.render.config import DEFAULT_RENDER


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


def test_sensor_tilt_is_opencvs_tilted_sensor_model():
    cam = small_camera(k1=0.0)
    tau_deg = (0.4, -0.3)
    H = sensor_tilt_homography(cam, tau_deg)
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-0.3, 0.3, (50, 2)), rng.uniform(0.5, 2.0, 50)])
    q = (p / p[:, 2:3]) @ (H @ cam.K).T
    uv = q[:, :2] / q[:, 2:3]
    # OpenCV's 14-term model with only tauX, tauY set (radians): the same pixels to rounding
    dist = np.zeros(14)
    dist[12:] = np.deg2rad(tau_deg)
    uv_cv, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, dist)
    np.testing.assert_allclose(uv, uv_cv.reshape(-1, 2), atol=1e-9)


def test_tilted_sensor_rays_invert_project():
    cfg = replace(DEFAULT_RENDER.unmodelled(), sensor_tilt_deg=(0.3, -0.2))
    renderer = Renderer(small_camera(), config=cfg)
    uv = np.array([[0.0, 0.0], [159.5, 119.5], [319.0, 239.0], [20.3, 200.8]])
    back, inside = renderer.project(renderer.rays(uv) * 1.7)
    assert inside.all()
    np.testing.assert_allclose(back, uv, atol=1e-9)
    # the principal point (159.5, 119.5) stays; the image corners move by ~0.8 px (f = 300 px,
    # 0.36 deg of tilt across the diagonal; the ripple adds at most 0.05 px)
    moved = np.linalg.norm(uv - small_camera().project(renderer.rays(uv)), axis=1)
    assert moved[1] < 1e-9 and 0.5 < moved[[0, 2]].min() and moved.max() < 1.2
