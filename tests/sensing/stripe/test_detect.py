"""detect_stripe: every preset on an empty frame, the search region, and the plots."""

import numpy as np
import pytest

from lasercal.sensing.stripe import StripeConfig, detect_stripe
from lasercal.sim.stripe_image import stripe_image


@pytest.mark.parametrize("preset", ["default", "fast", "paper", "steger"])
def test_empty_frame_is_an_empty_detection(preset):
    det = detect_stripe(np.full((48, 64, 3), 90, np.uint8), config=StripeConfig.preset(preset))
    assert len(det) == 0 and det.uv.shape == (0, 2) and det.sigma_px.shape == (0,)
    assert det.n_scanlines in (48, 64)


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
    img = stripe_image(truth, amplitude=150.0, background=50.0, green=0.15)
    full = detect_stripe(img, config=StripeConfig.preset("paper"))
    det = detect_stripe(img, config=StripeConfig.preset("paper"), region=(30, 120, 0, 200))
    assert len(full.lines) >= 1 and len(det.lines) == len(full.lines)
    for a, b in zip(det.lines, full.lines, strict=True):
        assert a.theta_rad == pytest.approx(b.theta_rad, abs=1e-9)
        assert a.rho_px == pytest.approx(b.rho_px, abs=1e-6)
    np.testing.assert_allclose(det.uv, full.uv)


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
