from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lasercal.errors import InputImageError
from lasercal.sensing.images import load_image
from lasercal.sensing.stripe import StripeConfig, detect_stripe, stripe_score
from tests._paths import SHARED_DATA

DATA = SHARED_DATA


def stripe_image(centre_v, *, h=120, amp=150.0, sigma=1.5, bg=60.0, noise=0.0, rng=0,
                 green=0.05, extra=None):
    """Red Gaussian stripe, one centre per column (pixel-centre sampling), uint8 RGB."""
    centre_v = np.asarray(centre_v, dtype=float)
    v = np.arange(h, dtype=float)[:, None]
    laser = amp * np.exp(-0.5 * ((v - centre_v[None, :]) / sigma) ** 2)
    if extra is not None:
        laser = laser + extra
    r = bg + laser
    g = bg + green * laser
    img = np.stack([r, g, g], axis=2)
    gen = np.random.default_rng(rng)
    img = img + gen.normal(0.0, noise, img.shape) if noise else img
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def test_subpixel_centre_noise_free():
    truth = np.linspace(40.0, 41.0, 200)  # one full pixel of sub-pixel phases
    det = detect_stripe(stripe_image(truth))
    assert det.orientation == "horizontal" and len(det) == 200
    np.testing.assert_array_equal(det.uv[:, 0], np.arange(200))
    # centre of gravity above 30 % of a sampled sigma = 1.5 px Gaussian, 8-bit rounding:
    # the phase-dependent bias is a few hundredths of a pixel
    assert np.max(np.abs(det.centre - truth)) < 0.03


def test_saturated_core_is_not_biased():
    truth = np.linspace(50.0, 51.0, 200)
    img = stripe_image(truth, amp=600.0, sigma=2.0, green=0.3)  # R clips at 255, G rises
    assert (img[..., 0] == 255).sum(axis=0).min() >= 3  # a plateau of at least 3 px
    det = detect_stripe(img)
    assert len(det) == 200
    err = det.centre - truth
    # half-height crossings by linear interpolation on the flanks: < 0.05 px, no mean bias
    assert np.max(np.abs(err)) < 0.05
    assert abs(np.mean(err)) < 0.01
    white = stripe_image(truth, amp=2000.0, sigma=2.0, green=0.3)  # G saturates too: score dips
    assert (white[..., 1] == 255).sum(axis=0).min() >= 1
    det = detect_stripe(white)
    # 8x over-exposed: each flank climbs from background to 255 within ~1 px, so the linear
    # interpolation of the crossing is worth ~0.1 px at worst; still no mean bias
    assert len(det) == 200 and np.max(np.abs(det.centre - truth)) < 0.1
    assert abs(np.mean(det.centre - truth)) < 0.01


@pytest.mark.parametrize("preset", ["default", "fast"])
def test_white_core_read_just_below_full_scale(preset):
    # a white core (all channels clip, the colour score dips to ~0 and peaks on the flanks)
    # whose plateau reads 250-254, as after JPEG or demosaicing: the core is still saturated,
    # and a centre taken on one flank of the score would be ~2 px off
    truth = np.linspace(50.0, 51.0, 200)
    img = stripe_image(truth, amp=2000.0, sigma=2.0, green=0.6).astype(np.int16)
    core = img >= 255
    assert core[..., 1].sum(axis=0).min() >= 3
    img[core] -= np.random.default_rng(5).integers(0, 6, int(core.sum())).astype(np.int16)
    det = detect_stripe(img.astype(np.uint8), config=StripeConfig.preset(preset))
    assert len(det) == 200
    # the half-height crossings of the red channel's plateau, as for a clean clip (< 0.1 px
    # above); the wobble of the plateau moves the half level by ~1 DN of ~200 on the flank
    err = det.centre - truth
    assert np.max(np.abs(err)) < 0.15 and abs(np.mean(err)) < 0.02


