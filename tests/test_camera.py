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
