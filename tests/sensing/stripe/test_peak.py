"""The peak method (presets default and fast): centres, saturation, twins, noise, real images."""

from dataclasses import replace

import numpy as np
import pytest

from lasercal.sensing.images import load_image
from lasercal.sensing.stripe import StripeConfig, detect_stripe
from lasercal.sim.stripe_image import stripe_image
from tests._paths import SHARED_DATA as DATA
from tests.sensing.stripe._helpers import column_errors, need


def test_subpixel_centre_noise_free():
    truth = np.linspace(40.0, 41.0, 200)  # one full pixel of sub-pixel phases
    det = detect_stripe(stripe_image(truth))
    assert det.orientation == "horizontal" and len(det) == 200
    np.testing.assert_array_equal(det.uv[:, 0], np.arange(200))
    # centre of gravity above 10 % of a sampled sigma = 1.5 px Gaussian, 8-bit rounding:
    # the phase-dependent bias is a few hundredths of a pixel
    assert np.max(np.abs(det.centre - truth)) < 0.03


def test_saturated_core_is_not_biased():
    truth = np.linspace(50.0, 51.0, 200)
    img = stripe_image(truth, amplitude=600.0, sigma_px=2.0, green=0.3)  # R clips at 255, G rises
    assert (img[..., 0] == 255).sum(axis=0).min() >= 3  # a plateau of at least 3 px
    det = detect_stripe(img)
    assert len(det) == 200
    err = det.centre - truth
    # half-height crossings by linear interpolation on the flanks: < 0.05 px, no mean bias
    assert np.max(np.abs(err)) < 0.05
    assert abs(np.mean(err)) < 0.01
    # G saturates too: the score dips
    white = stripe_image(truth, amplitude=2000.0, sigma_px=2.0, green=0.3)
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
    img = stripe_image(truth, amplitude=2000.0, sigma_px=2.0, green=0.6).astype(np.int16)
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
        det = detect_stripe(stripe_image(truth, amplitude=60.0, noise=4.0, rng=seed, height=160))
        e = det.centre - truth[det.scanline]
        errs.append(e)
        zs.append(e / det.sigma_px)
    z = np.concatenate(zs)
    # reported sigma is the centre's std: RMS(error / sigma) near 1 (0.7-1.5, the window the
    # reconstruct command asks of sigma_z) over 2560 points
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.5
    assert np.sqrt(np.mean(np.concatenate(errs) ** 2)) < 0.15


def test_off_twin_removes_a_red_object():
    truth = np.full(160, 70.0)
    blob = np.zeros((120, 160))
    blob[20:26, 40:100] = 200.0  # a red bar brighter than the laser in 60 columns
    on = stripe_image(truth, extra=blob, noise=1.0, rng=1)
    off = stripe_image(truth, amplitude=0.0, extra=blob, noise=1.0, rng=2)
    alone = detect_stripe(on)
    wrong = np.abs(alone.centre - 70.0) > 2
    assert np.count_nonzero(wrong) >= 50  # without the twin the bar wins in its columns
    twin = detect_stripe(on, off=off)
    assert len(twin) == 160
    assert np.max(np.abs(twin.centre - 70.0)) < 0.1


def test_grey_texture_under_the_stripe_without_twin():
    truth = np.linspace(50.0, 51.0, 120)
    img = stripe_image(truth, amplitude=100.0, noise=1.0, rng=3).astype(float)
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
    det = detect_stripe(stripe_image(np.full(100, 30.0), extra=two, noise=1.0, rng=0))
    assert len(det) == 0  # two equal stripes: no column can tell which is the laser
    loose = detect_stripe(stripe_image(np.full(100, 30.0), extra=0.5 * two, noise=1.0, rng=0))
    assert len(loose) == 100 and np.max(np.abs(loose.centre - 30.0)) < 0.1
    noise_only = stripe_image(np.full(100, 30.0), amplitude=0.0, noise=3.0, rng=5)
    assert len(detect_stripe(noise_only)) == 0
    assert len(detect_stripe(noise_only, config=StripeConfig.preset("fast"))) == 0


def test_numpy_engine_matches_opencv_engine():
    truth = 50.0 + 10.0 * np.cos(np.linspace(0, 4, 300))
    on = stripe_image(truth, noise=3.0, rng=7, amplitude=90.0)
    off = stripe_image(truth, amplitude=0.0, noise=3.0, rng=8)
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


def test_fast_preset_keeps_saturated_close_range_stripes():
    # a 4x over-exposed core (close range): R clips on a plateau of >= 8 px and the blur halo
    # stays above the run's 10 % level out to 6.8 px from the centre (2.5 sqrt(2 ln(800 /
    # 19.5))). Unsmoothed, the peak may sit at either end of the plateau, so the run reaches
    # ~11 px from it: beyond a +-7 px window, inside the preset's +-12 px
    truth = np.linspace(60.0, 61.0, 150)
    img = stripe_image(truth, amplitude=800.0, sigma_px=2.5, green=0.02, height=140, noise=1.0,
                       rng=4)
    assert (img[..., 0] == 255).sum(axis=0).min() >= 8
    fast = StripeConfig.preset("fast")
    det = detect_stripe(img, config=fast)
    assert len(det) >= 0.97 * truth.size
    # half-height crossings on a clipped plateau: no bias beyond a few hundredths of a pixel
    assert np.max(np.abs(det.centre - truth[det.scanline])) < 0.1
    narrow = detect_stripe(img, config=replace(fast, max_half_width_px=7))
    assert len(narrow) < 0.5 * truth.size  # the narrow window rejects them as too wide


@pytest.mark.parametrize("preset", ["default", "fast"])
def test_accuracy_on_render_without_speckle(rendered, preset):
    view = rendered[0.0]
    det = detect_stripe(view.image, config=StripeConfig.preset(preset))
    e = column_errors(det, view.stripe_uv_true)
    good = np.abs(e) <= 2.0
    # the targets at the renderer's defaults, speckle off: RMS <= 0.1 px, < 0.5 % beyond 2 px
    assert np.sqrt(np.mean(e[good] ** 2)) <= 0.1
    assert np.mean(~good) < 0.005
    n_true = np.unique(np.round(view.stripe_uv_true[:, 0])).size
    assert len(det) >= 0.97 * n_true  # the reconstruct target: >= 97 % of visible columns


def test_accuracy_and_sigma_on_render_with_speckle(rendered):
    view = rendered[max(rendered)]
    det = detect_stripe(view.image)
    e = column_errors(det, view.stripe_uv_true)
    good = np.abs(e) <= 2.0
    assert np.mean(~good) < 0.005
    # speckle (contrast 0.5) roughly doubles the error; still well under a pixel
    assert np.sqrt(np.mean(e[good] ** 2)) < 0.2
    z = e[good] / det.sigma_px[good]
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.5  # sigma_px honest, as sigma_z must be


def test_horus_vertical_stripe_with_and_without_twin():
    folder = need(DATA / "horus_laser")
    on = load_image(folder / "laser.png")
    off = load_image(folder / "laser_background.png")
    alone, twin = detect_stripe(on), detect_stripe(on, off=off)
    assert alone.orientation == twin.orientation == "vertical"
    assert len(alone) >= 1000 and len(twin) >= 1000  # of 1280 rows
    _, ia, ib = np.intersect1d(alone.scanline, twin.scanline, return_indices=True)
    agree = np.mean(np.abs(alone.centre[ia] - twin.centre[ib]) <= 1.0)
    assert agree >= 0.95  # a detector firing at random would not agree


def test_laser_range_finder_pairs_give_smooth_profiles():
    folder = need(DATA / "laser_range_finder")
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