def test_sigma_px_is_honest_on_noise():
    truth = 60.0 + 8.0 * np.sin(np.linspace(0, 3, 640))
    errs, zs = [], []
    for seed in range(4):
        det = detect_stripe(stripe_image(truth, amp=60.0, noise=4.0, rng=seed, h=160))
        e = det.centre - truth[det.scanline]
        errs.append(e)
        zs.append(e / det.sigma_px)
    z = np.concatenate(zs)
    # reported sigma is the centre's std: RMS(error / sigma) near 1 (0.7-1.5, the window the
    # reconstruct command asks of sigma_z) over 2560 points
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.5
    assert np.sqrt(np.mean(np.concatenate(errs) ** 2)) < 0.15


def test_vertical_stripe_auto_detected():
    truth = np.linspace(30.0, 36.0, 150)
    img = np.ascontiguousarray(stripe_image(truth, h=90).transpose(1, 0, 2))  # (150, 90, 3)
    det = detect_stripe(img)
    assert det.orientation == "vertical" and det.n_scanlines == 150
    np.testing.assert_array_equal(det.uv[:, 1], np.arange(150))
    assert np.max(np.abs(det.uv[:, 0] - truth)) < 0.03
    forced = detect_stripe(img, config=replace(StripeConfig(), orientation="horizontal"))
    assert forced.orientation == "horizontal" and len(forced) < 10  # along the stripe: no peaks


def test_off_twin_removes_a_red_object():
    truth = np.full(160, 70.0)
    v = np.arange(120.0)[:, None]
    blob = np.zeros((120, 160))
    blob[20:26, 40:100] = 200.0  # a red bar brighter than the laser in 60 columns
    on = stripe_image(truth, extra=blob, noise=1.0, rng=1)
    off = stripe_image(truth, amp=0.0, extra=blob, noise=1.0, rng=2)
    alone = detect_stripe(on)
    wrong = np.abs(alone.centre - 70.0) > 2
    assert np.count_nonzero(wrong) >= 50  # without the twin the bar wins in its columns
    twin = detect_stripe(on, off=off)
    assert len(twin) == 160
    assert np.max(np.abs(twin.centre - 70.0)) < 0.1
    assert v.shape == (120, 1)


def test_grey_texture_under_the_stripe_without_twin():
    truth = np.linspace(50.0, 51.0, 120)
    img = stripe_image(truth, amp=100.0, noise=1.0, rng=3).astype(float)
    img[51:] += 90.0  # a grey step (black to white square) right under the stripe
    img = np.clip(img, 0, 255).astype(np.uint8)
    det = detect_stripe(img)
    assert len(det) == 120
    # the score R - max(G, B) cancels grey texture; the R channel alone would be pulled
    # over 1 px toward the bright side by the step (1.4 px measured)
    assert np.max(np.abs(det.centre - truth)) < 0.1


def test_ambiguous_and_weak_peaks_are_rejected():
    v = np.arange(120.0)[:, None]
    two = 150.0 * np.exp(-0.5 * ((v - 80.0) / 1.5) ** 2) * np.ones((1, 100))
    det = detect_stripe(stripe_image(np.full(100, 30.0), extra=two, noise=1.0))
    assert len(det) == 0  # two equal stripes: no column can tell which is the laser
    loose = detect_stripe(stripe_image(np.full(100, 30.0), extra=0.5 * two, noise=1.0))
    assert len(loose) == 100 and np.max(np.abs(loose.centre - 30.0)) < 0.1
    noise_only = stripe_image(np.full(100, 30.0), amp=0.0, noise=3.0, rng=5)
    assert len(detect_stripe(noise_only)) == 0
    assert len(detect_stripe(noise_only, config=StripeConfig.preset("fast"))) == 0


