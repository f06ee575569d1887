"""Quality mode's anti-aliasing: OpenCV's corners on rendered boards land on the truth."""

from __future__ import annotations

import numpy as np
from tests.sim._render_helpers import detect_corners, vga_camera

from lasercal.scene import Checkerboard
from lasercal.sim.datasets import random_board_poses
from lasercal.sim.render import Renderer
from lasercal.sim.render.supersample import _sample_pattern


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


def test_sample_pattern_gives_every_sample_its_own_row_and_column():
    for ss in (3, 6, 12):
        off = _sample_pattern(ss)
        n = ss * ss
        assert off.shape == (n, 2) and np.all(np.abs(off) < 0.5)
        # on the n x n fine grid: a permutation, so edges along either axis resolve to 1/n px
        for axis in (0, 1):
            cells = np.round((off[:, axis] + 0.5) * n - 0.5).astype(int)
            assert sorted(cells) == list(range(n))
