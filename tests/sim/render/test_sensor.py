"""From radiance to 8 bits: gamma and quantisation, seeded noise, clipping in both modes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from tests.sim._render_helpers import (
    fronto_board_pose,
    level_camera_pose,
    obstacle_world,
    small_camera,
)

from lasercal.scene import Checkerboard
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser
from lasercal.sim.render.sensor import _sensor


def test_noiseless_sensor_is_gamma_quantisation_and_saturation():
    cfg = replace(DEFAULT_RENDER.noiseless(), blur_sigma_px=0.0)
    level = np.array([0.0, 0.01, 0.2, 0.5, 0.99, 1.0, 1.7])
    amb = np.broadcast_to(level[None, :, None], (2, len(level), 3)).copy()
    img = _sensor(amb, np.zeros_like(amb), cfg, np.random.default_rng(0),
                  np.random.default_rng(1))
    # quality mode (float64): out = round(255 s^(1/2.2)); above full scale it saturates
    expected = np.round(255 * np.minimum(level, 1.0) ** (1 / 2.2)).astype(np.uint8)
    np.testing.assert_array_equal(img[0, :, 0], expected)
    assert img[..., 0].tolist() == [expected.tolist()] * 2


def test_same_seed_same_image_other_seed_other_noise(small_renderer):
    board = Checkerboard()
    T = fronto_board_pose(board, 0.5)
    a = small_renderer.board_view(paper_laser(), board, T, rng=3).image
    b = small_renderer.board_view(paper_laser(), board, T, rng=3).image
    c = small_renderer.board_view(paper_laser(), board, T, rng=4).image
    np.testing.assert_array_equal(a, b)
    assert np.mean(a != c) > 0.3  # noise of ~1 DN changes most 8-bit values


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


def test_fast_sensor_noise_level_is_numpys_truncated_mean():
    # OpenCV's mean stands in for numpy's float32 one only where both truncate alike; a mean
    # just off an integer (where their rounding could differ) is numpy's
    from lasercal.sim.render.sensor import _mean_level

    rng = np.random.default_rng(2)
    images = [rng.uniform(0, 255, (60, 80)).astype(np.float32) for _ in range(200)]
    for level in (0.0, 17.0, 100.0, 254.0):  # means on an integer, and within 1e-4 of one
        flat = np.full((60, 80), level, np.float32)
        images += [flat, flat + np.float32(1e-4), flat - np.float32(1e-4) * (level > 0)]
    images.append(np.full((60, 80), 255.0, np.float32))
    for dn in images:
        assert _mean_level(dn) == int(np.clip(dn.mean(), 0, 255))
