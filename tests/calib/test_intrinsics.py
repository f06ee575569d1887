import importlib.util

import cv2
import numpy as np
import pytest

from lasercal.calib.intrinsics import (
    residual_cell_means,
    IntrinsicsConfig,
    calibrate_intrinsics,
    observed_pixels,
    projection_difference,
)
from lasercal.camera import Camera
from lasercal.errors import InputImageError
from lasercal.scene import Checkerboard
from tests._paths import REPO

BOARD = Checkerboard(9, 6, 0.025)
TRUTH = Camera(K=np.array([[600.0, 0, 323.4], [0, 601.2, 236.7], [0, 0, 1]]),
               dist=[-0.3, 0.1, 0.0005, -0.0003, 0.0])
SIZE = (640, 480)


def _poses(rng, n, *, max_tilt_deg=45.0):
    """Projected corners of n random board poses fully inside the image."""
    obj = BOARD.corners_board()
    out = []
    while len(out) < n:
        axis = np.append(rng.normal(size=2), 0.0)
        R = cv2.Rodrigues(axis / np.linalg.norm(axis) * np.radians(rng.uniform(0, max_tilt_deg)))[0]
        t = TRUTH.rays([rng.uniform([60, 60], [580, 420])])[0] * rng.uniform(0.3, 0.6)
        p = obj @ R.T + t - R @ obj.mean(axis=0)
        if np.all(p[:, 2] > 0.05):
            uv = TRUTH.project(p)
            if np.all((uv > 5) & (uv < [635, 475])):
                out.append(uv)
    return out


def _noisy(seed, n=15, sigma=0.2, **kw):
    rng = np.random.default_rng(seed)
    return [uv + rng.normal(scale=sigma, size=uv.shape) for uv in _poses(rng, n, **kw)]


def test_recovers_the_camera_within_its_reported_sigma():
    res = calibrate_intrinsics(_noisy(1), BOARD, SIZE)
    cam = res.camera
    # 15 views, 0.2 px noise: sigma(fx) ~1 px; 4 sigma bounds (the Monte Carlo test checks sigma)
    for name, true in (("fx", TRUTH.fx), ("fy", TRUTH.fy), ("cx", TRUTH.cx), ("cy", TRUTH.cy)):
        assert abs(getattr(cam, name) - true) < 4 * res.std[name], name
    assert abs(cam.dist[0] - TRUTH.dist[0]) < 4 * res.std["k1"]
    assert cam.dist[4] == 0.0  # k3 fixed by default
    # RMS of the 2-D residual length of 0.2 px per-axis noise: 0.2 * sqrt(2) less the dof used
    assert 0.25 < res.rms_px < 0.29
    assert res.dropped == ()
    assert set(res.quality_dict()) >= {"rms_px", "per_view_rms_px", "std", "cross_validation_px",
                                       "dropped", "warnings"}


@pytest.mark.slow
def test_reported_sigma_is_honest_over_seeds():
    # over 30 seeds the RMS of error/sigma is within ~13 % of 1 (1/sqrt(60)); 0.7-1.5 is the
    # issue's acceptance band
    z = []
    for seed in range(30):
        res = calibrate_intrinsics(_noisy(100 + seed, n=10), BOARD, SIZE,
                                   config=IntrinsicsConfig(reject_outliers=False,
                                                           cross_validate=False))
        z.append([(res.camera.fx - TRUTH.fx) / res.std["fx"],
                  (res.camera.cy - TRUTH.cy) / res.std["cy"]])
    z_rms = np.sqrt(np.mean(np.square(z), axis=0))
    assert np.all((z_rms > 0.7) & (z_rms < 1.5)), z_rms


def test_cross_validation_matches_its_noise_prediction():
    res = calibrate_intrinsics(_noisy(2, n=16), BOARD, SIZE)
    assert res.cross_validation_px is not None and res.cross_validation_expected_px is not None
    # the model is right, so the halves differ by noise only: within a factor 2 of the prediction
    assert 0.5 < res.cross_validation_px / res.cross_validation_expected_px < 2.0
    assert not any("cross-validation" in w for w in res.warnings)