def test_numpy_engine_matches_opencv_engine():
    truth = 50.0 + 10.0 * np.cos(np.linspace(0, 4, 300))
    on = stripe_image(truth, noise=3.0, rng=7, amp=90.0)
    off = stripe_image(truth, amp=0.0, noise=3.0, rng=8)
    for kwargs in ({}, {"off": off}):
        a = detect_stripe(on, config=StripeConfig(), **kwargs)
        b = detect_stripe(on, config=StripeConfig(engine="numpy"), **kwargs)
        np.testing.assert_array_equal(a.scanline, b.scanline)
        np.testing.assert_allclose(a.uv, b.uv, atol=1e-9)
        np.testing.assert_allclose(a.sigma_px, b.sigma_px, rtol=1e-9)


def test_green_laser_and_grey_input():
    truth = np.full(80, 40.3)
    rgb = stripe_image(truth)[:, :, [1, 0, 2]]  # the stripe now in the green channel
    assert len(detect_stripe(rgb)) == 0  # the red score sees no stripe
    det = detect_stripe(rgb, config=StripeConfig(color="green"))
    assert len(det) == 80 and np.max(np.abs(det.centre - 40.3)) < 0.03
    gray = np.ascontiguousarray(stripe_image(truth)[:, :, 0])
    det = detect_stripe(gray)
    assert len(det) == 80 and np.max(np.abs(det.centre - 40.3)) < 0.03


def test_paper_preset_window_and_hough_line():
    img = np.full((100, 200, 3), 30, np.uint8)
    u = np.arange(20, 180)
    v_true = 30.0 + 0.1 * u
    for du in range(u.size):  # a one-pixel line drawn with the window's colour
        img[int(round(v_true[du])), u[du]] = (200, 85, 85)
    img[80:82, 150:152] = (200, 85, 85)  # a small blob that forms no line
    img[60, 10] = (255, 85, 85)  # saturated red: outside eq 1 (240 > R > 180)
    det = detect_stripe(img, config=StripeConfig.preset("paper"))
    assert det.orientation == "horizontal" and len(det.lines) >= 1
    line = max(det.lines, key=lambda ln: ln.n_points)
    # eq 4, v cos(theta) + u sin(theta) = rho: v = 30 + 0.1 u has theta = -atan(0.1), rho = 30 cos
    assert abs(line.theta_rad - (-np.arctan(0.1))) < 0.02
    assert abs(line.rho_px - 30.0 * np.cos(np.arctan(0.1))) < 1.0
    on_line = det.uv[(det.uv[:, 0] >= 20) & (det.uv[:, 0] < 150)]
    assert np.max(np.abs(on_line[:, 1] - (30.0 + 0.1 * on_line[:, 0]))) < 0.6
    blob = det.uv[(det.uv[:, 0] >= 150) & (det.uv[:, 0] <= 151) & (det.uv[:, 1] > 70)]
    assert len(blob) == 2 and np.allclose(blob[:, 1], 80.5)  # kept as points
    assert not np.any(det.uv[:, 0] == 10)  # the saturated pixel is rejected by eq 1


def test_bad_inputs_raise():
    img = stripe_image(np.full(20, 10.0), h=30)
    with pytest.raises(InputImageError, match="image: expected dtype uint8"):
        detect_stripe(img.astype(np.float32))
    with pytest.raises(InputImageError, match=r"image: expected shape"):
        detect_stripe(np.zeros((10, 10, 4), np.uint8))
    with pytest.raises(InputImageError, match="off: shape"):
        detect_stripe(img, off=img[:-1])
    with pytest.raises(ValueError, match="unknown name 'slow'"):
        StripeConfig.preset("slow")
    with pytest.raises(ValueError, match="StripeConfig.level"):
        StripeConfig(level=1.5)
    with pytest.raises(ValueError, match="StripeConfig.orientation"):
        StripeConfig(orientation="diagonal")
    with pytest.raises(ValueError, match="odd"):
        StripeConfig(smooth_px=4)
    with pytest.raises(ValueError, match="StripeConfig.steger_sigma_px"):
        StripeConfig(method="steger", steger_sigma_px=0.1)
    assert stripe_score(img).dtype == np.int16


