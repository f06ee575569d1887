"""Steger's line detector: narrow and saturated stripes, vertical ones, a render."""

import numpy as np

from lasercal.sensing.stripe import StripeConfig, detect_stripe
from lasercal.sim.stripe_image import stripe_image
from tests.sensing.stripe._helpers import column_errors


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
    sat = stripe_image(np.linspace(50.0, 51.0, 300), amplitude=600.0, sigma_px=2.0, green=0.3,
                       noise=2.0, rng=1)
    det = detect_stripe(sat, config=steger)
    err = det.centre - np.linspace(50.0, 51.0, 300)[det.scanline]
    assert len(det) >= 280 and np.sqrt(np.mean(err**2)) < 0.05 and abs(np.mean(err)) < 0.02


def test_steger_finds_a_vertical_stripe_and_uses_the_region():
    img = np.ascontiguousarray(stripe_image(np.full(150, 70.3), height=160).transpose(1, 0, 2))
    det = detect_stripe(img, config=StripeConfig.preset("steger"))
    assert det.orientation == "vertical" and len(det) >= 140
    assert np.max(np.abs(det.uv[:, 0] - 70.3)) < 0.05
    inside = detect_stripe(img, config=StripeConfig.preset("steger"), region=(0, 150, 40, 110))
    assert np.max(np.abs(inside.uv[:, 0] - 70.3)) < 0.05


def test_steger_on_a_render_within_the_documented_figures(rendered):
    view = rendered[0.0]
    det = detect_stripe(view.image, config=StripeConfig.preset("steger"))
    e = column_errors(det, view.stripe_uv_true)
    good = np.abs(e) <= 2.0
    # the benchmarks measure 0.09-0.12 px RMS and 0.2 % beyond 2 px on such scenes (the
    # default preset: 0.05 px), mostly the large scale's bias on saturated close stripes
    assert np.sqrt(np.mean(e[good] ** 2)) < 0.2
    assert np.mean(~good) < 0.01
    n_true = np.unique(np.round(view.stripe_uv_true[:, 0])).size
    assert len(det) >= 0.95 * n_true
