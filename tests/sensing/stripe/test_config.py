"""StripeConfig: its refusals and the named presets."""

import pytest

from lasercal.errors import ConfigError
from lasercal.sensing.stripe import StripeConfig


def test_bad_config_raises():
    with pytest.raises(ConfigError, match="unknown name 'slow'"):
        StripeConfig.preset("slow")
    with pytest.raises(ConfigError, match="StripeConfig.level"):
        StripeConfig(level=1.5)
    with pytest.raises(ConfigError, match="StripeConfig.orientation"):
        StripeConfig(orientation="diagonal")
    with pytest.raises(ConfigError, match="odd"):
        StripeConfig(smooth_px=4)
    with pytest.raises(ConfigError, match="StripeConfig.steger_sigma_px"):
        StripeConfig(method="steger", steger_sigma_px=0.1)


def test_presets_pick_the_method_and_the_fast_settings():
    assert StripeConfig.preset("default") == StripeConfig()
    fast = StripeConfig.preset("fast")
    assert (fast.method, fast.orientation, fast.smooth_px) == ("peak", "horizontal", 1)
    assert fast.max_half_width_px == StripeConfig().max_half_width_px  # a saturated halo fits
    assert StripeConfig.preset("paper").method == "paper"
    assert StripeConfig.preset("steger").method == "steger"