@pytest.mark.parametrize("preset", ["default", "fast", "paper", "steger"])
def test_empty_frame_is_an_empty_detection(preset):
    det = detect_stripe(np.full((48, 64, 3), 90, np.uint8), config=StripeConfig.preset(preset))
    assert len(det) == 0 and det.uv.shape == (0, 2) and det.sigma_px.shape == (0,)
    assert det.n_scanlines in (48, 64)


# ---- rendered truth -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rendered():
    from lasercal.camera import Camera
    from lasercal.frames import Mount, T_world_robot
    from lasercal.scene import Box, Cylinder, Wall, World
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser

    cam = Camera.ideal(640, 480, f=600.0)
    world = World(boxes=(Box((0.8, 0.25), (0.2, 0.3, 0.4)),),
                  cylinders=(Cylinder((0.5, -0.15), 0.08), Cylinder((1.2, 0.3), 0.1)),
                  walls=(Wall((1.8, -3.0), (1.8, 3.0)),))
    T = T_world_robot(0.0, 0.0, 0.0) @ Mount(height_m=0.25).T_robot_cam
    views = {}
    for speckle in (0.0, DEFAULT_RENDER.speckle_contrast):
        r = Renderer(cam, config=replace(DEFAULT_RENDER, speckle_contrast=speckle))
        views[speckle] = r.world_view(paper_laser(), world, T, rng=3)
    return views


def _column_errors(det, truth_uv):
    err = np.full(len(det), np.inf)
    for j, (u, v) in enumerate(zip(det.scanline, det.centre, strict=True)):
        cand = truth_uv[np.round(truth_uv[:, 0]) == u, 1]
        if cand.size:
            err[j] = (v - cand)[np.argmin(np.abs(v - cand))]
    return err


@pytest.mark.parametrize("preset", ["default", "fast"])
def test_accuracy_on_render_without_speckle(rendered, preset):
    view = rendered[0.0]
    det = detect_stripe(view.image, config=StripeConfig.preset(preset))
    e = _column_errors(det, view.stripe_uv_true)
    good = np.abs(e) <= 2.0
    # issue 4 targets at the renderer's defaults, speckle off: RMS <= 0.1 px, < 0.5 % beyond 2 px
    assert np.sqrt(np.mean(e[good] ** 2)) <= 0.1
    assert np.mean(~good) < 0.005
    n_true = np.unique(np.round(view.stripe_uv_true[:, 0])).size
    assert len(det) >= 0.97 * n_true  # the reconstruct target: >= 97 % of visible columns


def test_accuracy_and_sigma_on_render_with_speckle(rendered):
    view = rendered[max(rendered)]
    det = detect_stripe(view.image)
    e = _column_errors(det, view.stripe_uv_true)
    good = np.abs(e) <= 2.0
    assert np.mean(~good) < 0.005
    # speckle (contrast 0.5) roughly doubles the error; still well under a pixel
    assert np.sqrt(np.mean(e[good] ** 2)) < 0.2
    z = e[good] / det.sigma_px[good]
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.5  # sigma_px honest, as sigma_z must be


# ---- real images ----------------------------------------------------------------------------


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"{path} is absent")
    return path


def test_horus_vertical_stripe_with_and_without_twin():
    folder = _need(DATA / "horus_laser")
    on = load_image(folder / "laser.png")
    off = load_image(folder / "laser_background.png")
    alone, twin = detect_stripe(on), detect_stripe(on, off=off)
    assert alone.orientation == twin.orientation == "vertical"
    assert len(alone) >= 1000 and len(twin) >= 1000  # of 1280 rows (issue 4)
    _, ia, ib = np.intersect1d(alone.scanline, twin.scanline, return_indices=True)
    agree = np.mean(np.abs(alone.centre[ia] - twin.centre[ib]) <= 1.0)
    assert agree >= 0.95  # a detector firing at random would not agree
    paper = detect_stripe(on, config=StripeConfig.preset("paper"))
    # data README: the eq 1-3 window finds the stripe in about 181 rows (saturated core)
    assert 150 <= np.unique(paper.scanline).size <= 210


