"""A pose skipped for too few stripe centres says why: wrong colour, saturated, too dim, absent."""

from dataclasses import replace

import pytest

from lasercal.calib.laser import LaserCalibConfig, StripeImage, calibrate_laser
from lasercal.calib.stripe_points import stripe_board_poses
from lasercal.camera import Camera
from lasercal.errors import InputImageError, LasercalWarning
from lasercal.scene import Checkerboard
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser

BOARD = Checkerboard()
CAM = Camera.ideal(640, 480, f=600.0)


def _views(spec, *, twin=True, n=3):
    r = Renderer(CAM, config=DEFAULT_RENDER.fast())
    Ts = stripe_board_poses(CAM, paper_laser().plane, BOARD, n_poses=n, rng=11)
    return [StripeImage(f"p{i}", r.board_view(spec, BOARD, T, rng=i).image,
                        r.board_view(spec.off(), BOARD, T, rng=9 + i).image if twin else None)
            for i, T in enumerate(Ts)]


def _reasons(views, **config) -> str:
    with pytest.raises(InputImageError) as err, pytest.warns(LasercalWarning):
        calibrate_laser(views, CAM, BOARD, config=LaserCalibConfig(**config), rng=0)
    return str(err.value)


def test_wrong_colour_names_the_colour_seen():
    text = _reasons(_views(paper_laser()), color="green")
    assert text.count("wrong colour: on the board the stripe looks red, not green; give "
                      "--color red") == 3


def test_a_white_saturated_stripe_says_so():
    spec = replace(paper_laser(), power=5000.0, color_rgb=(1.0, 0.6, 0.5))
    assert "saturated: the stripe is white" in _reasons(_views(spec), color="red")


def test_auto_colour_calibrates_the_saturated_stripe_as_white():
    spec = replace(paper_laser(), power=5000.0, color_rgb=(1.0, 0.6, 0.5))
    cal = calibrate_laser(_views(spec), CAM, BOARD, rng=0)
    assert cal.color is not None and (cal.color.color, cal.color.source) == ("white", "twin")
    assert cal.n_poses_used == 3


def test_a_dim_stripe_is_too_dim_and_an_absent_one_is_absent():
    text = _reasons(_views(replace(paper_laser(), power=0.03)))
    assert "too dim: the stripe rises about" in text
    absent = _reasons(_views(replace(paper_laser(), power=0.0)))
    assert absent.count("no stripe on the board") == 3 and "too dim" not in absent


def test_auto_colour_of_a_green_laser_is_reported():
    spec = replace(paper_laser(), color_rgb=(0.15, 1.0, 0.2))
    cal = calibrate_laser(_views(spec, n=4), CAM, BOARD, rng=0)
    assert cal.color is not None and cal.color.color == "green" and cal.n_poses_used == 4
