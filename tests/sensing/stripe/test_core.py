"""Input checks, the colour score and the orientation rule the stripe methods share."""

from dataclasses import replace

import numpy as np
import pytest

from lasercal.errors import ConfigError, InputImageError
from lasercal.sensing.stripe import StripeConfig, detect_stripe, stripe_score
from lasercal.sim.stripe_image import stripe_image


def test_bad_images_raise():
    img = stripe_image(np.full(20, 10.0), height=30)
    with pytest.raises(InputImageError, match="image: expected dtype uint8"):
        detect_stripe(img.astype(np.float32))
    with pytest.raises(InputImageError, match=r"image: expected shape"):
        detect_stripe(np.zeros((10, 10, 4), np.uint8))
    with pytest.raises(InputImageError, match="off: shape"):
        detect_stripe(img, off=img[:-1])
    with pytest.raises(InputImageError, match="off: shape"):
        stripe_score(img, off=img[:-1])


def test_stripe_score_is_the_colour_difference_minus_the_twins():
    on = stripe_image(np.linspace(10.0, 12.0, 20), height=30, green=0.3, noise=5.0, rng=1)
    off = stripe_image(np.full(20, 10.0), height=30, amplitude=0.0, noise=5.0, rng=2)
    s_on = on[..., 0].astype(np.int16) - np.maximum(on[..., 1], on[..., 2])
    s_off = off[..., 0].astype(np.int16) - np.maximum(off[..., 1], off[..., 2])
    score = stripe_score(on)
    assert score.dtype == np.int16 and score.min() < 0  # negative where noise lifts G or B
    np.testing.assert_array_equal(score, s_on)
    np.testing.assert_array_equal(stripe_score(on, off=off), s_on - s_off)
    np.testing.assert_array_equal(stripe_score(on, color="green"),
                                  on[..., 1].astype(np.int16) - np.maximum(on[..., 0], on[..., 2]))


def test_vertical_stripe_auto_detected():
    truth = np.linspace(30.0, 36.0, 150)
    img = np.ascontiguousarray(stripe_image(truth, height=90).transpose(1, 0, 2))  # (150, 90, 3)
    det = detect_stripe(img)
    assert det.orientation == "vertical" and det.n_scanlines == 150
    np.testing.assert_array_equal(det.uv[:, 1], np.arange(150))
    assert np.max(np.abs(det.uv[:, 0] - truth)) < 0.03
    forced = detect_stripe(img, config=replace(StripeConfig(), orientation="horizontal"))
    assert forced.orientation == "horizontal" and len(forced) < 10  # along the stripe: no peaks


@pytest.mark.parametrize("region", [(0, 2, 0, 200), (0, 121, 0, 200), (-1, 50, 0, 200),
                                    (0, 50, 10), "top"])
def test_bad_region_raises(region):
    with pytest.raises(ConfigError, match="region"):
        detect_stripe(stripe_image(np.full(200, 60.0)), region=region)
