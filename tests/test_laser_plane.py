import numpy as np
import pytest

from lasercal.camera import Camera
from lasercal.laser_plane import LaserPlane


@pytest.mark.parametrize("tilt_deg", [-10.0, 0.0, 5.0, 30.0])
@pytest.mark.parametrize("baseline", [-0.0225, 0.06])
@pytest.mark.parametrize("roll_deg", [0.0, 2.5])
def test_tilt_baseline_roll_round_trip(tilt_deg, baseline, roll_deg):
    plane = LaserPlane.from_tilt_baseline(np.deg2rad(tilt_deg), baseline, np.deg2rad(roll_deg))
    assert np.isclose(np.rad2deg(plane.tilt), tilt_deg, atol=1e-12)
    assert np.isclose(plane.baseline, baseline, atol=1e-15)
    assert np.isclose(np.rad2deg(plane.roll), roll_deg, atol=1e-12)
    flipped = LaserPlane(-plane.n, -plane.k)  # the read-off must not depend on the normal's sign
    assert np.isclose(flipped.tilt, plane.tilt) and np.isclose(flipped.baseline, plane.baseline)


def test_paper_plane_matches_eq_10_to_14():
    a, d = np.deg2rad(5.0), 0.06
    plane = LaserPlane.from_tilt_baseline(a, d)
    assert np.allclose(plane.n, [0, -np.cos(a), np.sin(a)])
    assert np.isclose(plane.k, -d * np.cos(a))
    assert np.isclose(plane.signed_distance([[0.3, d, 0.0]])[0], 0.0)  # the emitter is on it


@pytest.mark.parametrize("tilt_deg", [0.0, 5.0, 12.0])
def test_intersection_matches_the_corrected_closed_form(tilt_deg):
    # z = d / (y~ - tan a), x = x~ z, y = y~ z (eq 16-18 corrected), valid for z > 0.
    a, d = np.deg2rad(tilt_deg), 0.06
    cam = Camera.ideal(640, 480, 600.0, dist=[-0.2, 0.05, 0, 0, 0])
    u, v = np.meshgrid(np.arange(0, 640, 37.0), np.arange(0, 480, 23.0))
    uv = np.column_stack([u.ravel(), v.ravel()])
    rays = cam.rays(uv)
    p, valid = LaserPlane.from_tilt_baseline(a, d).intersect(rays)
    z = d / (rays[:, 1] - np.tan(a))
    assert np.array_equal(valid, z > 0)
    assert np.allclose(p[valid, 2], z[valid], rtol=1e-12)
    assert np.allclose(p[valid, 0], rays[valid, 0] * z[valid], rtol=1e-12)
    assert np.all(np.isnan(p[~valid]))


def test_rays_parallel_or_behind_are_invalid():
    plane = LaserPlane.from_tilt_baseline(0.0, 0.06)  # y = 0.06
    p, valid = plane.intersect([[0, 0, 1.0], [0, -0.1, 1.0], [0, 0.1, 1.0]])
    assert valid.tolist() == [False, False, True]
    assert np.allclose(p[2], [0, 0.06, 0.6])


def test_general_plane_intersection_lies_on_the_plane():
    rng = np.random.default_rng(0)
    plane = LaserPlane(n=[0.05, -0.99, 0.1], k=-0.05)
    rays = np.column_stack([rng.uniform(-0.5, 0.5, 500), rng.uniform(-0.4, 0.4, 500), np.ones(500)])
    p, valid = plane.intersect(rays)
    assert valid.any()
    assert np.max(np.abs(plane.signed_distance(p[valid]))) < 1e-12
    assert np.all(p[valid, 2] > 0)


def test_zero_or_bad_normal_is_refused():
    with pytest.raises(ValueError, match="zero"):
        LaserPlane(n=[0, 0, 0], k=1.0)
    with pytest.raises(ValueError, match="finite"):
        LaserPlane(n=[0, np.nan, 1], k=1.0)