def test_lens_outside_the_model_is_noticed():
    # the truth has k3 = -1 (0.1 px of model error left after k1, k2 adapt), the solver keeps
    # k3 = 0 by default; with 0.03 px noise the residual pattern is many times the noise
    truth = Camera(K=TRUTH.K, dist=[-0.3, 0.1, 0, 0, -1.0])
    rng = np.random.default_rng(3)
    views = [truth.project(TRUTH.rays(uv)) + rng.normal(scale=0.03, size=uv.shape)
             for uv in _poses(rng, 16)]
    res = calibrate_intrinsics(views, BOARD, SIZE)
    assert res.pattern_ratio > 3.0
    assert any("image position" in w for w in res.warnings), res.warnings
    freed = calibrate_intrinsics(views, BOARD, SIZE, config=IntrinsicsConfig(fix_k3=False))
    assert freed.pattern_ratio < 1.5  # pure noise: below 1, the fit absorbs some
    assert not any("image position" in w or "cross-validation" in w for w in freed.warnings)


def test_outlier_view_and_corner_are_dropped_with_reasons():
    views = _noisy(4, n=12)
    rng = np.random.default_rng(5)
    views[3] = views[3] + rng.normal(scale=4.0, size=views[3].shape)  # a garbage view
    views[7] = views[7].copy()
    views[7][20] += (3.0, -4.0)  # one corner 5 px off
    res = calibrate_intrinsics(views, BOARD, SIZE, names=[f"v{i}.png" for i in range(12)])
    whats = {(d["view"], d["what"]) for d in res.dropped}
    assert ("v3.png", "view") in whats
    assert ("v7.png", "corners") in whats
    corner_drop = next(d for d in res.dropped if d["view"] == "v7.png")
    assert corner_drop["corners"] == [20]
    assert "v3.png" not in res.view_names and len(res.view_names) == 11
    assert res.rms_px < 0.3  # back to the noise level


def test_too_few_views_is_an_error_saying_how_many():
    with pytest.raises(InputImageError, match="at least 3"):
        calibrate_intrinsics(_noisy(6, n=2), BOARD, SIZE)


def test_flat_views_and_uncovered_corners_warn():
    res = calibrate_intrinsics(_noisy(7, n=6, max_tilt_deg=4.0), BOARD, SIZE)
    text = " ".join(res.warnings)
    assert "only 6 views" in text
    assert "tilted" in text


def test_rational_model_has_eight_coefficients():
    res = calibrate_intrinsics(_noisy(8), BOARD, SIZE, config=IntrinsicsConfig(rational=True))
    assert res.camera.dist.size == 8
    assert set(res.std) >= {"k3", "k4", "k5", "k6"}


def test_projection_difference_and_observed_area():
    a = Camera.ideal(640, 480, 600.0)
    shifted = Camera(K=a.K + np.array([[0, 0, 0.5], [0, 0, 0], [0, 0, 0]]), width=640,
                     height=480)
    uv = observed_pixels([np.array([[100.0, 100], [300, 100], [300, 200], [100, 200]])], 640, 480)
    assert np.all((uv[:, 0] > 90) & (uv[:, 0] < 310) & (uv[:, 1] > 90) & (uv[:, 1] < 210))
    assert np.allclose(projection_difference(a, shifted, uv), 0.5)