def test_laser_range_finder_pairs_give_smooth_profiles():
    folder = _need(DATA / "laser_range_finder")
    for i in (1, 4, 8):
        on = load_image(folder / f"sample{i}-b.jpg")
        off = load_image(folder / f"sample{i}-a.jpg")
        det = detect_stripe(on, off=off)
        assert det.orientation == "horizontal"
        # a laser parallel to the focal plane crosses most of the 320 columns (some are dark or
        # missed); 150 is below the fewest found in these three (192)
        assert len(det) >= 150
        v = np.full(on.shape[1], np.nan)
        v[det.scanline] = det.centre
        d2 = np.abs(v[2:] - 2 * v[1:-1] + v[:-2])
        assert np.nanmedian(d2) < 0.5  # a smooth row profile, not scattered peaks


def test_plots_draw_centres_and_errors():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from lasercal.plots.stripe import plot_stripe, plot_stripe_errors

    truth = np.linspace(40.0, 44.0, 80)
    img = stripe_image(truth)
    det = detect_stripe(img)
    truth_uv = np.column_stack([np.arange(80.0), truth])
    fig, (a0, a1) = plt.subplots(2, 1)
    assert plot_stripe(a0, img, det, truth_uv=truth_uv) is a0
    assert plot_stripe_errors(a1, det, truth_uv) is a1
    assert "RMS 0.0" in a1.get_title()  # noise-free stripe: error a few hundredths of a pixel
    plt.close(fig)


def test_fast_preset_keeps_saturated_close_range_stripes():
    # a 4x over-exposed core (close range): R clips on a plateau of >= 8 px and the blur halo
    # stays above the run's 10 % level out to 6.8 px from the centre (2.5 sqrt(2 ln(800 /
    # 19.5))). Unsmoothed, the peak may sit at either end of the plateau, so the run reaches
    # ~11 px from it: beyond the +-7 px window the fast preset once had, inside the +-12 px
    truth = np.linspace(60.0, 61.0, 150)
    img = stripe_image(truth, amp=800.0, sigma=2.5, green=0.02, h=140, noise=1.0, rng=4)
    assert (img[..., 0] == 255).sum(axis=0).min() >= 8
    fast = StripeConfig.preset("fast")
    det = detect_stripe(img, config=fast)
    assert len(det) >= 0.97 * truth.size
    # half-height crossings on a clipped plateau: no bias beyond a few hundredths of a pixel
    assert np.max(np.abs(det.centre - truth[det.scanline])) < 0.1
    narrow = detect_stripe(img, config=replace(fast, max_half_width_px=7))
    assert len(narrow) < 0.5 * truth.size  # the old window rejects them as too wide


def test_region_gives_the_same_centres_in_full_image_coordinates(rendered):
    image = rendered[0.0].image
    full = detect_stripe(image, config=StripeConfig.preset("fast"))
    # the paper-like rig's sheet is seen below row 292: the region keeps 24 rows of margin
    det = detect_stripe(image, config=StripeConfig.preset("fast"), region=(268, 480, 0, 640))
    np.testing.assert_array_equal(det.uv, full.uv)
    np.testing.assert_array_equal(det.sigma_px, full.sigma_px)
    # a region cut on the left and at the top: centres keep their image columns and rows
    part = detect_stripe(image, config=StripeConfig.preset("fast"), region=(268, 480, 100, 640))
    keep = full.uv[:, 0] >= 100 + 15  # away from the region's edge, where the windows differ
    got = dict(zip(part.uv[:, 0], part.uv[:, 1], strict=True))
    assert all(got[u] == v for u, v in full.uv[keep])


def test_region_ignores_a_red_light_where_the_sheet_cannot_be():
    truth = np.full(200, 80.0)
    img = stripe_image(truth)
    img[10:16, 50:150, 0] = 255  # a red lamp in the top rows, as bright as the stripe
    full = detect_stripe(img)
    lamp = (full.uv[:, 0] >= 50) & (full.uv[:, 0] < 150)
    assert np.count_nonzero(np.abs(full.centre[lamp] - 80.0) < 1.0) < 10  # the lamp wins there
    det = detect_stripe(img, region=(40, 120, 0, 200))
    assert len(det) == 200 and np.max(np.abs(det.centre - truth)) < 0.03


