"""The renderer's configuration and the laser projector refuse bad values."""

from __future__ import annotations

import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.sim.render.config import LaserSpec, RenderConfig, paper_laser


def test_bad_config_is_refused():
    with pytest.raises(ConfigError, match="speckle_contrast"):
        RenderConfig(speckle_contrast=1.5)
    with pytest.raises(ConfigError, match="mode"):
        RenderConfig(mode="slow")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="thickness_m"):
        paper_laser(thickness_m=0.0)
    with pytest.raises(ConfigError, match="origin_cam"):
        LaserSpec(plane=paper_laser().plane, origin_cam=[0.0, np.nan, 0.0])


def test_laser_half_width_grows_with_range():
    laser = paper_laser()
    # w(r) = thickness + divergence r: 1 mm + 2 mrad, for a float and for an array
    assert laser.half_width(1.0) == pytest.approx(3.0e-3)
    np.testing.assert_allclose(laser.half_width(np.array([0.0, 0.5])), [1.0e-3, 2.0e-3])