@pytest.mark.slow
def test_benchmark_small_set_meets_the_targets():
    # The benchmark on one seed of 12 rendered views (renderer defaults, mild distortion).
    # Targets of the issue: fx within 0.2 %, cx, cy within 1 px of the camera equivalent to the
    # truth (see the benchmark's docstring on the sensor tilt), projection difference with a
    # fitted rotation at most 0.5 px.
    path = REPO / "benchmarks" / "bench_intrinsics.py"
    spec = importlib.util.spec_from_file_location("bench_intrinsics", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    row = bench.run_seed("default", 0, 12)
    las = row["lasercal"]
    assert abs(las["fx_pct"]) < 0.2 and abs(las["fy_pct"]) < 0.2
    assert abs(las["cx_eq_px"]) < 1.0 and abs(las["cy_eq_px"]) < 1.0
    assert las["proj_rot_px"] < 0.5


def test_a_planted_corner_error_is_dropped_and_listed_per_view():
    # corner noise of the symmetry refinement on renders (~0.01 px): a corner 1.5 px off is
    # ~150 sigmas out; it must go, be listed under its view, and reach the summary
    views = _noisy(9, n=12, sigma=0.01)
    views[5] = views[5].copy()
    views[5][31] += (1.2, -0.9)
    views[8] = views[8].copy()
    views[8][[0, 40]] += [(-1.5, 0.0), (0.0, 2.0)]
    names = [f"v{i}.png" for i in range(12)]
    res = calibrate_intrinsics(views, BOARD, SIZE, names=names)
    assert res.dropped_corners == {"v5.png": [31], "v8.png": [0, 40]}
    assert res.quality_dict()["dropped_corners"] == {"v5.png": [31], "v8.png": [0, 40]}
    assert all(d["what"] == "corners" and "sigmas" in d["reason"] for d in res.dropped)
    assert len(res.corners_uv[5]) == BOARD.cols * BOARD.rows - 1
    assert res.rms_px < 0.02  # back to the noise: 0.01 px per axis
    kept = calibrate_intrinsics(views, BOARD, SIZE, config=IntrinsicsConfig(reject_outliers=False))
    assert kept.dropped_corners == {} and kept.rms_px > 3 * res.rms_px


def _warped_views(seed, warp_m, n=16, sigma=0.05):
    """Corners of a bent board (c_x, c_y in metres) seen by TRUTH, with pixel noise."""
    from lasercal.calib.board_warp import warped_corners

    rng = np.random.default_rng(seed)
    flat = BOARD.corners_board()
    bent = warped_corners(BOARD, warp_m)
    out = []
    for uv in _poses(rng, n):
        # the pose of each flat view, applied to the bent board
        ok, rvec, tvec = cv2.solvePnP(flat, uv, TRUTH.K, TRUTH.dist)
        p = bent @ cv2.Rodrigues(rvec)[0].T + tvec.ravel()
        out.append(TRUTH.project(p) + rng.normal(scale=sigma, size=uv.shape))
    return out


def test_board_warp_recovers_a_planted_bend_and_warns():
    planted = np.array([1.0e-3, -0.6e-3])  # a card-backed print: a millimetre or so
    views = _warped_views(11, planted)
    res = calibrate_intrinsics(views, BOARD, SIZE, config=IntrinsicsConfig(board_warp=True))
    assert res.board_warp_mm is not None and res.board_warp_std_mm is not None
    # 16 views, 0.05 px noise: sigma ~0.01 mm; 4 sigma bounds
    assert np.all(res.board_warp_std_mm < 0.05)
    assert np.all(np.abs(res.board_warp_mm - 1e3 * planted) < 4 * res.board_warp_std_mm)
    assert any("not flat" in w for w in res.warnings), res.warnings
    assert set(res.quality_dict()["board_warp_mm"]) == {"c_x", "c_y"}
    for name, true in (("fx", TRUTH.fx), ("cx", TRUTH.cx), ("cy", TRUTH.cy)):
        assert abs(getattr(res.camera, name) - true) < 4 * res.std[name], name
    assert abs(res.rms_px - 0.05 * np.sqrt(2)) < 0.01  # the bend explains the residuals
    flat_fit = calibrate_intrinsics(views, BOARD, SIZE)
    assert flat_fit.board_warp_mm is None and "board_warp_mm" not in flat_fit.quality_dict()
    assert flat_fit.rms_px > 1.5 * res.rms_px  # ignoring the bend leaves residuals


def test_board_warp_on_a_flat_board_is_zero_and_quiet():
    views = _noisy(12, n=16, sigma=0.1)
    res = calibrate_intrinsics(views, BOARD, SIZE, config=IntrinsicsConfig(board_warp=True))
    assert np.all(np.abs(res.board_warp_mm) < 4 * res.board_warp_std_mm)
    assert not any("not flat" in w for w in res.warnings)
    flat = calibrate_intrinsics(views, BOARD, SIZE)
    # the same camera within a fraction of its sigma, the sigma a little larger (two more
    # parameters)
    assert abs(res.camera.fx - flat.camera.fx) < 0.5 * flat.std["fx"]
    assert flat.std["fx"] <= res.std["fx"] < 1.5 * flat.std["fx"]


def test_an_implausible_aspect_ratio_warns_and_fix_aspect_ties_fy_to_fx():
    # corners of images stretched 8 % across (an anisotropic resize): fx/fy fits to 1.08
    views = [uv * [1.08, 1.0] for uv in _noisy(3)]
    size = (round(SIZE[0] * 1.08), SIZE[1])
    free = calibrate_intrinsics(views, BOARD, size)
    assert abs(free.camera.fx / free.camera.fy - 1.08) < 0.01
    assert any("fx/fy = 1.0" in w and "--fix-aspect" in w for w in free.warnings)
    fixed = calibrate_intrinsics(_noisy(3), BOARD, SIZE,
                                 config=IntrinsicsConfig(fix_aspect=True))
    assert fixed.camera.fx == pytest.approx(fixed.camera.fy, rel=1e-12)
    assert not any("fx/fy" in w for w in fixed.warnings)
    # one focal length: sigma(fx) = sigma(fy) and their correlation is 1
    c = fixed.cov[:2, :2]
    assert c[0, 1] == pytest.approx(np.sqrt(c[0, 0] * c[1, 1]), rel=1e-9)
    with pytest.raises(ValueError, match="fix_aspect with board_warp"):
        IntrinsicsConfig(fix_aspect=True, board_warp=True)


def test_undetermined_rational_coefficients_are_named_not_blamed_on_the_model():
    res = calibrate_intrinsics(_noisy(8), BOARD, SIZE, config=IntrinsicsConfig(rational=True))
    loose = [w for w in res.warnings if "rational model's" in w]
    assert loose and "not determined by these views" in loose[0] and "k1/k4" in loose[0]
    assert not any("--free-k3 or --rational" in w for w in res.warnings)


def test_cell_means_average_each_cells_residuals():
    # two views, 640x480 in 4x2 cells (pixel centres at integers: the halves meet at 319.5):
    # the left half's residuals point right, the right half's alternate in sign
    rng = np.random.default_rng(0)
    uv = [rng.uniform((0, 0), (640, 480), (200, 2)) for _ in range(2)]
    res = [np.where(p[:, :1] < 319.5, [0.3, 0.0], [0.0, 0.2]) * np.where(
        (np.arange(len(p)) % 2)[:, None] & (p[:, :1] >= 319.5), -1, 1) for p in uv]
    mean, n = residual_cell_means(uv, res, (640, 480), (4, 2))
    assert n.shape == (2, 4) and n.sum() == 400
    np.testing.assert_allclose(mean[:, :2], [[[0.3, 0.0]] * 2] * 2)
    assert np.all(np.abs(mean[:, 2:, 1]) < 0.1) and np.all(mean[:, 2:, 0] == 0)
    # an empty cell is NaN, not a zero that looks like a good fit
    left = uv[0][:, 0] < 319.5
    mean, n = residual_cell_means([uv[0][left]], [res[0][left]], (640, 480), (4, 2))
    assert np.isnan(mean[:, 2:]).all() and (n[:, 2:] == 0).all()


def test_the_model_hint_does_not_suggest_the_model_in_use():
    from lasercal.calib.intrinsics import _model_hint

    assert "--free-k3 or --rational" in _model_hint(IntrinsicsConfig())
    assert "--free-k3" not in _model_hint(IntrinsicsConfig(fix_k3=False))
    assert "--rational)" in _model_hint(IntrinsicsConfig(fix_k3=False))
    assert "--" not in _model_hint(IntrinsicsConfig(rational=True))
