"""The paper's method: the RGB window of eq 1-3 and the Hough line of eq 4."""

import numpy as np

from lasercal.sensing.images import load_image
from lasercal.sensing.stripe import StripeConfig, detect_stripe
from tests._paths import SHARED_DATA as DATA
from tests.sensing.stripe._helpers import need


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


def test_paper_window_misses_the_saturated_core_of_a_real_stripe():
    on = load_image(need(DATA / "horus_laser") / "laser.png")
    paper = detect_stripe(on, config=StripeConfig.preset("paper"))
    # the eq 1-3 window finds the stripe in about 181 of 1280 rows: its core saturates (R = 255),
    # outside eq 1 (240 > R > 180); the peak method finds over 1000 (test_peak)
    assert 150 <= np.unique(paper.scanline).size <= 210