def test_region_shifts_the_paper_method_lines():
    truth = np.linspace(60.0, 70.0, 200)
    img = stripe_image(truth, amp=150.0, bg=50.0, green=0.15)
    full = detect_stripe(img, config=StripeConfig.preset("paper"))
    det = detect_stripe(img, config=StripeConfig.preset("paper"), region=(30, 120, 0, 200))
    assert len(full.lines) >= 1 and len(det.lines) == len(full.lines)
    for a, b in zip(det.lines, full.lines, strict=True):
        assert a.theta_rad == pytest.approx(b.theta_rad, abs=1e-9)
        assert a.rho_px == pytest.approx(b.rho_px, abs=1e-6)
    np.testing.assert_allclose(det.uv, full.uv)


@pytest.mark.parametrize("region", [(0, 2, 0, 200), (0, 121, 0, 200), (-1, 50, 0, 200),
                                    (0, 50, 10), "top"])
def test_bad_region_raises(region):
    with pytest.raises(ValueError, match="region"):
        detect_stripe(stripe_image(np.full(200, 60.0)), region=region)


# ---- Steger's detector ----------------------------------------------------------------------


def test_steger_centres_a_narrow_stripe_and_a_saturated_one():
    steger = StripeConfig.preset("steger")
    truth = np.linspace(50.0, 60.0, 300)
    det = detect_stripe(stripe_image(truth, noise=2.0, rng=1), config=steger)
    # scanlines within two scales (2 x 2 px) of the image's ends are dropped
    assert det.scanline.min() == 4 and det.scanline.max() == 295 and len(det) == 292
    # 2 DN noise on a 150 DN, 1.5 px stripe: a few hundredths of a pixel, no bias
    err = det.centre - truth[det.scanline]
    assert np.sqrt(np.mean(err**2)) < 0.03 and abs(np.mean(err)) < 0.01
    # the red channel clips over ~5 px and the score dips there: the 5 px scale takes over
    sat = stripe_image(np.linspace(50.0, 51.0, 300), amp=600.0, sigma=2.0, green=0.3,
                       noise=2.0, rng=1)
    det = detect_stripe(sat, config=steger)
    err = det.centre - np.linspace(50.0, 51.0, 300)[det.scanline]
    assert len(det) >= 280 and np.sqrt(np.mean(err**2)) < 0.05 and abs(np.mean(err)) < 0.02


def test_steger_finds_a_vertical_stripe_and_uses_the_region():
    img = np.ascontiguousarray(stripe_image(np.full(150, 70.3), h=160).transpose(1, 0, 2))
    det = detect_stripe(img, config=StripeConfig.preset("steger"))
    assert det.orientation == "vertical" and len(det) >= 140
    assert np.max(np.abs(det.uv[:, 0] - 70.3)) < 0.05
    inside = detect_stripe(img, config=StripeConfig.preset("steger"), region=(0, 150, 40, 110))
    assert np.max(np.abs(inside.uv[:, 0] - 70.3)) < 0.05


def test_steger_on_a_render_within_the_documented_figures(rendered):
    view = rendered[0.0]
    det = detect_stripe(view.image, config=StripeConfig.preset("steger"))
    e = _column_errors(det, view.stripe_uv_true)
    good = np.abs(e) <= 2.0
    # the benchmarks measure 0.09-0.12 px RMS and 0.2 % beyond 2 px on such scenes (the
    # default preset: 0.05 px), mostly the large scale's bias on saturated close stripes
    assert np.sqrt(np.mean(e[good] ** 2)) < 0.2
    assert np.mean(~good) < 0.01
    n_true = np.unique(np.round(view.stripe_uv_true[:, 0])).size
    assert len(det) >= 0.95 * n_true
