import cv2
import numpy as np
import pytest

from lasercal.camera import Camera

STRONG_BARREL = [-0.3, 0.1, 0.001, -0.0005, -0.02]


def _grid(cam: Camera, step: float = 7.0) -> np.ndarray:
    u, v = np.meshgrid(np.arange(0, cam.width, step), np.arange(0, cam.height, step))
    uv = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    corners = [[0, 0], [cam.width - 1, 0], [0, cam.height - 1], [cam.width - 1, cam.height - 1]]
    return np.vstack([uv, corners])


@pytest.mark.parametrize("dist", [np.zeros(5), STRONG_BARREL,
                                  [-0.25, 0.08, 0, 0, 0, 0.05, 0.01, 0.001],
                                  [-0.2, 0.05, 0.001, 0.001, 0, 0, 0, 0, 0.002, -0.001, 0.001, 0]])
def test_project_of_rays_returns_every_pixel(dist):
    cam = Camera(K=[[600, 0, 322], [0, 598, 236], [0, 0, 1]], dist=dist, width=640, height=480)
    uv = _grid(cam)
    # The budget: 1e-3 px over the whole image at k1 = -0.3; Newton reaches ~1e-9.
    assert np.max(np.abs(cam.project(cam.rays(uv)) - uv)) < 1e-3


def test_project_matches_opencv():
    cam = Camera(K=[[610, 0, 330], [0, 605, 241], [0, 0, 1]],
                 dist=[-0.25, 0.08, 0.001, -0.002, 0.01, 0.02, 0.003, 0.001], width=640, height=480)
    rng = np.random.default_rng(3)
    p = np.column_stack([rng.uniform(-0.5, 0.5, 200), rng.uniform(-0.4, 0.4, 200),
                         rng.uniform(0.8, 3.0, 200)])
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    assert np.max(np.abs(cam.project(p) - ref.reshape(-1, 2))) < 1e-8


def test_rays_have_unit_z_and_point_through_the_pixel():
    cam = Camera.ideal(640, 480, 600.0)
    r = cam.rays([[319.5, 239.5], [619.5, 239.5]])
    assert np.allclose(r[:, 2], 1.0)
    assert np.allclose(r[0], [0, 0, 1])
    assert np.isclose(r[1, 0], 300 / 600)


def test_project_refuses_points_behind_and_masked_variant_masks_them():
    cam = Camera.ideal(640, 480, 600.0)
    pts = [[0, 0, 1.0], [0, 0, -1.0]]
    with pytest.raises(ValueError, match="z <= 0"):
        cam.project(pts)
    uv, valid = cam.project_masked(pts)
    assert valid.tolist() == [True, False]
    assert np.all(np.isnan(uv[1])) and np.all(np.isfinite(uv[0]))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"K": np.eye(2)}, "3x3"),
    ({"K": [[600, 1, 320], [0, 600, 240], [0, 0, 1]]}, "fx, fy > 0"),
    ({"K": [[600, 0, 320], [0, 600, 240], [0, 0, 1]], "dist": np.zeros(7)}, "5, 8 or 12"),
    ({"K": [[600, 0, 320], [0, 600, 240], [0, 0, 1]], "width": 0}, "positive"),
])
def test_bad_camera_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Camera(**kwargs)


def test_empty_input_gives_empty_output():
    cam = Camera.ideal(640, 480, 600.0, dist=STRONG_BARREL)
    assert cam.rays(np.zeros((0, 2))).shape == (0, 3)
    assert cam.project(np.zeros((0, 3))).shape == (0, 2)


# a wide-angle webcam lens: f = 300 px on VGA sees about 93 degrees across the diagonal
FISHEYE_K = [[300.0, 0, 322.0], [0, 301.0, 238.0], [0, 0, 1]]
FISHEYE_D = [0.05, -0.02, 0.01, -0.003]


def test_fisheye_round_trip_and_agreement_with_cv2_fisheye():
    cam = Camera(K=FISHEYE_K, dist=FISHEYE_D, lens_model="fisheye")
    uv = _grid(cam)
    rays = cam.rays(uv)
    assert np.allclose(rays[:, 2], 1.0)
    # round trip to 1e-9 px (Newton along the radius converges to rounding)
    np.testing.assert_allclose(cam.project(rays), uv, atol=1e-9)
    # the same model as OpenCV's fisheye module, both ways
    ref = cv2.fisheye.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                    cam.K, cam.dist)[0].reshape(-1, 2)
    np.testing.assert_allclose(ref, uv, atol=1e-9)
    und = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist).reshape(-1, 2)
    np.testing.assert_allclose(und, rays[:, :2], atol=1e-9)
    assert cam.distortion_model == "equidistant"


def test_fisheye_with_zero_coefficients_is_the_equidistant_projection():
    cam = Camera.ideal(640, 480, 300.0, lens_model="fisheye")
    # theta = 45 degrees off the axis lands f * pi/4 from the centre, not f * tan(45 deg)
    uv = cam.project([[1.0, 0.0, 1.0]])
    assert uv[0, 0] - cam.cx == pytest.approx(300.0 * np.pi / 4, rel=1e-12)
    # a pixel beyond 90 degrees (r_d > f pi/2) has no ray with z > 0
    assert np.all(np.isnan(cam.rays([[cam.cx + 300.0 * 1.6, cam.cy]])[0, :2]))


def test_bad_fisheye_is_refused():
    with pytest.raises(ValueError, match="4 finite coefficients"):
        Camera(K=FISHEYE_K, dist=np.zeros(5), lens_model="fisheye")
    with pytest.raises(ValueError, match="lens_model"):
        Camera(K=FISHEYE_K, lens_model="kannala")


def test_fisheye_pixels_beyond_the_fold_have_no_ray():
    # k2 = -0.9 makes theta_d(theta) turn back at about 1 rad: pixels farther out than its
    # largest theta_d are no direction's image, and say so with NaN instead of a wrong ray
    cam = Camera(K=FISHEYE_K, dist=[0.5, -0.9, 0.07, -0.036], lens_model="fisheye")
    rays = cam.rays([[7.5, 7.5], [400.0, 300.0]])
    assert np.all(np.isnan(rays[0, :2]))
    np.testing.assert_allclose(cam.project(rays[1:]), [[400.0, 300.0]], atol=1e-9)


def test_projection_without_distortion_is_the_full_model_to_the_bit():
    # the zero-coefficient shortcut must give OpenCV's model's numbers, signed zeros included
    from lasercal.camera import _distort

    cam = Camera.ideal(320, 240, 300.0)
    rng = np.random.default_rng(0)
    p = np.vstack([rng.uniform(-3, 3, (500, 3)) + [0, 0, 3.1],
                   [[0.0, 0.0, 1.0], [-0.0, -0.0, 2.0], [-0.0, 0.5, 1.0], [1e-300, -1e-300, 1.0]]])
    uv, valid = cam.project_masked(p)
    xy = p[:, :2] / p[:, 2:3]
    xd = _distort(xy, cam.dist)[0]
    expected = np.column_stack([cam.fx * xd[:, 0] + cam.cx, cam.fy * xd[:, 1] + cam.cy])
    assert valid.all()
    np.testing.assert_array_equal(uv, expected)
    assert np.array_equal(np.signbit(uv), np.signbit(expected))
    # a coefficient of -0.0 is not all +0.0: the full model runs (and agrees)
    neg = Camera.ideal(320, 240, 300.0, dist=[-0.0, 0, 0, 0, 0])
    np.testing.assert_array_equal(neg.project(p), uv)
