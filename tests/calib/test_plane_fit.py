"""Tests of lasercal.calib.plane_fit: RANSAC + TLS, and the refusal of degenerate geometry."""

from __future__ import annotations

import numpy as np
import pytest

from lasercal.calib.plane_fit import check_plane_geometry, fit_laser_plane
from lasercal.errors import DegenerateGeometryError, LasercalWarning
from lasercal.laser_plane import LaserPlane
from tests.calib.synthetic_stripes import angle_deg


def test_fit_laser_plane_rejects_outliers_and_recovers_rolled_plane():
    truth = LaserPlane.from_tilt_baseline(np.deg2rad(7.0), 0.05, roll=np.deg2rad(4.0))
    rng = np.random.default_rng(3)
    z = np.repeat([0.35, 0.5, 0.65, 0.8], 200)
    x = rng.uniform(-0.12, 0.12, z.size)
    y = (truth.k - truth.n[0] * x - truth.n[2] * z) / truth.n[1]
    p = np.column_stack([x, y, z]) + rng.normal(0, 1e-4, (z.size, 3))
    bad = rng.random(z.size) < 0.15
    p[bad, 1] += rng.uniform(0.005, 0.05, bad.sum())  # reflections off the board's edge
    fit = fit_laser_plane(p, np.repeat(np.arange(4), 200), rng=0)
    assert not np.any(fit.inlier & bad)
    # 680 inliers with 0.1 mm noise over a 0.45 m x 0.24 m patch: normal ~1e-3 deg (3 sigma bound)
    assert angle_deg(fit.plane.n, truth.n) < 0.005
    assert abs(fit.plane.baseline - 0.05) < 2e-5
    assert abs(np.rad2deg(fit.plane.roll) - 4.0) < 0.005


def test_degenerate_points_on_one_line_are_refused():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.1, 0.1, 300)
    p = np.column_stack([x, np.full(300, 0.1), np.full(300, 0.5)]) + rng.normal(0, 1e-4, (300, 3))
    with pytest.raises(DegenerateGeometryError, match="one 3-D line.*different distances"):
        fit_laser_plane(p, np.repeat([0, 1, 2], 100), rng=0)


def test_parallel_boards_at_different_depths_are_fine_but_narrow_depth_warns():
    rng = np.random.default_rng(1)
    z = np.repeat([0.5, 0.52, 0.54], 100)
    x = rng.uniform(-0.1, 0.1, 300)
    p = np.column_stack([x, 0.06 + z * np.tan(np.deg2rad(5.0)), z])
    with pytest.warns(LasercalWarning, match="only 40 mm of depth"):
        spread = check_plane_geometry(p, np.repeat([0, 1, 2], 100))
    assert spread[1] > 5e-3
